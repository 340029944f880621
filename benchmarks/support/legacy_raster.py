"""The rasteriser as it was before issue 19 (commit LEGACY_COMMIT), importable beside today's, for old-vs-new
ratios measured in one process (benchmarks/fit.py --step, benchmarks/raster.py --versus-legacy).
It lives in benchmarks/support/ so the benchmark smoke test (every benchmarks/*.py) does not take it for one.

The four files of the kernel family are read from git (``git show``) into a temporary package, so nothing
is copied into the tree; its Warp module compiles once (~2 s) under its own name and cache entry.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
import tempfile
from pathlib import Path

LEGACY_COMMIT = "bae8599"  # 3σ tile cut, dynamic backward schedule, per-call Warp views (issue 19 baseline)
FILES = ("kernels.py", "autograd.py", "reference.py", "surfel_kernels.py")
ROOT = Path(__file__).resolve().parents[2]
_CACHE: dict[str, object] = {}


def load(commit: str = LEGACY_COMMIT):
    """The ``autograd`` module of ``nodes/render`` at ``commit`` (its ``rasterize``, ``set_threads``, ...)."""
    if commit in _CACHE:
        return _CACHE[commit]
    tmp = Path(tempfile.mkdtemp(prefix="splat_legacy_"))
    pkg = tmp / f"legacy_render_{commit}"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(f'"""nodes/render at {commit} (benchmark baseline)."""\n')
    for name in FILES:
        try:
            text = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:nodes/render/{name}"], check=True,
                                  capture_output=True, text=True).stdout
        except (OSError, subprocess.CalledProcessError) as e:
            raise RuntimeError(f"legacy_raster: cannot read nodes/render/{name} at {commit} from git "
                               f"(needs a git checkout with that commit): {e}") from e
        (pkg / name).write_text(text)
    sys.path.insert(0, str(tmp))
    mod = importlib.import_module(f"{pkg.name}.autograd")
    _CACHE[commit] = mod
    return mod
