"""Cache behaviour, asserted from the run record: which nodes hit and which ran."""

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from splatbridge.cache import Cache
from splatbridge.graph import validate
from splatbridge.registry import discover
from splatbridge.runner import run_graph

CHAIN = {
    "name": "chain",
    "params": {"k": 2.0},
    "nodes": {
        "a": {"op": "test.const", "params": {"value": 1.0}},
        "b": {"op": "test.add", "inputs": {"a": "a"}, "params": {"k": "${params.k}"}},
        "c": {"op": "test.clamp", "inputs": {"a": "b"}, "params": {"hi": 100.0}},
        "d": {"op": "test.add", "inputs": {"a": "c"}},
        "side": {"op": "test.add", "inputs": {"a": "a"}, "params": {"k": 10.0}},
    },
    "outputs": ["d", "side"],
}


def run(data, reg, cache, **kw):
    return run_graph(validate(data, reg), cache=cache, **kw)


def with_(data, path, value):
    import copy

    d = copy.deepcopy(data)
    node = d
    *head, last = path.split(".")
    for k in head:
        node = node[k]
    node[last] = value
    return d


def test_second_run_is_all_hits(chain_registry, tmp_path):
    cache = Cache(tmp_path / "c")
    first = run(CHAIN, chain_registry, cache)
    assert sorted(first.misses) == ["a", "b", "c", "d", "side"]
    assert first.artifact("d")["value"] == 4.0
    second = run(CHAIN, chain_registry, cache)
    assert sorted(second.hits) == ["a", "b", "c", "d", "side"] and second.misses == []
    assert second.artifact("d")["value"] == 4.0  # loaded from the cache


def test_param_change_misses_only_affected_nodes(chain_registry, tmp_path):
    cache = Cache(tmp_path / "c")
    run(CHAIN, chain_registry, cache)
    res = run(with_(CHAIN, "params.k", 3.0), chain_registry, cache)
    assert sorted(res.misses) == ["b", "c", "d"]
    assert sorted(res.hits) == ["a", "side"]
    assert res.artifact("d")["value"] == 5.0


def test_node_version_change_misses_node_and_dependents(chain_registry, tmp_path, monkeypatch):
    cache = Cache(tmp_path / "c")
    run(CHAIN, chain_registry, cache)
    monkeypatch.setattr(chain_registry.ops["test.clamp"], "version", "2")
    res = run(CHAIN, chain_registry, cache)
    assert res.misses == ["c"]  # c re-ran; its output is identical, so d hits (early cutoff)
    assert "d" in res.hits


def test_early_cutoff(chain_registry, tmp_path):
    cache = Cache(tmp_path / "c")
    run(CHAIN, chain_registry, cache)
    res = run(with_(CHAIN, "nodes.c.params.hi", 50.0), chain_registry, cache)  # 3 < 50: same output
    assert res.misses == ["c"]
    assert sorted(res.hits) == ["a", "b", "d", "side"]
    res = run(with_(CHAIN, "nodes.c.params.hi", 2.5), chain_registry, cache)  # now the output changes
    assert sorted(res.misses) == ["c", "d"]
    assert res.artifact("d")["value"] == 3.5


