"""STEP source and sink ops: ``cad.load_step`` reads a labelled assembly, ``cad.save_step`` writes one.

The STEP format itself lives in ``splatbridge.cad_io`` (shared with the CadModel/BRep artifacts).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from splatbridge import InputError, InputPath, NodeError, node
from splatbridge.artifacts import CadModel
from splatbridge.artifacts.cad import read_step_assembly
from splatbridge.cad_io import write_step_assembly

COLOR_TOL = 1e-5  # STEP stores colours as reals; OCP reads them back in float32


@node("cad.load_step", version="1")
def load_step(*, path: InputPath) -> CadModel:
    """Read a STEP file (AP203/AP214/AP242) into a CadModel: one part per leaf product, labels from
    product names, colours from the file (grey where none). Bad files raise InputError naming the file."""
    return read_step_assembly(Path(path).expanduser())


def check_step_roundtrip(model: CadModel, path: Path) -> None:
    """Re-read ``path`` and raise NodeError if a part, label or colour of ``model`` did not survive."""
    back = read_step_assembly(path)
    problems = []
    if len(back.parts) != len(model.parts):
        problems.append(f"{len(back.parts)} parts read back, {len(model.parts)} written")
    lost = [lb for lb in model.labels if lb not in back.labels]
    if lost:
        problems.append(f"labels lost: {lost} (read back {back.labels})")
    elif back.labels != list(model.labels):
        problems.append(f"part order changed: {back.labels}")
    else:
        for lb, a, b in zip(model.labels, model.colors, back.colors):
            if np.max(np.abs(np.asarray(a[:3], float) - np.asarray(b[:3], float))) > COLOR_TOL:
                problems.append(f"colour of '{lb}' changed from {a} to {b}")
    if problems:
        raise NodeError(f"cad.save_step: {path} does not round-trip: " + "; ".join(problems))


@node("cad.save_step", version="1", always_run=True)
def save_step(cad: CadModel, *, path: str, overwrite: bool = True) -> CadModel:
    """Write ``cad`` to the user path ``path`` as a STEP assembly (atomically: temp file + rename), re-read
    it and check part count, labels and colours, and pass the model on unchanged (so a graph can save
    and keep going). The cache stores the returned model; the file at ``path`` is the side effect."""
    p = Path(path).expanduser()
    if p.suffix.lower() not in (".step", ".stp"):
        raise InputError(f"cad.save_step: path '{path}' should end in .step or .stp")
    if p.exists() and not overwrite:
        raise InputError(f"cad.save_step: '{path}' exists and overwrite is false")
    if p.is_dir():
        raise InputError(f"cad.save_step: '{path}' is a folder, expected a .step file path")
    try:
        write_step_assembly(cad, p)
    except OSError as exc:  # parent is a file, read-only folder, full disk: the temp file is already removed
        raise NodeError(f"cad.save_step: cannot write '{path}' ({exc.strerror or exc})", op="cad.save_step") from exc
    check_step_roundtrip(cad, p)
    return cad
