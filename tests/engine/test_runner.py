"""Runner: --keep-going, node resources, keys computed before dispatch, `cache verify`."""

import json
import os
import textwrap
import threading

import pytest

from splatbridge.cache import Cache
from splatbridge.cli import main
from splatbridge.errors import NodeError
from splatbridge.graph import validate
from splatbridge import registry
from splatbridge.registry import discover
from splatbridge.runner import run_graph

# a fails; b and its downstream c are blocked; the side chain s1 -> s2 does not depend on it
FAILING = {
    "name": "failing",
    "nodes": {
        "a": {"op": "test.const", "params": {"value": 1.0}},
        "bad": {"op": "test.fail", "inputs": {"a": "a"}, "params": {"message": "kaput"}},
        "after": {"op": "test.add", "inputs": {"a": "bad"}},
        "after2": {"op": "test.add", "inputs": {"a": "after"}},
        "s1": {"op": "test.add", "inputs": {"a": "a"}, "params": {"k": 5.0}},
        "s2": {"op": "test.add", "inputs": {"a": "s1"}, "params": {"k": 1.0}},
    },
    "outputs": ["after2", "s2"],
}


def test_keep_going_runs_everything_not_downstream_of_a_failure(chain_registry, tmp_path):
    g = validate(FAILING, chain_registry)
    res = run_graph(g, cache=Cache(tmp_path / "c"), run_dir=tmp_path / "run", keep_going=True, workers=1)
    assert sorted(res.misses) == ["a", "s1", "s2"]
    assert list(res.failed) == ["bad"] and "RuntimeError: kaput" in res.failed["bad"]
    assert res.skipped == ["after", "after2"]
    assert res.artifact("s2")["value"] == 7.0
    rec = json.loads((tmp_path / "run" / "run.json").read_text())
    assert rec["nodes"]["bad"]["status"] == "failed" and "kaput" in rec["nodes"]["bad"]["error"]
    assert rec["nodes"]["after2"]["status"] == "skipped" and "'bad' failed" in rec["nodes"]["after2"]["error"]
    assert rec["nodes"]["s2"]["status"] == "ok"
    assert (tmp_path / "run" / "outputs" / "s2").is_dir() and not (tmp_path / "run" / "outputs" / "after2").exists()


def test_without_keep_going_the_first_failure_stops_the_run(chain_registry, tmp_path):
    g = validate(FAILING, chain_registry)
    with pytest.raises(NodeError, match="kaput"):
        run_graph(g, cache=Cache(tmp_path / "c"), run_dir=tmp_path / "run", workers=1)
    rec = json.loads((tmp_path / "run" / "run.json").read_text())
    assert rec["nodes"]["bad"]["status"] == "failed"
    assert {rec["nodes"][n]["status"] for n in ("after", "after2")} == {"skipped"}


def test_cli_keep_going_exits_non_zero_and_marks_the_failed_node(chain_registry, tmp_path, monkeypatch, capsys):
    graph = tmp_path / "failing.yaml"
    graph.write_text(json.dumps(FAILING))  # JSON is YAML
    run_dir = tmp_path / "run"
    monkeypatch.setattr(registry, "_default", chain_registry)  # the CLI's process-wide registry, with the test ops
    code = main(["run", str(graph), "--keep-going", "--quiet", "--cache-dir", str(tmp_path / "c"),
                 f"hydra.run.dir={run_dir}"])
    assert code == 1
    err = capsys.readouterr().err
    assert "kaput" in err and "1 node(s) failed (bad)" in err
    rec = json.loads((run_dir / "run.json").read_text())
    assert rec["nodes"]["bad"]["status"] == "failed" and rec["nodes"]["s2"]["status"] == "ok"
    assert (run_dir / "outputs" / "s2" / "metrics.json").exists()


def test_report_run_section_marks_the_failed_node():
    from splatbridge.nodes.report import run_section_html

    html = run_section_html({"graph": "g", "nodes": {
        "ok": {"op": "x.y", "hit": False, "seconds": 0.1, "inputs": {}, "status": "ok"},
        "bad": {"op": "x.z", "hit": False, "seconds": 0.0, "inputs": {}, "status": "failed", "error": "boom <here>"},
    }})
    assert '<tr class="failed"><td>bad</td>' in html and "failed: boom &lt;here&gt;" in html
    assert "1 failed: bad" in html


# ---- resources


