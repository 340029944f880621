"""What a cache key covers: the code a node runs (dynamic imports included) and its dependency versions."""

import importlib.metadata
from pathlib import Path
import textwrap

import pytest

from splatbridge import cache as cache_mod
from splatbridge.cache import Cache, code_identity, reset_dependency_memo
from splatbridge.errors import CacheError, NodeError
from splatbridge.explain import explain
from splatbridge.graph import validate
from splatbridge.registry import discover
from splatbridge.runner import run_graph


def _write_pkg(root, name, files: dict[str, str]):
    pkg = root / name
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for fname, src in files.items():
        (pkg / fname).write_text(textwrap.dedent(src))
    return pkg


@pytest.fixture
def fresh_memo():
    reset_dependency_memo()
    yield
    reset_dependency_memo()


def test_literal_dynamic_imports_are_followed(tmp_path, monkeypatch, fresh_memo):
    pkg = _write_pkg(tmp_path, "dynpkg", {
        "entry.py": """
            import importlib

            def a():
                return importlib.import_module("dynpkg.viaimportlib")

            def b():
                return __import__("dynpkg.viadunder", fromlist=["X"])

            def c():
                return importlib.import_module(".viarelative", __package__)
        """,
        "viaimportlib.py": "X = 1\n",
        "viadunder.py": "X = 2\n",
        "viarelative.py": "X = 3\n",
    })
    monkeypatch.syspath_prepend(str(tmp_path))
    ident = code_identity("dynpkg.entry", ("dynpkg",))
    assert {"dynpkg.entry", "dynpkg.viaimportlib", "dynpkg.viadunder", "dynpkg.viarelative"} <= set(ident.modules)
    before = ident.hash
    (pkg / "viadunder.py").write_text("X = 20  # edited\n")
    after = code_identity("dynpkg.entry", ("dynpkg",))
    assert after.hash != before
    assert [m for m in after.modules if after.modules[m] != ident.modules[m]] == ["dynpkg.viadunder"]


def test_computed_or_unresolvable_dynamic_import_fails_naming_the_line(tmp_path, monkeypatch, fresh_memo):
    _write_pkg(tmp_path, "badpkg", {
        "computed.py": """
            import importlib

            def load(name):
                return importlib.import_module(name)
        """,
        "missing.py": """
            def load():
                return __import__("badpkg.not_there")
        """,
        "allowed.py": """
            import importlib

            def load(name):
                return importlib.import_module(name)  # cache-key: dynamic import; a loader, callers pass literals
        """,
    })
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(CacheError) as e:
        code_identity("badpkg.computed", ("badpkg",))
    assert "computed.py:5: import_module(name) imports a module by a computed name" in str(e.value)
    with pytest.raises(CacheError) as e:
        code_identity("badpkg.missing", ("badpkg",))
    assert "missing.py:3: dynamic import of 'badpkg.not_there' does not resolve" in str(e.value)
    assert "badpkg.allowed" in code_identity("badpkg.allowed", ("badpkg",)).modules


def test_a_node_whose_code_cannot_be_keyed_fails_before_anything_runs(tmp_path, monkeypatch, fresh_memo):
    _write_pkg(tmp_path, "unkeyed", {"ops.py": """
        import importlib
        from splatbridge import node
        from splatbridge.artifacts import Metrics

        @node("unkeyed.op", version="1")
        def op(*, name: str = "json") -> Metrics:
            importlib.import_module(name)
            return Metrics({"v": 1.0})
    """})
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("SPLATBRIDGE_PLUGINS", "unkeyed.ops")
    reg = discover()
    g = validate({"name": "u", "nodes": {"x": {"op": "unkeyed.op"}}, "outputs": ["x"]}, reg)
    with pytest.raises(NodeError, match=r"(?s)node .x. \(unkeyed.op\).*computed name"):
        run_graph(g, cache=Cache(tmp_path / "c"))
    assert not list((tmp_path / "c" / "keys").iterdir())


def test_the_fit_keys_the_warp_rasteriser_it_runs():
    reg = discover()
    fit = code_identity(reg.get("fit.gaussians").module, ("splatbridge",))
    assert "splatbridge.nodes.render.autograd" in fit.modules
    assert "splatbridge.nodes.render.kernels" in fit.modules
    assert {"torch", "warp-lang", "numpy"} <= set(fit.dependencies)
    tmpl = code_identity(reg.get("cad.template").module, ("splatbridge",))
    ocp = importlib.metadata.packages_distributions()["OCP"][0]  # cadquery-ocp or cadquery-ocp-novtk
    assert "build123d" in tmpl.dependencies and ocp.lower() in tmpl.dependencies  # OCP under build123d


# ---- dependency versions, with a fake distribution upgraded in place


def _fake_dist(site, name, version, top, requires=()):
    info = site / f"{name}-{version}.dist-info"
    info.mkdir()
    meta = f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n"
    meta += "".join(f"Requires-Dist: {r}\n" for r in requires)
    (info / "METADATA").write_text(meta)
    (info / "top_level.txt").write_text(top + "\n")
    (info / "RECORD").write_text(f"{top}/__init__.py,,\n")
    return info


def _upgrade(site, name, old, new, top, requires=()):
    import shutil

    shutil.rmtree(site / f"{name}-{old}.dist-info")
    _fake_dist(site, name, new, top, requires)
    reset_dependency_memo()


