"""`splatbridge view` through the CLI's splatbridge.cli entry point group: help, errors, and that the CLI's own
help does not import the viewer (nodes stay out of the engine)."""

import subprocess
import sys
from pathlib import Path

EXE = str(Path(sys.executable).with_name("splatbridge"))


def _run(*args, cwd):
    return subprocess.run([EXE, *args], capture_output=True, text=True, timeout=120, cwd=cwd)


def test_view_is_a_subcommand_with_its_own_help(tmp_path):
    top = _run("--help", cwd=tmp_path)
    assert top.returncode == 0 and "view" in top.stdout
    r = _run("view", "--help", cwd=tmp_path)
    assert r.returncode == 0 and "usage: splatbridge view" in r.stdout and "--cache-dir" in r.stdout


def test_view_of_a_missing_or_unknown_path_is_an_error(tmp_path):
    r = _run("view", str(tmp_path / "absent.ply"), cwd=tmp_path)
    assert r.returncode == 2 and "absent.ply: no such file or directory" in r.stderr
    (tmp_path / "notes.txt").write_text("x")
    r = _run("view", str(tmp_path / "notes.txt"), cwd=tmp_path)
    assert r.returncode == 2 and "cannot show '.txt' files" in r.stderr and "transforms.json" in r.stderr


def test_cli_help_does_not_import_the_viewer():
    code = ("import sys; from splatbridge.cli import _parser; _parser().format_help(); "
            "print(any(m.startswith('splatbridge.nodes') for m in sys.modules), 'viser' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120).stdout.split()
    assert out == ["False", "False"]
