"""3DGS PLY files as graph nodes: write atomically and verify, read any INRIA-layout PLY.

The format itself (INRIA layout, SH degree 0-3, part_id and binding columns) lives in
``splatbridge.artifacts.write_gaussians_ply`` / ``read_gaussians_ply``; these nodes add the file path,
the atomic replace and the read-back check.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import Field

from splatbridge import InputError, InputPath, NodeError, atomic, node
from splatbridge.artifacts import Gaussians, read_gaussians_ply, write_gaussians_ply

_FIELDS = ("means", "log_scales", "quats", "logit_opacities", "sh", "part_id",
           "bind_face", "bind_bary", "bind_offset", "bind_rot")


def save_ply_fn(gaussians: Gaussians, path: str | os.PathLike) -> Path:
    """Write ``gaussians`` to ``path`` (``splatbridge.atomic``: temp file beside it + rename), re-read and compare."""
    path = Path(path).expanduser()
    if path.suffix.lower() != ".ply":
        raise InputError(f"gaussians.save_ply: path must end in .ply, got '{path}'")
    if not path.parent.is_dir():
        raise InputError(f"gaussians.save_ply: folder '{path.parent}' does not exist")
    if path.is_dir():
        raise InputError(f"gaussians.save_ply: '{path}' is a folder; give a file path ending in .ply")
    try:
        with atomic.target(path) as tmp:
            write_gaussians_ply(gaussians, tmp)
            back = read_gaussians_ply(tmp)
            for name in _FIELDS:
                a, b = getattr(gaussians, name), getattr(back, name)
                if (a is None) != (b is None) or (a is not None and not np.array_equal(a, b)):
                    raise NodeError(f"gaussians.save_ply: '{name}' read back from '{path}' differs from what was "
                                    f"written", op="gaussians.save_ply")
    except OSError as exc:
        raise NodeError(f"gaussians.save_ply: cannot write '{path}' ({exc.strerror or exc})",
                        op="gaussians.save_ply") from exc
    return path


@node("gaussians.save_ply", version="1", always_run=True)
def save_ply(gaussians: Gaussians, *, path: Annotated[str, Field(min_length=1, description="output .ply file")]) -> Gaussians:
    """Write an INRIA-layout 3DGS PLY (viewers open it) and pass the Gaussians through unchanged."""
    save_ply_fn(gaussians, path)
    return gaussians


@node("gaussians.load_ply", version="1")
def load_ply(*, path: Annotated[InputPath, Field(min_length=1, description="3DGS .ply file to read")]) -> Gaussians:
    """Read a 3DGS PLY from any tool (INRIA layout, SH degree 0-3; extra columns and elements ignored)."""
    return read_gaussians_ply(Path(path).expanduser())
