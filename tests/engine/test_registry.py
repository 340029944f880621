"""Plugin discovery: isolation of broken plugins, conflicts naming both distributions, disabling."""

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from splatbridge.errors import PluginError
from splatbridge.registry import discover

ROOT = Path(__file__).parents[2]


def test_builtins_register_through_entry_points():
    reg = discover()
    assert "mesh.primitive" in reg.ops
    assert reg.ops["mesh.primitive"].distribution == "splatbridge"
    assert any(p.name == "mesh" and p.distribution == "splatbridge" for p in reg.plugins)


def test_broken_plugin_is_isolated_and_reported(tmp_path, monkeypatch):
    (tmp_path / "broken_plug.py").write_text("import this_module_does_not_exist\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("SPLATBRIDGE_PLUGINS", "broken_plug,chain_nodes")
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    reg = discover()
    bad = [p for p in reg.plugins if p.name == "broken_plug"]
    assert bad and "this_module_does_not_exist" in bad[0].error
    assert "test.const" in reg.ops  # the plugin after it still loaded
    assert "mesh.primitive" in reg.ops


def test_conflict_names_both_distributions(tmp_path, monkeypatch):
    (tmp_path / "clash_plug.py").write_text(textwrap.dedent("""
        from splatbridge import node
        from splatbridge.artifacts import Mesh

        @node("mesh.primitive")
        def my_primitive(*, n: int = 1) -> Mesh:
            raise NotImplementedError
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("SPLATBRIDGE_PLUGINS", "clash_plug")
    with pytest.raises(PluginError) as ei:
        discover()
    msg = str(ei.value)
    assert "'mesh.primitive'" in msg and "'splatbridge'" in msg and "'dev:clash_plug'" in msg
    assert "own namespace" in msg


def test_bad_node_declaration_is_a_clear_error():
    from splatbridge import node

    with pytest.raises(PluginError, match="namespaced"):
        node("nodot")
    with pytest.raises(PluginError, match="Artifact type"):
        @node("bad.sig")
        def f(x: int) -> None: ...


def test_example_plugin_installs_and_runs_in_a_graph(tmp_path):
    """pip-install plugins/splatbridge-example into a target dir and run a graph that uses it."""
    target = tmp_path / "site"
    pip = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--quiet",
                          "--target", str(target), str(ROOT / "plugins" / "splatbridge-example")],
                         capture_output=True, text=True, timeout=300)
    assert pip.returncode == 0, pip.stderr
    from sbtest import SPLATBRIDGE, subprocess_env

    env = subprocess_env(PYTHONPATH=str(target), SPLATBRIDGE_PLUGINS="")
    nodes = subprocess.run(SPLATBRIDGE + ["nodes", "--verbose"], env=env, capture_output=True, text=True, timeout=300)
    assert nodes.returncode == 0, nodes.stderr
    assert "example.stratified" in nodes.stdout and "splatbridge-example" in nodes.stdout
    graph = tmp_path / "g.yaml"
    graph.write_text(textwrap.dedent("""
        name: plugin_demo
        nodes:
          mesh:    {op: mesh.primitive, params: {shape: sphere, size: 10.0}}
          samples: {op: example.stratified, inputs: {mesh: mesh}, params: {n: 4000}}
          check:   {op: example.sample_check, inputs: {samples: samples, mesh: mesh}}
        outputs: [check]
    """))
    run = subprocess.run(SPLATBRIDGE + ["run", str(graph), "--json", f"hydra.run.dir={tmp_path}/run"], env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    import json

    m = json.loads((tmp_path / "run" / "outputs" / "check" / "metrics.json").read_text())["values"]
    assert m["n"] == 4000
    assert m["max_surface_distance"] < 1e-6  # samples lie on the mesh surface
    assert m["nn_distance_cv"] < 0.6  # stratified: fairly even spacing
    # disabling the plugin by distribution name makes the graph invalid with a clear error
    env["SPLATBRIDGE_DISABLE_PLUGINS"] = "splatbridge-example"
    val = subprocess.run(SPLATBRIDGE + ["validate", str(graph)], env=env, capture_output=True, text=True, timeout=300)
    assert val.returncode == 2 and "unknown op 'example.stratified'" in val.stderr
