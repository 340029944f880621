"""A broken native wheel breaks only the op groups that use it (nodes/_native.py), not every built-in group."""

import json
import os
import subprocess
import sys


def test_broken_pymeshlab_marks_only_its_groups(tmp_path):
    (tmp_path / "pymeshlab.py").write_text("raise ImportError('pymeshlab wheel is broken (test)')\n")
    code = ("import json; from splatbridge.registry import discover; r = discover(); "
            "print(json.dumps({p.name: bool(p.error) for p in r.plugins if p.distribution == 'splatbridge'}))")
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    broken = {name for name, err in json.loads(p.stdout.strip().splitlines()[-1]).items() if err}
    assert broken == {"evaluate", "extract", "repair"}
