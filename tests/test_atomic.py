"""splatbridge.atomic: temp beside the target + rename, nothing left on failure, and modes that follow the
umask (mkstemp/mkdtemp would give 0600/0700, which a rename keeps) — for every writer built on it: cache
entries, run dirs, outputs and exports."""

import os
import stat
from contextlib import contextmanager

import pytest

from splatbridge import atomic
from splatbridge.cache import Cache
from splatbridge.graph import load_graph
from splatbridge.registry import get_registry
from splatbridge.runner import run_graph


@contextmanager
def umask(mask: int):
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def _modes(root):
    """{relative path: permission bits} of everything below root."""
    return {str(p.relative_to(root)): stat.S_IMODE(p.lstat().st_mode) for p in root.rglob("*")}


def test_target_writes_atomically_and_cleans_up(tmp_path):
    path = tmp_path / "a.txt"
    atomic.write_text(path, "one")
    with pytest.raises(RuntimeError):
        with atomic.target(path) as tmp:
            tmp.write_text("half")
            raise RuntimeError("refused")
    assert path.read_text() == "one" and sorted(os.listdir(tmp_path)) == ["a.txt"]
    with atomic.target(path, suffix=".tmp.glb") as tmp:
        assert tmp.parent == tmp_path and tmp.name.endswith(".tmp.glb") and tmp.read_bytes() == b""
        tmp.write_text("two")
    assert path.read_text() == "two" and sorted(os.listdir(tmp_path)) == ["a.txt"]


def test_target_dir_replaces_a_folder_whole(tmp_path):
    out = tmp_path / "out"
    with atomic.target_dir(out) as tmp:
        (tmp / "old.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic.target_dir(out) as tmp:
            (tmp / "new.txt").write_text("new")
            raise RuntimeError("refused")
    assert sorted(os.listdir(out)) == ["old.txt"]
    with atomic.target_dir(out) as tmp:
        (tmp / "new.txt").write_text("new")
    assert sorted(os.listdir(out)) == ["new.txt"] and sorted(os.listdir(tmp_path)) == ["out"]


@pytest.mark.parametrize("mask, file_mode, dir_mode", [(0o022, 0o644, 0o755), (0o027, 0o640, 0o750)])
def test_writers_follow_the_umask(tmp_path, mask, file_mode, dir_mode):
    with umask(mask):
        atomic.write_bytes(tmp_path / "f.bin", b"x")
        with atomic.target(tmp_path / "g.bin") as tmp:
            tmp.write_bytes(b"y")
        with atomic.target_dir(tmp_path / "d") as tmp:
            (tmp / "inner.txt").write_text("z")
        d = atomic.temp_dir(tmp_path, ".staging-")
    modes = _modes(tmp_path)
    assert modes.pop(d.name) == dir_mode
    assert modes == {"f.bin": file_mode, "g.bin": file_mode, "d": dir_mode, "d/inner.txt": file_mode}


def test_run_dir_and_cache_follow_umask_022(tmp_path):
    """Outputs, run.json and cache entries are 0644 files in 0755 folders under umask 022."""
    graph = tmp_path / "g.yaml"
    graph.write_text("name: modes\ndescription: one mesh\n"
                     "nodes:\n  mesh: {op: mesh.primitive, params: {shape: torus, size: 10.0}}\noutputs: [mesh]\n")
    with umask(0o022):
        g = load_graph(graph, registry=get_registry())
        run_graph(g, cache=Cache(tmp_path / "cache"), run_dir=tmp_path / "run")
    modes = {**{"run/" + k: v for k, v in _modes(tmp_path / "run").items()},
             **{"cache/" + k: v for k, v in _modes(tmp_path / "cache").items()}}
    assert "run/outputs/mesh/mesh.ply" in modes and "run/run.json" in modes
    assert any(k.startswith("cache/keys/") for k in modes) and any(k.startswith("cache/blobs/") for k in modes)
    for path, mode in modes.items():
        want = 0o755 if (tmp_path / path).is_dir() else 0o644
        assert mode == want, f"{path}: {oct(mode)}, expected {oct(want)}"