@pytest.fixture
def fake_site(tmp_path, monkeypatch, fresh_memo):
    site = tmp_path / "site"
    site.mkdir()
    for top in ("fakewrap", "fakenative"):
        (site / top).mkdir()
        (site / top / "__init__.py").write_text("")
    _fake_dist(site, "fakewrap", "1.0", "fakewrap", requires=["fakenative>=1", "fakeextra; extra == 'all'"])
    _fake_dist(site, "fakenative", "2.0", "fakenative")
    _write_pkg(tmp_path, "depplug", {
        "ops.py": """
            from importlib.metadata import version

            from splatbridge import node
            from splatbridge.artifacts import Metrics

            import fakewrap  # noqa: F401  (the only thing that ties this op to the fake distributions)


            @node("depplug.wrapped", version="1")
            def wrapped(*, x: float = 1.0) -> Metrics:
                return Metrics({"v": x, "wrap": float(version("fakewrap")), "native": float(version("fakenative"))})
        """,
        "plain.py": """
            from splatbridge import node
            from splatbridge.artifacts import Metrics


            @node("depplug.plain", version="1")
            def plain(m: Metrics, *, k: float = 1.0) -> Metrics:
                return Metrics({k2: v + k for k2, v in m.values.items()})
        """,
    })
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("SPLATBRIDGE_PLUGINS", "depplug.ops,depplug.plain,chain_nodes")
    ENGINE_TESTS = Path(__file__).parent  # not `from conftest`: several conftest modules exist (sbtest.py)

    monkeypatch.syspath_prepend(str(ENGINE_TESTS))
    return site


DEP_GRAPH = {
    "name": "deps",
    "nodes": {
        "w": {"op": "depplug.wrapped"},
        "down": {"op": "depplug.plain", "inputs": {"m": "w"}},
        "a": {"op": "test.const", "params": {"value": 3.0}},
        "side": {"op": "test.add", "inputs": {"a": "a"}},
    },
    "outputs": ["down", "side"],
}


def test_upgrading_a_dependency_misses_its_nodes_and_their_dependants_only(tmp_path, fake_site):
    reg = discover()
    spec = reg.get("depplug.wrapped")
    assert not spec.requires  # nothing declared: found from the import
    deps = code_identity(spec.module, ("splatbridge", "depplug")).dependencies
    assert deps["fakewrap"] == "1.0" and deps["fakenative"] == "2.0" and "fakeextra" not in deps
    assert "fakewrap" not in code_identity(reg.get("depplug.plain").module, ("splatbridge", "depplug")).dependencies
    cache = Cache(tmp_path / "c")
    g = validate(DEP_GRAPH, reg)
    assert sorted(run_graph(g, cache=cache).misses) == ["a", "down", "side", "w"]
    assert sorted(run_graph(g, cache=cache).hits) == ["a", "down", "side", "w"]

    _upgrade(fake_site, "fakewrap", "1.0", "1.1", "fakewrap", requires=["fakenative>=1"])
    rows = {r["node"]: r for r in explain(g, cache)}
    assert rows["w"]["status"] == "miss"
    assert "dependency versions changed: fakewrap 1.0 -> 1.1" in rows["w"]["reasons"]
    assert rows["down"]["status"] == "depends" and rows["a"]["status"] == "hit" and rows["side"]["status"] == "hit"
    res = run_graph(g, cache=cache)
    assert sorted(res.misses) == ["down", "w"] and sorted(res.hits) == ["a", "side"]

    # a native library loaded through the wrapper (not imported by the node) counts too
    _upgrade(fake_site, "fakenative", "2.0", "2.1", "fakenative")
    res = run_graph(g, cache=cache)
    assert sorted(res.misses) == ["down", "w"] and sorted(res.hits) == ["a", "side"]
    assert res.artifact("down")["native"] == pytest.approx(3.1)


def test_source_reads_go_through_one_hook(monkeypatch, fresh_memo):
    """The closure test below simulates edits through cache._read_source; make sure it is the only reader."""
    calls = []
    real = cache_mod._read_source
    monkeypatch.setattr(cache_mod, "_read_source", lambda p: calls.append(p) or real(p))
    cache_mod._src_cache.clear()
    code_identity("splatbridge.nodes.fit.nodes", ("splatbridge",))
    assert any(p.endswith("autograd.py") for p in calls)


def test_module_key_settings_enter_the_key(tmp_path, monkeypatch, fresh_memo):
    _write_pkg(tmp_path, "setplug", {"ops.py": """
        import os

        from splatbridge import node
        from splatbridge.artifacts import Metrics


        def __key_settings__():
            return {"threads": int(os.environ.get("SETPLUG_THREADS", "1"))}


        @node("setplug.op", version="1")
        def op(*, x: float = 1.0) -> Metrics:
            return Metrics({"v": x})
    """})
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("SPLATBRIDGE_PLUGINS", "setplug.ops")
    g = validate({"name": "s", "nodes": {"x": {"op": "setplug.op"}}, "outputs": ["x"]}, discover())
    cache = Cache(tmp_path / "c")
    assert run_graph(g, cache=cache).misses == ["x"]
    assert run_graph(g, cache=cache).hits == ["x"]
    monkeypatch.setenv("SETPLUG_THREADS", "4")
    assert [r["reasons"] for r in explain(g, cache)] == [
        ["settings changed: {'setplug.ops': {'threads': 1}} -> {'setplug.ops': {'threads': 4}}"]]
    assert run_graph(g, cache=cache).misses == ["x"]
