"""The op manifest: validate / nodes / describe without importing methods, same answers as the real registry."""

import json
import os
import subprocess
import sys

import pytest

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


_EXPLAIN_KEYS = """
import json, sys
from splatbridge.cache import key_of
from splatbridge.runner import key_identity as identity
from splatbridge.graph import load_graph, shipped_graphs
from splatbridge.manifest import registry
from splatbridge.registry import discover
from splatbridge.runner import code_identity_of, import_closure, node_material


def keys(reg, fast):
    out, stale = {}, []
    for name, path in shipped_graphs().items():
        try:
            g = load_graph(path, registry=reg)
        except GraphError:  # a graph being edited (checked by the graph tests): both sides skip it
            continue
        for n in g.order:
            b = g.nodes[n]
            ins = {i.name: None for i in b.spec.inputs}
            ins.update({inp: "digest-of-" + src for inp, src in b.inputs.items()})
            if fast:  # as explain does
                if b.spec.stored_identity() is None:
                    stale.append(b.spec.op)
                material, modules = node_material(b, ins, *identity(b.spec))
            else:  # as run_graph does
                ident = code_identity_of(b.spec)
                import_closure(b.spec, ident)
                material, modules = node_material(b, ins, ident)
            out[name + "/" + n] = {**material, "modules": modules, "key": key_of(material)}
    return out, stale


fast, stale = keys(registry(), True)
heavy = sorted(m for m in ("torch", "warp", "OCP", "pymeshlab", "build123d") if m in sys.modules)
real, _ = keys(discover(), False)
print(json.dumps({"fast": fast, "real": real, "heavy": heavy, "stale": stale}))
"""


@pytest.mark.slow
def test_explain_keys_from_the_manifest_equal_run_keys(tmp_path):
    """explain keys every node of every shipped graph from the stored manifest alone (no method imported)
    and gets the keys a run computes from the imported modules, given the same input digests."""
    env = {**os.environ, "SPLATBRIDGE_CACHE": str(tmp_path)}
    for attempt in range(3):  # a source edited meanwhile (a shared working tree) rebuilds the manifest: retry
        build = subprocess.run([sys.executable, "-m", "splatbridge.cli", "nodes", "--refresh"], env=env,
                               capture_output=True, text=True, timeout=600)
        assert build.returncode == 0, build.stderr[-2000:]
        p = subprocess.run([sys.executable, "-c", _EXPLAIN_KEYS], env=env, capture_output=True, text=True,
                           timeout=600)
        assert p.returncode == 0, p.stderr[-2000:]
        res = json.loads(p.stdout.strip().splitlines()[-1])
        if res["heavy"] == [] and res["stale"] == []:
            break
    assert res["heavy"] == [] and res["stale"] == [], (res["heavy"], res["stale"])  # manifest, no import
    fast, real = res["fast"], res["real"]
    assert len(real) > 50 and set(fast) == set(real)
    differ = {k: sorted(m for m in set(real[k]["modules"]) | set(fast[k]["modules"])
                        if real[k]["modules"].get(m) != fast[k]["modules"].get(m))
              or sorted(f for f in real[k] if real[k][f] != fast[k].get(f)) for k in real if fast[k]["key"] != real[k]["key"]}
    assert not differ, differ


_CACHED_RUN = """
import sys
from splatbridge.cli import main
rc = main(['run', 'quickstart', 'params.n=1500', 'params.views=2', 'params.size=24', 'nodes.surface.params.resolution=24',
           'nodes.geometry.params.n_samples=1500', '--quiet', 'hydra.run.dir=' + sys.argv[1]])
print(rc, sorted(m for m in ('torch', 'warp', 'OCP', 'pymeshlab', 'build123d') if m in sys.modules))
"""


@pytest.mark.slow
def test_a_cached_run_imports_no_method_library(tmp_path):
    """A run whose every node hits keys from the stored manifest and loads no method: the cached demo
    pays for its hits, not for importing torch, Warp and OCCT (12.5 s -> 7 s on the bridge)."""
    env = {**os.environ, "SPLATBRIDGE_CACHE": str(tmp_path / "cache")}
    first = subprocess.run([sys.executable, "-c", _CACHED_RUN, str(tmp_path / "a")], env=env, capture_output=True,
                           text=True, timeout=600)
    assert first.returncode == 0 and first.stdout.split()[0] == "0", first.stderr[-2000:]
    assert "warp" in first.stdout  # the first run computed, so it imported its methods
    for attempt in range(3):  # a source edited meanwhile (a shared working tree) makes its entry stale: retry
        second = subprocess.run([sys.executable, "-c", _CACHED_RUN, str(tmp_path / f"b{attempt}")], env=env,
                                capture_output=True, text=True, timeout=600)
        assert second.returncode == 0, second.stderr[-2000:]
        if second.stdout.strip().endswith("[]"):
            break
    assert second.stdout.strip().splitlines()[-1] == "0 []", second.stdout
    a = (tmp_path / "a" / "outputs" / "geometry").rglob("*")
    b = (tmp_path / f"b{attempt}" / "outputs" / "geometry").rglob("*")
    assert sorted(p.name for p in a) == sorted(p.name for p in b)  # the hit wrote the same outputs
