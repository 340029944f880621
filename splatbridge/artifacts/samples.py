"""The SurfaceSamples artifact: points on a surface with normals, part / face ids and local spacing,
saved as a binary PLY (``samples.ply``) plus ``meta.json`` (part names, units, frame)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from ..errors import InputError
from .artifact import Artifact, _check_finite, _opt, read_json, write_json
from .frames import check_frame

_REQUIRED = ("x", "y", "z", "nx", "ny", "nz", "part_id", "face_id", "spacing")  # vertex properties of samples.ply


@dataclass(eq=False)
class SurfaceSamples(Artifact):
    """Points on a surface with normals and provenance.

    points, normals : (N, 3) float64 (normals unit length, outward)
    part_id, face_id : (N,) int32 (face_id = mesh face index, -1 unknown)
    spacing : (N,) float64 local sample spacing (≈ distance to neighbours), scene units
    colors : (N, 3) float32 in [0, 1] or None
    """

    kind: ClassVar[str] = "surface_samples"
    points: np.ndarray
    normals: np.ndarray
    part_id: np.ndarray | None = None
    face_id: np.ndarray | None = None
    spacing: np.ndarray | None = None
    colors: np.ndarray | None = None
    part_names: list[str] = field(default_factory=lambda: ["part"])
    units: str = "mm"
    frame: str = "z_up"

    def __post_init__(self):
        self.points = np.ascontiguousarray(self.points, np.float64).reshape(-1, 3)
        self.normals = np.ascontiguousarray(self.normals, np.float64).reshape(-1, 3)
        n = len(self.points)
        self.part_id = np.zeros(n, np.int32) if self.part_id is None else np.ascontiguousarray(self.part_id, np.int32)
        self.face_id = np.full(n, -1, np.int32) if self.face_id is None else np.ascontiguousarray(self.face_id, np.int32)
        self.spacing = np.zeros(n, np.float64) if self.spacing is None else np.ascontiguousarray(self.spacing, np.float64)
        self.colors = _opt(self.colors, np.float32)
        where = "SurfaceSamples"
        for name in ("normals", "part_id", "face_id", "spacing") + (("colors",) if self.colors is not None else ()):
            if len(getattr(self, name)) != n:
                raise InputError(f"{where}: '{name}' has {len(getattr(self, name))} rows for {n} points")
        _check_finite("points", self.points, where)
        _check_finite("normals", self.normals, where)
        check_frame(self.frame, where)

    def __len__(self):
        return len(self.points)

    def summary(self) -> str:
        return f"SurfaceSamples(N={len(self.points)})"

    def save(self, directory: Path) -> list[str]:
        from plyfile import PlyData, PlyElement

        fields = [(c, "f8") for c in ("x", "y", "z", "nx", "ny", "nz")] + [("part_id", "i4"), ("face_id", "i4"), ("spacing", "f8")]
        if self.colors is not None:
            fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        v = np.empty(len(self.points), dtype=fields)
        v["x"], v["y"], v["z"] = self.points.T
        v["nx"], v["ny"], v["nz"] = self.normals.T
        v["part_id"], v["face_id"], v["spacing"] = self.part_id, self.face_id, self.spacing
        if self.colors is not None:
            rgb = np.clip(np.round(self.colors * 255), 0, 255).astype(np.uint8)
            v["red"], v["green"], v["blue"] = rgb.T
        PlyData([PlyElement.describe(v, "vertex")], text=False).write(str(Path(directory) / "samples.ply"))
        write_json(Path(directory) / "meta.json", {"part_names": self.part_names, "units": self.units, "frame": self.frame})
        return ["samples.ply", "meta.json"]

    @classmethod
    def load(cls, directory: Path) -> "SurfaceSamples":
        from plyfile import PlyData

        path = Path(directory) / "samples.ply"
        try:
            v = PlyData.read(str(path))["vertex"].data
        except Exception as exc:
            raise InputError(f"{path}: not a readable samples PLY ({exc})") from None
        missing = [c for c in _REQUIRED if c not in v.dtype.names]
        if missing:
            raise InputError(f"{path}: missing PLY vertex properties {missing}; a samples PLY needs "
                             f"{', '.join(_REQUIRED)} (got {', '.join(v.dtype.names)})")
        colors_have = [c for c in ("red", "green", "blue") if c in v.dtype.names]
        if colors_have and len(colors_have) != 3:
            raise InputError(f"{path}: colour properties must be red, green and blue together, got {colors_have}")
        meta = read_json(Path(directory) / "meta.json")
        absent = [k for k in ("part_names", "units", "frame") if k not in meta]
        if absent:
            raise InputError(f"{Path(directory) / 'meta.json'}: missing {absent} (expected part_names, units, frame)")
        colors = np.stack([v[c] for c in ("red", "green", "blue")], 1) / 255.0 if colors_have else None
        return cls(np.stack([v["x"], v["y"], v["z"]], 1), np.stack([v["nx"], v["ny"], v["nz"]], 1),
                   v["part_id"], v["face_id"], v["spacing"], colors, meta["part_names"], meta["units"], meta["frame"])
