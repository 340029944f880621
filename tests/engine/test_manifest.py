"""The op manifest: validate / nodes / describe without importing methods, same answers as the real registry."""

import os
import subprocess
import sys

from splatbridge import manifest
from splatbridge.graph import load_graph, shipped_graphs
from splatbridge.registry import discover


def test_manifest_validates_every_shipped_graph_like_the_real_registry(tmp_path, monkeypatch):
    monkeypatch.setenv("SPLATBRIDGE_CACHE", str(tmp_path))
    fast, real = manifest.registry(), discover()  # not get_registry(): no process-wide state
    assert set(fast.ops) == set(real.ops)
    for op, s in fast.ops.items():
        r = real.ops[op]
        assert s._e["fields"] is not None, f"{op}: params model not rebuilt from the manifest"
        assert (s.version, s.input_names, s.output, s.file_params) == (r.version, r.input_names, r.output, r.file_params)
        assert s.param_fields() == r.param_fields(), op  # what describe prints
    for name, path in shipped_graphs().items():
        a = {n: b.params for n, b in load_graph(path, registry=fast).nodes.items()}
        b = {n: b.params for n, b in load_graph(path, registry=real).nodes.items()}
        assert a == b, name


def test_validate_from_a_stored_manifest_imports_no_method_library(tmp_path):
    env = {"SPLATBRIDGE_CACHE": str(tmp_path)}
    code = ("import sys; from splatbridge.cli import main; rc = main(['validate', 'bridge']); "
            "print(sorted(m for m in ('torch', 'warp', 'OCP', 'pymeshlab', 'build123d') if m in sys.modules))")
    env = {**os.environ, **env}
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr[-2000:]
    assert list((tmp_path / "manifests").glob("*.json")), "no manifest stored"
    second = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert "ok — graph 'bridge'" in second.stdout
    assert second.stdout.strip().splitlines()[-1] == "[]", second.stdout


def test_manifest_key_follows_plugin_sources(tmp_path, monkeypatch):
    (tmp_path / "sb_manifest_plug.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("SPLATBRIDGE_PLUGINS", "sb_manifest_plug")
    k1 = manifest.manifest_key()
    (tmp_path / "sb_manifest_plug.py").write_text("X = 2\n")
    assert manifest.manifest_key() != k1
    monkeypatch.setenv("SPLATBRIDGE_PLUGINS", "")
    assert manifest.manifest_key() != k1
