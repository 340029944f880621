"""The Volume artifact: a dense scalar grid (TSDF, density) with its placement, saved as ``volume.npz``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from .artifact import Artifact, load_npz, read_json, save_npz, write_json

@dataclass(eq=False)
class Volume(Artifact):
    """A dense scalar grid (TSDF, density) with its placement.

    values : (X, Y, Z) float32; weights : (X, Y, Z) float32 or None
    origin : (3,) world position of voxel (0,0,0)'s centre; voxel_size : scene units
    """

    kind: ClassVar[str] = "volume"
    values: np.ndarray
    origin: np.ndarray
    voxel_size: float
    weights: np.ndarray | None = None
    quantity: str = "tsdf"

    def save(self, directory: Path) -> list[str]:
        arrays = {"values": np.asarray(self.values, np.float32), "origin": np.asarray(self.origin, np.float64),
                  "voxel_size": np.array([self.voxel_size], np.float64)}
        if self.weights is not None:
            arrays["weights"] = np.asarray(self.weights, np.float32)
        save_npz(Path(directory) / "volume.npz", arrays)
        write_json(Path(directory) / "meta.json", {"quantity": self.quantity})
        return ["volume.npz", "meta.json"]

    @classmethod
    def load(cls, directory: Path) -> "Volume":
        a = load_npz(Path(directory) / "volume.npz")
        meta = read_json(Path(directory) / "meta.json")
        return cls(a["values"], a["origin"], float(a["voxel_size"][0]), a.get("weights"), meta["quantity"])
