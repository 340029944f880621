"""The Metrics artifact (a flat dict of named numbers plus provenance, saved as ``metrics.json``) and the
one definition of PSNR every node reports."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ..errors import InputError
from .artifact import Artifact, read_json, write_json


def psnr_from_mse(mse):
    """PSNR in dB of a mean squared error on images with data range 1: ``-10 log10(mse)``.

    mse : float or array of floats; a perfect match (mse <= 0) is ``inf`` dB, never a capped number.
    Returns a float for a scalar, else a float64 array of the same shape.
    """
    m = np.asarray(mse, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(m > 0, -10.0 * np.log10(np.where(m > 0, m, 1.0)), np.inf)
    return float(out) if out.ndim == 0 else out

@dataclass(eq=False)
class Metrics(Artifact):
    """A flat dict of named numbers (floats, ints, bools) plus provenance and optional text notes."""

    kind: ClassVar[str] = "metrics"
    values: dict[str, float]
    provenance: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    tables: dict[str, list[dict]] = field(default_factory=dict)  # optional row tables (e.g. one row per method)

    def __post_init__(self):
        clean = {}
        for k, v in self.values.items():
            if isinstance(v, (bool, np.bool_)):
                clean[k] = bool(v)
            elif isinstance(v, (int, np.integer)):
                clean[k] = int(v)
            elif isinstance(v, (float, np.floating)):
                clean[k] = float(v)
            else:
                raise InputError(f"Metrics: value '{k}' must be a number, got {type(v).__name__}")
        self.values = clean

    def __getitem__(self, k):
        return self.values[k]

    def summary(self) -> str:
        return "Metrics(" + ", ".join(f"{k}={v:.4g}" for k, v in list(self.values.items())[:4]) + ")"

    def save(self, directory: Path) -> list[str]:
        safe = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in self.values.items()}
        write_json(Path(directory) / "metrics.json", {"values": safe, "provenance": self.provenance,
                                                      "notes": self.notes, "tables": self.tables})
        return ["metrics.json"]

    @classmethod
    def load(cls, directory: Path) -> "Metrics":
        d = read_json(Path(directory) / "metrics.json")
        vals = {k: (float("nan") if v is None else v) for k, v in d["values"].items()}
        return cls(vals, d.get("provenance", {}), d.get("notes", []), d.get("tables", {}))
