"""The Mesh artifact: a triangle mesh with per-face part ids and CAD face provenance, saved as a binary
PLY (``mesh.ply``: vertex x y z [nx ny nz] [red green blue alpha]; face vertex_indices part_id
cad_face_id) plus ``meta.json`` (part names and colours, CAD faces, units, frame)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from ..errors import InputError
from .artifact import Artifact, _check_finite, _opt, read_json, write_json
from .frames import check_frame

SURFACE_TYPES = ("plane", "cylinder", "cone", "sphere", "torus", "bspline", "other")


@dataclass(eq=False)
class Mesh(Artifact):
    """Triangle mesh with per-face part id and CAD face provenance.

    vertices : (V, 3) float64, scene units (``units``), frame ``frame``
    faces : (F, 3) int64, counter-clockwise seen from outside
    vertex_colors : (V, 4) uint8 RGBA or None
    face_part : (F,) int32 index into ``part_names`` (0 when the mesh has no parts)
    face_cad_id : (F,) int32 CAD face index (-1 unknown); ``cad_faces[i]`` describes face i:
        {"type": one of SURFACE_TYPES, "part": int, "params": {...}}  (axis, radius, ...)
    """

    kind: ClassVar[str] = "mesh"
    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray | None = None
    vertex_colors: np.ndarray | None = None
    face_part: np.ndarray | None = None
    face_cad_id: np.ndarray | None = None
    part_names: list[str] = field(default_factory=lambda: ["part"])
    part_colors: list[list[float]] | None = None  # per part RGB in [0, 1]
    cad_faces: list[dict] = field(default_factory=list)
    units: str = "mm"
    frame: str = "z_up"

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64).reshape(-1, 3)
        nF = len(self.faces)
        self.vertex_normals = _opt(self.vertex_normals, np.float64)
        self.vertex_colors = _opt(self.vertex_colors, np.uint8)
        self.face_part = np.zeros(nF, np.int32) if self.face_part is None else np.ascontiguousarray(self.face_part, np.int32)
        self.face_cad_id = np.full(nF, -1, np.int32) if self.face_cad_id is None else np.ascontiguousarray(self.face_cad_id, np.int32)
        self.validate("Mesh")

    def validate(self, where: str) -> None:
        V, F = len(self.vertices), len(self.faces)
        if F and (self.faces.min() < 0 or self.faces.max() >= V):
            raise InputError(f"{where}: face indices must lie in [0, {V}), got [{self.faces.min()}, {self.faces.max()}]")
        _check_finite("vertices", self.vertices, where)
        for name, arr, n in (("face_part", self.face_part, F), ("face_cad_id", self.face_cad_id, F)):
            if len(arr) != n:
                raise InputError(f"{where}: '{name}' has {len(arr)} entries for {n} faces")
        for name, arr in (("vertex_normals", self.vertex_normals), ("vertex_colors", self.vertex_colors)):
            if arr is not None and len(arr) != V:
                raise InputError(f"{where}: '{name}' has {len(arr)} rows for {V} vertices")
        if F and self.face_part.max() >= len(self.part_names):
            raise InputError(f"{where}: face_part refers to part {self.face_part.max()} but only {len(self.part_names)} part names")
        check_frame(self.frame, where)

    # -- conveniences
    @property
    def face_surface_type(self) -> np.ndarray:
        """(F,) object array of surface type names from ``cad_faces`` ('other' where unknown)."""
        names = np.array([f.get("type", "other") for f in self.cad_faces] + ["other"], dtype=object)
        ids = np.where(self.face_cad_id >= 0, self.face_cad_id, len(self.cad_faces))
        return names[ids]

    def to_trimesh(self, process: bool = False):
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=process)

    def summary(self) -> str:
        return f"Mesh(V={len(self.vertices)}, F={len(self.faces)}, parts={len(self.part_names)})"

    # -- I/O: binary PLY + meta.json
    def save(self, directory: Path) -> list[str]:
        from plyfile import PlyData, PlyElement

        directory = Path(directory)
        vfields = [("x", "f8"), ("y", "f8"), ("z", "f8")]
        if self.vertex_normals is not None:
            vfields += [("nx", "f8"), ("ny", "f8"), ("nz", "f8")]
        if self.vertex_colors is not None:
            vfields += [("red", "u1"), ("green", "u1"), ("blue", "u1"), ("alpha", "u1")]
        v = np.empty(len(self.vertices), dtype=vfields)
        v["x"], v["y"], v["z"] = self.vertices.T
        if self.vertex_normals is not None:
            v["nx"], v["ny"], v["nz"] = self.vertex_normals.T
        if self.vertex_colors is not None:
            c = self.vertex_colors
            c = np.concatenate([c, np.full((len(c), 1), 255, np.uint8)], 1) if c.shape[1] == 3 else c
            v["red"], v["green"], v["blue"], v["alpha"] = c.T
        f = np.empty(len(self.faces), dtype=[("vertex_indices", "i4", (3,)), ("part_id", "i4"), ("cad_face_id", "i4")])
        f["vertex_indices"] = self.faces
        f["part_id"] = self.face_part
        f["cad_face_id"] = self.face_cad_id
        PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(f, "face")], text=False).write(
            str(directory / "mesh.ply")
        )
        write_json(directory / "meta.json", {
            "part_names": self.part_names, "part_colors": self.part_colors, "cad_faces": self.cad_faces,
            "units": self.units, "frame": self.frame,
        })
        return ["mesh.ply", "meta.json"]

    @classmethod
    def load(cls, directory: Path) -> "Mesh":
        from plyfile import PlyData

        directory = Path(directory)
        path = directory / "mesh.ply"
        try:
            ply = PlyData.read(str(path))
            v, f = ply["vertex"].data, ply["face"].data
        except Exception as exc:  # plyfile raises many types on bad input
            raise InputError(f"{path}: not a readable mesh PLY ({exc})") from None
        names = v.dtype.names
        verts = np.stack([v["x"], v["y"], v["z"]], 1)
        normals = np.stack([v["nx"], v["ny"], v["nz"]], 1) if "nx" in names else None
        colors = np.stack([v[c] for c in ("red", "green", "blue", "alpha")], 1) if "red" in names else None
        faces = np.stack(list(f["vertex_indices"]), 0) if len(f) else np.zeros((0, 3), np.int64)
        meta = read_json(directory / "meta.json")
        return cls(verts, faces, normals, colors,
                   f["part_id"] if "part_id" in f.dtype.names else None,
                   f["cad_face_id"] if "cad_face_id" in f.dtype.names else None,
                   meta["part_names"], meta.get("part_colors"), meta.get("cad_faces", []),
                   meta.get("units", "mm"), meta.get("frame", "z_up"))