def _plugin(tmp_path, monkeypatch):
    pkg = tmp_path / "resplug"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "ops.py").write_text(textwrap.dedent("""
        import threading
        import time

        from splatbridge import node
        from splatbridge.artifacts import Metrics

        ACTIVE = {"lib": 0, "op": 0, "max_lib": 0, "max_op": 0, "free": 0, "max_free": 0}
        LOCK = threading.Lock()


        def _enter(kind):
            with LOCK:
                ACTIVE[kind] += 1
                ACTIVE["max_" + kind] = max(ACTIVE["max_" + kind], ACTIVE[kind])
            time.sleep(0.15)
            with LOCK:
                ACTIVE[kind] -= 1


        @node("resplug.lib", version="1", resources={"fragile_lib": 1})
        def lib(*, i: int = 0) -> Metrics:
            _enter("lib")
            return Metrics({"i": float(i)})


        @node("resplug.unsafe", version="1", thread_safe=False)
        def unsafe(*, i: int = 0) -> Metrics:
            _enter("op")
            return Metrics({"i": float(i)})


        @node("resplug.free", version="1")
        def free(*, i: int = 0) -> Metrics:
            _enter("free")
            return Metrics({"i": float(i)})
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("SPLATBRIDGE_PLUGINS", "resplug.ops")
    import importlib

    reg = discover()
    return reg, importlib.import_module("resplug.ops")


def test_nodes_sharing_a_resource_never_overlap(tmp_path, monkeypatch):
    reg, mod = _plugin(tmp_path, monkeypatch)
    nodes = {}
    for i in range(3):
        nodes[f"l{i}"] = {"op": "resplug.lib", "params": {"i": i}}
        nodes[f"u{i}"] = {"op": "resplug.unsafe", "params": {"i": i}}
        nodes[f"f{i}"] = {"op": "resplug.free", "params": {"i": i}}
    g = validate({"name": "res", "nodes": nodes, "outputs": list(nodes)}, reg)
    res = run_graph(g, cache=Cache(tmp_path / "c"), workers=4)
    assert sorted(res.misses) == sorted(nodes)
    assert mod.ACTIVE["max_lib"] == 1 and mod.ACTIVE["max_op"] == 1
    assert mod.ACTIVE["max_free"] >= 2  # unconstrained nodes still run side by side
    spec = reg.get("resplug.unsafe")
    assert spec.needs() == {"op:resplug.unsafe": 1} and reg.get("resplug.lib").needs() == {"fragile_lib": 1}


def test_a_resource_capacity_above_one_allows_that_many(tmp_path, monkeypatch):
    reg, mod = _plugin(tmp_path, monkeypatch)
    nodes = {f"l{i}": {"op": "resplug.lib", "params": {"i": i}} for i in range(4)}
    g = validate({"name": "res2", "nodes": nodes, "outputs": list(nodes)}, reg)
    run_graph(g, cache=Cache(tmp_path / "c"), workers=4, resources={"fragile_lib": 2})
    assert mod.ACTIVE["max_lib"] == 2


def test_keys_and_source_hashing_happen_on_the_scheduling_thread(chain_registry, tmp_path, monkeypatch):
    from splatbridge import cache as cache_mod

    threads = set()
    real = cache_mod.code_identity

    def spy(*a, **k):
        threads.add(threading.current_thread().name)
        return real(*a, **k)

    monkeypatch.setattr("splatbridge.runner.code_identity", spy)
    g = validate(FAILING["nodes"] and {"name": "c", "nodes": {k: v for k, v in FAILING["nodes"].items()
                                                              if k in ("a", "s1", "s2")}, "outputs": ["s2"]},
                 chain_registry)
    run_graph(g, cache=Cache(tmp_path / "c"), workers=2)
    assert threads == {threading.current_thread().name}


def test_run_leaves_torch_thread_count_as_it_found_it(chain_registry, tmp_path, monkeypatch):
    import torch

    before = torch.get_num_threads()
    monkeypatch.setenv("SPLATBRIDGE_TORCH_THREADS", "1")
    g = validate({"name": "t", "nodes": {"a": {"op": "test.const"}}, "outputs": ["a"]}, chain_registry)
    run_graph(g, cache=Cache(tmp_path / "c"))
    assert torch.get_num_threads() == before


# ---- cache verify


def test_cache_verify_reports_and_quarantines_corrupt_entries(chain_registry, tmp_path, capsys):
    cache = Cache(tmp_path / "c")
    g = validate({k: v for k, v in FAILING.items() if k != "nodes"} | {
        "nodes": {k: v for k, v in FAILING["nodes"].items() if k in ("a", "s1", "s2")}, "outputs": ["s2"]},
        chain_registry)
    res = run_graph(g, cache=cache)
    assert main(["cache", "verify", "--cache-dir", str(cache.root)]) == 0
    assert "all intact" in capsys.readouterr().out
    m = res.manifests["s1"]
    blob = cache.blobs / next(iter(m.files.values()))
    blob.write_bytes(b'{"tampered": true}')
    (cache.keys / f"{res.manifests['a'].key}.json").write_text("{not json")
    code = main(["cache", "verify", "--cache-dir", str(cache.root)])
    out = capsys.readouterr().out
    assert code == 1
    assert f"corrupt blob  {blob.name[:16]}" in out
    assert f"broken entry  {m.key[:16]}" in out and "test.add" in out
    assert f"broken entry  {res.manifests['a'].key[:16]}" in out and "unreadable manifest" in out
    assert (cache.root / "quarantine" / "blobs" / blob.name).exists() and not blob.exists()
    assert (cache.root / "quarantine" / "keys" / f"{m.key}.json").exists()
    assert not (cache.keys / f"{m.key}.json").exists() and (cache.keys / f"{res.manifests['s2'].key}.json").exists()
    assert main(["cache", "verify", "--cache-dir", str(cache.root)]) == 0  # what remains is intact
    again = run_graph(g, cache=cache)
    assert sorted(again.misses) == ["a", "s1"] and again.hits == ["s2"]  # early cutoff: same outputs
    assert os.listdir(cache.root / "quarantine" / "keys")
