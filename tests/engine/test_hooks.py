"""Post-run hooks (entry point group splatbridge.hooks): a failing hook is reported, never skipped silently."""

import importlib.metadata as md


def test_report_run_section_is_a_hook():
    eps = {e.name: e.value for e in md.entry_points(group="splatbridge.hooks")}
    assert eps.get("report") == "splatbridge.nodes.report.hooks:add_run_section"


def test_failing_hook_is_reported_and_the_others_run(tmp_path, monkeypatch, capsys):
    (tmp_path / "sb_hooks_mod.py").write_text(
        "CALLS = []\n"
        "def bad(**kw):\n    raise RuntimeError('boom')\n"
        "def good(*, result, run_dir, **future):\n    CALLS.append(run_dir)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    eps = [md.EntryPoint("a_bad", "sb_hooks_mod:bad", "splatbridge.hooks"),
           md.EntryPoint("b_missing", "sb_no_such_module:hook", "splatbridge.hooks"),
           md.EntryPoint("c_good", "sb_hooks_mod:good", "splatbridge.hooks")]
    monkeypatch.setattr(md, "entry_points", lambda group=None: [e for e in eps if e.group == group])
    from splatbridge import app

    app._after_run(object(), tmp_path)
    err = capsys.readouterr().err
    assert "post-run hook 'a_bad'" in err and "RuntimeError: boom" in err
    assert "post-run hook 'b_missing'" in err and "sb_no_such_module" in err
    import sb_hooks_mod

    assert sb_hooks_mod.CALLS == [tmp_path]


def test_engine_imports_no_method():
    import re
    from pathlib import Path

    pat = re.compile(r"^\s*(from|import)\s+splatbridge\.nodes\b|import_module\(\s*[\"']splatbridge\.nodes")
    root = Path(__file__).parents[2] / "splatbridge"
    bad = [f"{p.relative_to(root)}:{i}" for p in root.rglob("*.py")
           for i, line in enumerate(p.read_text().splitlines(), 1)
           if pat.search(line)]
    assert not bad, f"engine modules import methods: {bad}"
