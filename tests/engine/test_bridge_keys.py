"""On the shipped bridge graph, without running a node: an edit to any project module a node runs makes
exactly the nodes running it, and their dependants, miss; `explain` names the module."""

import json
import time

import pytest

from splatbridge import cache as cache_mod
from splatbridge.cache import Cache, Manifest, key_of, reset_dependency_memo
from splatbridge.explain import explain
from splatbridge.graph import find_graph, load_graph
from splatbridge.registry import get_registry
from splatbridge.runner import code_identity_of, node_material


@pytest.fixture(scope="module")
def bridge():
    return load_graph(find_graph("bridge"), registry=get_registry())


def _keys(graph) -> dict[str, str]:
    """Every node's key, standing each upstream output digest in by the upstream key (what a run gives
    when a changed node's output changes too; early cutoff can only turn misses into hits)."""
    keys: dict[str, str] = {}
    for name in graph.order:
        b = graph.nodes[name]
        digests = {inp: keys[src] for inp, src in b.inputs.items()}
        for i in b.spec.inputs:
            digests.setdefault(i.name, None)
        keys[name] = key_of(node_material(b, digests)[0])
    return keys


def _downstream(graph, names: set[str]) -> set[str]:
    out = set(names)
    for n in graph.order:
        if any(u in out for u in graph.upstream(n)):
            out.add(n)
    return out


class _Edit:
    """Simulates appending a line to one module's file, through the hasher's single read hook."""

    def __init__(self, monkeypatch):
        self.paths: set[str] = set()
        real = cache_mod._read_source
        monkeypatch.setattr(cache_mod, "_read_source",
                            lambda p: real(p) + (b"\n_PROBE = 1\n" if p in self.paths else b""))

    def __call__(self, path: str | None):
        for p in self.paths | ({path} if path else set()):
            cache_mod._src_cache.pop(p, None)
        cache_mod._closure_cache.clear()
        self.paths = {path} if path else set()


def test_each_module_edit_misses_exactly_its_nodes_and_their_dependants(bridge, monkeypatch):
    reset_dependency_memo()
    closures = {n: code_identity_of(bridge.nodes[n].spec).modules for n in bridge.order}
    modules = sorted(set().union(*closures.values()))
    assert "splatbridge.nodes.render.autograd" in closures["fitted"]
    base = _keys(bridge)
    edit = _Edit(monkeypatch)
    files = {m: cache_mod._module_file(m) for m in modules}
    checked = 0
    for m in modules:
        edit(files[m])
        keys = _keys(bridge)
        changed = {n for n in bridge.order if keys[n] != base[n]}
        runs_it = {n for n in bridge.order if m in closures[n]}
        assert runs_it, m
        assert changed == _downstream(bridge, runs_it), f"editing {m}"
        checked += 1
    edit(None)
    assert _keys(bridge) == base
    assert checked == len(modules) > 20


def _fake_cached_run(graph, cache: Cache) -> None:
    """Entries for every node as a run would leave them (digest = a function of the key, no blobs)."""
    digests: dict[str, str] = {}
    materials = {}
    for name in graph.order:
        b = graph.nodes[name]
        ins = {inp: digests[src] for inp, src in b.inputs.items()}
        for i in b.spec.inputs:
            ins.setdefault(i.name, None)
        material, modules = node_material(b, ins)
        key = key_of(material)
        digests[name] = "d" + key[1:]
        m = Manifest(key, b.spec.output.kind, {}, {}, digests[name], b.spec.op, material, time.time(), 0.0)
        (cache.keys / f"{key}.json").write_text(json.dumps(m.to_json()))
        materials[name] = {"material": material, "modules": modules}
    cache.save_graph_run(graph.name, materials)


def test_explain_names_the_rasteriser_when_it_changes(bridge, monkeypatch, tmp_path):
    """The issue's check: after an edit to render/autograd.py, `fitted` misses with the module named."""
    reset_dependency_memo()
    cache = Cache(tmp_path / "c")
    _fake_cached_run(bridge, cache)
    assert {r["status"] for r in explain(bridge, cache)} == {"hit"}
    edit = _Edit(monkeypatch)
    edit(cache_mod._module_file("splatbridge.nodes.render.autograd"))
    rows = {r["node"]: r for r in explain(bridge, cache)}
    assert rows["fitted"]["status"] == "miss"
    assert "code changed: splatbridge.nodes.render.autograd" in rows["fitted"]["reasons"]
    untouched = [n for n, r in rows.items() if r["status"] == "hit"]
    assert "cad" in untouched and "fitted" not in untouched
    edit(None)
