"""Helpers shared by tests that call the CLI in a subprocess (a module, not conftest: several conftest.py
files exist, so `from conftest import ...` would pick whichever was imported last)."""

import os
import sys
from pathlib import Path

ENGINE_TESTS = Path(__file__).parent / "engine"
SPLATBRIDGE = [sys.executable, "-m", "splatbridge.cli"]


def subprocess_env(**extra) -> dict:
    """The test environment for a CLI subprocess, with the cheap test ops of tests/engine/chain_nodes.py."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ENGINE_TESTS)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    env["SPLATBRIDGE_PLUGINS"] = "chain_nodes"
    env.update({k: str(v) for k, v in extra.items()})
    return env


# gmsh runs in a child process: its bundled OpenCASCADE must not share a process with OCP's
_GMSH_READ = r"""
import json, sys, gmsh
gmsh.initialize(["-noenv"])
gmsh.option.setNumber("General.Terminal", 0)
gmsh.model.occ.importShapes(sys.argv[1])
gmsh.model.occ.synchronize()
print(json.dumps({"surfaces": len(gmsh.model.getEntities(2)), "volumes": len(gmsh.model.getEntities(3)),
                  "bbox": gmsh.model.getBoundingBox(-1, -1)}))
gmsh.finalize()
"""


def gmsh_read(step) -> dict:
    """What a second CAD kernel (gmsh, its own OpenCASCADE) sees in a STEP file: surface and volume counts, bbox."""
    import json
    import subprocess

    out = subprocess.run([sys.executable, "-c", _GMSH_READ, str(step)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])
