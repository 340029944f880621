"""Faults: a process killed while writing a cache entry, a full disk, and concurrent sweeps on one cache."""

import csv
import errno
import json
import os
import subprocess
import sys
import textwrap

import pytest

from sbtest import SPLATBRIDGE, subprocess_env
from splatbridge.cache import Cache
from splatbridge.errors import NodeError
from splatbridge.graph import validate
from splatbridge.runner import run_graph

GRAPH = {"name": "faults", "nodes": {"a": {"op": "test.const", "params": {"value": 2.0}},
                                     "b": {"op": "test.add", "inputs": {"a": "a"}, "params": {"k": 3.0}}},
         "outputs": ["b"]}


def leftovers(root):
    """Temp files anywhere in the cache (a torn write would leave these)."""
    return [p for p in root.rglob("*") if p.is_file() and (p.name.endswith(".tmp") or p.parent.name == "tmp")]


def test_sigkill_while_writing_an_entry_then_recover(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    code = textwrap.dedent(f"""
        import os, signal, sys
        sys.path.insert(0, {str(os.path.join(os.path.dirname(__file__)))!r})
        import splatbridge.cache as C
        real = C._fsync_write
        def dying_write(path, data):
            if path.parent.name == "blobs" and b"5.0" in data:   # node b's blob: die half-way through
                fd = os.open(str(path.parent / ".partial.tmp"), os.O_CREAT | os.O_WRONLY)
                os.write(fd, data[: len(data) // 2])
                os.kill(os.getpid(), signal.SIGKILL)
            return real(path, data)
        C._fsync_write = dying_write
        from splatbridge.graph import validate
        from splatbridge.registry import discover
        from splatbridge.runner import run_graph
        run_graph(validate({json.dumps(GRAPH)!r} and __import__("json").loads({json.dumps(GRAPH)!r}), discover()),
                  cache=C.Cache({str(root)!r}))
    """)
    p = subprocess.run([sys.executable, "-c", code], env=subprocess_env(), capture_output=True, text=True, timeout=300)
    assert p.returncode == -9, p.stderr[-1500:]
    cache = Cache(root)
    # node a's entry was committed before the kill; node b's was not (no manifest, so no torn entry)
    assert [m.op for m in cache.entries()] == ["test.const"]
    from splatbridge.registry import discover

    monkeypatch.setenv("SPLATBRIDGE_PLUGINS", "chain_nodes")  # not os.environ: it leaked into later subprocesses
    monkeypatch.syspath_prepend(os.path.dirname(__file__))
    res = run_graph(validate(GRAPH, discover()), cache=cache)
    assert res.hits == ["a"] and res.misses == ["b"] and res.artifact("b")["value"] == 5.0
    cache.gc()  # stale temp files are removed by gc once older than a minute
    for f in leftovers(root):
        os.utime(f, (0, 0))
    cache.gc()
    assert leftovers(root) == []


def test_full_disk_leaves_no_entry_and_no_temp_files(chain_registry, tmp_path, monkeypatch):
    import splatbridge.cache as C

    root = tmp_path / "cache"
    cache = Cache(root)
    real_fsync = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(C.os, "fsync", full)
    with pytest.raises(NodeError) as ei:
        run_graph(validate(GRAPH, chain_registry), cache=cache, run_dir=tmp_path / "run")
    msg = str(ei.value)
    assert "node 'a'" in msg and "cannot write to the cache" in msg and "No space left" in msg
    monkeypatch.setattr(C.os, "fsync", real_fsync)
    assert cache.entries() == [] and list(cache.blobs.iterdir()) == []
    assert leftovers(root) == []
    assert not (tmp_path / "run" / "outputs" / "b").exists()
    # with space again, the graph runs
    assert run_graph(validate(GRAPH, chain_registry), cache=cache).artifact("b")["value"] == 5.0


SWEEP = textwrap.dedent("""
    name: shared_sweep
    params: {k: 1.0}
    nodes:
      a: {op: test.const, params: {value: 1.0}}
      s: {op: test.sleep, inputs: {a: a}, params: {seconds: 0.3, tag: "k${params.k}"}}
      b: {op: test.add, inputs: {a: s}, params: {k: "${params.k}"}}
    outputs: [b]
""")


def test_two_multiruns_in_separate_processes_share_one_cache(tmp_path):
    g = tmp_path / "shared_sweep.yaml"
    g.write_text(SWEEP)
    calls = tmp_path / "calls.txt"
    env = subprocess_env(SPLATBRIDGE_CACHE=tmp_path / "cache", CHAIN_CALLS_FILE=calls)
    procs = [subprocess.Popen(SPLATBRIDGE + ["run", str(g), "-m", "params.k=1.0,2.0,3.0", f"hydra.sweep.dir={tmp_path}/s{i}"],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-1500:] for o in outs]
    for i in range(2):
        rows = list(csv.DictReader(open(tmp_path / f"s{i}" / "summary.csv")))
        assert sorted(float(r["b.value"]) for r in rows) == [2.0, 3.0, 4.0]
    # every key was computed exactly once across both processes
    lines = calls.read_text().split()
    assert sorted(lines) == sorted(["const", "sleepk1.0", "sleepk2.0", "sleepk3.0", "add", "add", "add"])
    cache = Cache(tmp_path / "cache")
    assert len(cache.entries()) == 7
    assert all(cache.lookup(m.key) is not None for m in cache.entries())


def test_submitit_local_launcher(tmp_path):
    g = tmp_path / "shared_sweep.yaml"
    g.write_text(SWEEP.replace("seconds: 0.3", "seconds: 0.0"))
    env = subprocess_env(SPLATBRIDGE_CACHE=tmp_path / "cache")
    sweep = tmp_path / "sweep"
    p = subprocess.run(SPLATBRIDGE + ["run", str(g), "-m", "params.k=1.0,2.0", "hydra/launcher=submitit_local_2",
                                      f"hydra.sweep.dir={sweep}"], env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    rows = list(csv.DictReader(open(sweep / "summary.csv")))
    assert sorted(float(r["b.value"]) for r in rows) == [2.0, 3.0]
    assert any((sweep / ".submitit").rglob("*_result.pkl")) or (sweep / ".submitit").exists()
