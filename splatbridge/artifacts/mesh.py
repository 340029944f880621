"""The Mesh artifact: a triangle mesh with per-face part ids and CAD face provenance, saved as a binary
PLY (``mesh.ply``: vertex x y z [nx ny nz] [red green blue alpha] [s t]; face vertex_indices part_id
cad_face_id) plus ``meta.json`` (part names and colours, CAD faces, units, frame) and, for a textured mesh,
one ``texture_<i>.png`` per base-colour texture (RGBA 8-bit) with ``part_textures`` in meta.json.
An untextured mesh writes exactly the files (and bytes) it wrote before textures existed."""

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
    vertex_uvs : (V, 2) float32 texture coordinates or None, OpenGL / OBJ convention: u right, v up,
        (0, 0) = bottom-left of the image (glTF's v is flipped on read and write)
    textures : list of (H, W, 4) uint8 RGBA base-colour images (row 0 = top of the image)
    part_textures : per part the index into ``textures`` or -1 (untextured); albedo of a textured part =
        texture(uv) × part_colors[part] (glTF baseColorTexture × baseColorFactor)
    unsupported_material : {part name: [material features the loader did not keep]}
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
    vertex_uvs: np.ndarray | None = None
    textures: list[np.ndarray] = field(default_factory=list)
    part_textures: list[int] | None = None
    unsupported_material: dict[str, list[str]] = field(default_factory=dict)

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64).reshape(-1, 3)
        nF = len(self.faces)
        self.vertex_normals = _opt(self.vertex_normals, np.float64)
        self.vertex_colors = _opt(self.vertex_colors, np.uint8)
        self.face_part = np.zeros(nF, np.int32) if self.face_part is None else np.ascontiguousarray(self.face_part, np.int32)
        self.face_cad_id = np.full(nF, -1, np.int32) if self.face_cad_id is None else np.ascontiguousarray(self.face_cad_id, np.int32)
        self.vertex_uvs = _opt(self.vertex_uvs, np.float32)
        self.textures = [np.ascontiguousarray(t, np.uint8) for t in (self.textures or [])]
        if self.part_textures is not None:
            self.part_textures = [int(t) for t in self.part_textures]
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
        self._validate_textures(where)

    def _validate_textures(self, where: str) -> None:
        if self.vertex_uvs is not None:
            if self.vertex_uvs.shape != (len(self.vertices), 2):
                raise InputError(f"{where}: 'vertex_uvs' has shape {self.vertex_uvs.shape}, expected "
                                 f"({len(self.vertices)}, 2)")
            _check_finite("vertex_uvs", self.vertex_uvs, where)
        for i, t in enumerate(self.textures):
            if t.ndim != 3 or t.shape[2] != 4 or t.shape[0] < 1 or t.shape[1] < 1:
                raise InputError(f"{where}: texture {i} has shape {t.shape}, expected (H, W, 4) uint8 RGBA")
        if self.part_textures is None:
            if self.textures:
                raise InputError(f"{where}: {len(self.textures)} texture(s) but no 'part_textures' saying which part uses which")
            return
        if len(self.part_textures) != len(self.part_names):
            raise InputError(f"{where}: 'part_textures' has {len(self.part_textures)} entries for {len(self.part_names)} parts")
        bad = [t for t in self.part_textures if not -1 <= t < len(self.textures)]
        if bad:
            raise InputError(f"{where}: part_textures refers to texture(s) {bad}, expected -1 or [0, {len(self.textures)})")
        if any(t >= 0 for t in self.part_textures) and self.vertex_uvs is None:
            raise InputError(f"{where}: parts use textures but the mesh has no 'vertex_uvs'")

    @property
    def textured(self) -> bool:
        """True when at least one part has a base-colour texture (and the mesh has UVs)."""
        return bool(self.part_textures) and any(t >= 0 for t in self.part_textures)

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
        if self.vertex_uvs is not None:
            vfields += [("s", "f4"), ("t", "f4")]
        v = np.empty(len(self.vertices), dtype=vfields)
        v["x"], v["y"], v["z"] = self.vertices.T
        if self.vertex_normals is not None:
            v["nx"], v["ny"], v["nz"] = self.vertex_normals.T
        if self.vertex_colors is not None:
            c = self.vertex_colors
            c = np.concatenate([c, np.full((len(c), 1), 255, np.uint8)], 1) if c.shape[1] == 3 else c
            v["red"], v["green"], v["blue"], v["alpha"] = c.T
        if self.vertex_uvs is not None:
            v["s"], v["t"] = self.vertex_uvs.T
        f = np.empty(len(self.faces), dtype=[("vertex_indices", "i4", (3,)), ("part_id", "i4"), ("cad_face_id", "i4")])
        f["vertex_indices"] = self.faces
        f["part_id"] = self.face_part
        f["cad_face_id"] = self.face_cad_id
        PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(f, "face")], text=False).write(
            str(directory / "mesh.ply")
        )
        meta = {"part_names": self.part_names, "part_colors": self.part_colors, "cad_faces": self.cad_faces,
                "units": self.units, "frame": self.frame}
        files = ["mesh.ply", "meta.json"]
        if self.part_textures is not None:  # only textured meshes get the keys: old digests stay the same
            meta["part_textures"] = self.part_textures
            meta["textures"] = [f"texture_{i}.png" for i in range(len(self.textures))]
            for i, t in enumerate(self.textures):
                (directory / f"texture_{i}.png").write_bytes(png_bytes(t))
            files += meta["textures"]
        if self.unsupported_material:
            meta["unsupported_material"] = self.unsupported_material
        write_json(directory / "meta.json", meta)
        return files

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
        uvs = np.stack([v["s"], v["t"]], 1) if "s" in names and "t" in names else None
        part = f["part_id"] if "part_id" in f.dtype.names else None
        cad = f["cad_face_id"] if "cad_face_id" in f.dtype.names else None
        faces, part, cad = _triangulate(path, f["vertex_indices"] if len(f) else [], part, cad)
        meta = read_json(directory / "meta.json")
        textures = [read_png(directory / name) for name in meta.get("textures", [])]
        return cls(verts, faces, normals, colors, part, cad,
                   meta["part_names"], meta.get("part_colors"), meta.get("cad_faces", []),
                   meta.get("units", "mm"), meta.get("frame", "z_up"), uvs, textures, meta.get("part_textures"),
                   meta.get("unsupported_material", {}))