def test_source_change_of_an_imported_helper_invalidates(tmp_path, monkeypatch):
    pkg = tmp_path / "srcplug"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "helper.py").write_text("OFFSET = 1.0\n")
    (pkg / "ops.py").write_text(textwrap.dedent("""
        from splatbridge import node
        from splatbridge.artifacts import Metrics
        from . import helper

        @node("srcplug.value", version="1")
        def value(*, x: float = 1.0) -> Metrics:
            return Metrics({"v": x + helper.OFFSET})
    """))
    (pkg / "other.py").write_text(textwrap.dedent("""
        from splatbridge import node
        from splatbridge.artifacts import Metrics

        @node("srcplug.pass", version="1")
        def passthrough(m: Metrics) -> Metrics:
            return Metrics(dict(m.values))
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("SPLATBRIDGE_PLUGINS", "srcplug.ops,srcplug.other")
    reg = discover()
    g = {"name": "src", "nodes": {"v": {"op": "srcplug.value"}, "p": {"op": "srcplug.pass", "inputs": {"m": "v"}}},
         "outputs": ["p"]}
    cache = Cache(tmp_path / "c")
    assert sorted(run(g, reg, cache).misses) == ["p", "v"]
    assert sorted(run(g, reg, cache).hits) == ["p", "v"]
    time.sleep(0.01)
    (pkg / "helper.py").write_text("OFFSET = 1.0  # an edit to a helper module\n")
    res = run(g, reg, cache)
    # the helper changed: v re-runs (its code hash changed); its output is the same, so p hits
    assert res.misses == ["v"] and res.hits == ["p"]


def test_input_file_change_misses_the_reader(chain_registry, tmp_path):
    f = tmp_path / "value.txt"
    f.write_text("1.5")
    g = {"name": "file", "nodes": {"r": {"op": "test.read_value", "params": {"path": str(f)}},
                                   "b": {"op": "test.add", "inputs": {"a": "r"}}}, "outputs": ["b"]}
    cache = Cache(tmp_path / "c")
    assert sorted(run(g, chain_registry, cache).misses) == ["b", "r"]
    assert sorted(run(g, chain_registry, cache).hits) == ["b", "r"]
    f.write_text("2.5")
    res = run(g, chain_registry, cache)
    assert sorted(res.misses) == ["b", "r"]
    assert res.artifact("b")["value"] == 3.5


def test_corrupt_blob_is_detected_and_recomputed(chain_registry, tmp_path):
    cache = Cache(tmp_path / "c")
    first = run(CHAIN, chain_registry, cache)
    m = first.manifests["b"]
    blob = cache.blobs / next(iter(m.files.values()))
    blob.write_bytes(blob.read_bytes()[:10])  # truncated
    with pytest.warns(UserWarning, match="corrupt"):
        res = run(CHAIN, chain_registry, cache)
    # b and c hold equal Metrics, so they share one content-addressed blob: b is recomputed and its store
    # rewrites the damaged blob (a blob under the right name is checked before it is trusted), so c hits
    assert res.misses == ["b"] and "c" in res.hits
    assert res.artifact("d")["value"] == 4.0
    # a damaged manifest is a miss too
    (cache.keys / f"{first.manifests['a'].key}.json").write_text("{not json")
    with pytest.warns(UserWarning, match="damaged manifest"):
        res = run(CHAIN, chain_registry, cache)
    assert "a" in res.misses


def test_failed_node_stops_cleanly_and_keeps_finished_nodes(chain_registry, tmp_path):
    from splatbridge.errors import NodeError

    g = with_(CHAIN, "nodes.boom", {"op": "test.fail", "inputs": {"a": "d"}, "params": {"message": "kaput"}})
    g["outputs"] = ["boom", "side"]
    cache = Cache(tmp_path / "c")
    with pytest.raises(NodeError) as ei:
        run(g, chain_registry, cache, run_dir=tmp_path / "run")
    msg = str(ei.value)
    assert "node 'boom'" in msg and "test.fail" in msg and "kaput" in msg and "chain_nodes.fail" in msg
    rec = json.loads((tmp_path / "run" / "run.json").read_text())
    assert rec["nodes"]["boom"]["status"] == "failed"
    # nodes that finished are cached: a fixed graph re-uses them
    res = run(CHAIN, chain_registry, cache)
    assert {"a", "b", "c", "d"} <= set(res.hits)
    assert not (tmp_path / "run" / "outputs" / "boom").exists()


def test_independent_nodes_run_in_parallel(chain_registry, tmp_path):
    g = {"name": "par", "nodes": {"a": {"op": "test.const"},
                                  "s1": {"op": "test.sleep", "inputs": {"a": "a"}, "params": {"seconds": 0.4, "tag": "1"}},
                                  "s2": {"op": "test.sleep", "inputs": {"a": "a"}, "params": {"seconds": 0.4, "tag": "2"}},
                                  "j": {"op": "test.sum", "inputs": {"a": "s1", "b": "s2"}}}, "outputs": ["j"]}
    events = []
    res = run(g, chain_registry, Cache(tmp_path / "c"), workers=2, on_event=lambda **e: events.append(e))
    starts = {e["node"]: i for i, e in enumerate(events) if e["kind"] == "node_start"}
    ends = {e["node"]: i for i, e in enumerate(events) if e["kind"] == "node_end"}
    # both sleepers started before either finished: they overlapped
    assert max(starts["s1"], starts["s2"]) < min(ends["s1"], ends["s2"])
    assert res.artifact("j")["value"] == 2.0


def test_run_dir_has_outputs_and_record(chain_registry, tmp_path):
    res = run(CHAIN, chain_registry, Cache(tmp_path / "c"), run_dir=tmp_path / "run")
    rec = json.loads((tmp_path / "run" / "run.json").read_text())
    assert set(rec["nodes"]) == {"a", "b", "c", "d", "side"}
    for n in rec["nodes"].values():
        assert set(n) >= {"op", "key", "hit", "seconds", "peak_rss_mb"} and n["peak_rss_mb"] > 0
    out = json.loads((tmp_path / "run" / "outputs" / "d" / "metrics.json").read_text())
    assert out["values"]["value"] == res.artifact("d")["value"]
    assert not (tmp_path / "run" / "outputs" / "a").exists()  # only graph outputs are written


def test_two_processes_one_consistent_entry(tmp_path):
    from sbtest import SPLATBRIDGE, subprocess_env

    calls = tmp_path / "calls.txt"
    graph = tmp_path / "g.yaml"
    graph.write_text(textwrap.dedent("""
        name: racing
        nodes:
          a: {op: test.const, params: {value: 7.0}}
          s: {op: test.sleep, inputs: {a: a}, params: {seconds: 1.0, tag: x}}
        outputs: [s]
    """))
    env = subprocess_env(SPLATBRIDGE_CACHE=tmp_path / "shared", CHAIN_CALLS_FILE=calls)
    procs = [subprocess.Popen(SPLATBRIDGE + ["run", str(graph), "--json", f"hydra.run.dir={tmp_path}/r{i}"],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    recs = [json.loads(o[0].strip().splitlines()[-1]) for o in outs]
    assert recs[0]["nodes"]["s"]["key"] == recs[1]["nodes"]["s"]["key"]
    assert calls.read_text().count("sleepx") == 1  # the second process waited on the lock, then hit
    assert sorted(r["nodes"]["s"]["hit"] for r in recs) == [False, True]
    cache = Cache(tmp_path / "shared")
    assert cache.lookup(recs[0]["nodes"]["s"]["key"]) is not None


def test_gc_respects_max_size(chain_registry, tmp_path):
    cache = Cache(tmp_path / "c")
    run(CHAIN, chain_registry, cache)
    assert len(cache.entries()) == 5
    res = cache.gc(max_size=0)
    assert res["size"] == 0 and cache.entries() == []
    assert sorted(run(CHAIN, chain_registry, cache).misses) == ["a", "b", "c", "d", "side"]


def test_always_run_export_rewrites_a_deleted_file(chain_registry, tmp_path):
    out = tmp_path / "exported.txt"
    g = {"name": "exp", "nodes": {"a": {"op": "test.const", "params": {"value": 5.0}},
                                  "e": {"op": "test.export", "inputs": {"a": "a"}, "params": {"path": str(out)}},
                                  "b": {"op": "test.add", "inputs": {"a": "e"}}}, "outputs": ["b"]}
    cache = Cache(tmp_path / "c")
    run(g, chain_registry, cache)
    out.unlink()
    res = run(g, chain_registry, cache)
    assert out.read_text() == "5.0"
    assert res.misses == ["e"] and sorted(res.hits) == ["a", "b"]  # same output: downstream still hits