def _triangulate(path: Path, polygons, part, cad):
    """(F, 3) triangles from PLY face lists of any lengths (fans around the first vertex; a convex
    polygon's triangulation), with the per-face ids repeated per triangle. InputError for a face with
    fewer than three vertices (a mesh PLY written elsewhere)."""
    lens = np.array([len(p) for p in polygons], np.int64)
    if not len(lens):
        return np.zeros((0, 3), np.int64), part, cad
    if lens.min() < 3:
        bad = (np.flatnonzero(lens < 3) + 1).tolist()[:10]
        raise InputError(f"{path}: face(s) {bad} have fewer than 3 vertex indices; expected triangles or polygons")
    if lens.max() == 3:
        return np.stack(list(polygons), 0).astype(np.int64), part, cad
    tris, owner = [], []
    for i, poly in enumerate(polygons):  # rare (files written by other tools): a plain loop is fine
        poly = np.asarray(poly, np.int64)
        for k in range(1, len(poly) - 1):
            tris.append((poly[0], poly[k], poly[k + 1]))
            owner.append(i)
    owner = np.asarray(owner, np.int64)
    return (np.asarray(tris, np.int64), None if part is None else np.asarray(part)[owner],
            None if cad is None else np.asarray(cad)[owner])


def png_bytes(image: np.ndarray) -> bytes:
    """Deterministic PNG bytes of an (H, W, 4) uint8 RGBA image (no metadata, fixed compression)."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, np.uint8), "RGBA").save(buf, format="PNG", compress_level=6)
    return buf.getvalue()


def read_png(path: Path) -> np.ndarray:
    """(H, W, 4) uint8 RGBA of a texture PNG saved by Mesh.save; InputError if missing or unreadable."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGBA"), np.uint8).copy()
    except FileNotFoundError:
        raise InputError(f"{path}: texture file not found (listed in meta.json)") from None
    except Exception as exc:  # PIL raises many types on bad files
        raise InputError(f"{path}: not a readable PNG texture ({exc})") from None
