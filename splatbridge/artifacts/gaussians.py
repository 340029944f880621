"""The Gaussians artifact and its file format, the INRIA 3DGS PLY: ``x y z nx ny nz f_dc_* f_rest_*
(channel-major) opacity scale_* rot_*`` (wxyz), plus ``part_id`` and the optional mesh-binding columns;
part names and the bound topology ride in header comments. ``meta.json`` holds units and frame."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from ..errors import InputError
from .artifact import Artifact, _check_finite, read_json, write_json
from .frames import check_frame
from .sh import SH_C0, sh_coeffs_for_degree  # noqa: F401  (part of this module's public names)

@dataclass(eq=False)
class Gaussians(Artifact):
    """3D Gaussians in the INRIA 3DGS parameterisation.

    means : (N, 3) float32 world frame
    log_scales : (N, 3) float32 natural log of the standard deviations along the local axes
    quats : (N, 4) float32 wxyz, unit length (rotation local -> world)
    logit_opacities : (N,) float32
    sh : (N, K, 3) float32, K = (degree+1)**2; rgb = 0.5 + C0 * sh[:, 0] for degree 0
    part_id : (N,) int32
    binding (optional, MaGS): bind_face (N,) int32, bind_bary (N, 3) float32, bind_offset (N,) float32,
        bind_rot (N, 4) float32 wxyz rotation of the Gaussian in its face's frame,
        bind_topology: sha256 of the bound mesh's faces (follow_mesh refuses other topology)
    """

    kind: ClassVar[str] = "gaussians"
    means: np.ndarray
    log_scales: np.ndarray
    quats: np.ndarray
    logit_opacities: np.ndarray
    sh: np.ndarray
    part_id: np.ndarray | None = None
    part_names: list[str] = field(default_factory=lambda: ["part"])
    bind_face: np.ndarray | None = None
    bind_bary: np.ndarray | None = None
    bind_offset: np.ndarray | None = None
    bind_rot: np.ndarray | None = None
    units: str = "mm"
    frame: str = "z_up"
    bind_topology: str | None = None

    def __post_init__(self):
        f32 = np.float32
        where = "Gaussians"

        def shaped(name, dtype, tail):
            arr = np.ascontiguousarray(getattr(self, name), dtype)
            want = (n,) + tail
            if arr.size != int(np.prod(want)) or (arr.ndim and len(arr) != n):
                raise InputError(f"{where}: '{name}' must have shape {want} for {n} Gaussians, got {arr.shape}")
            return arr.reshape(want)

        means = np.ascontiguousarray(self.means, f32)
        if means.ndim != 2 or means.shape[1] != 3:
            raise InputError(f"{where}: 'means' must be (N, 3), got {means.shape}")
        self.means = means
        n = len(means)
        self.log_scales = shaped("log_scales", f32, (3,))
        self.quats = shaped("quats", f32, (4,))
        self.logit_opacities = shaped("logit_opacities", f32, ())
        sh = np.ascontiguousarray(self.sh, f32)
        if sh.ndim != 3 or len(sh) != n or sh.shape[2] != 3:
            raise InputError(f"{where}: 'sh' must be (N, K, 3) for {n} Gaussians, got {sh.shape}")
        self.sh = sh
        self.part_id = np.zeros(n, np.int32) if self.part_id is None else shaped("part_id", np.int32, ())
        present = [self.bind_face is not None, self.bind_bary is not None, self.bind_offset is not None,
                   self.bind_rot is not None]
        if any(present) and not all(present):
            raise InputError(f"{where}: binding needs all of bind_face, bind_bary, bind_offset, bind_rot (got {present})")
        if all(present):
            self.bind_face = shaped("bind_face", np.int32, ())
            self.bind_bary = shaped("bind_bary", f32, (3,))
            self.bind_offset = shaped("bind_offset", f32, ())
            self.bind_rot = shaped("bind_rot", f32, (4,))
        self.validate(where)

    def validate(self, where: str) -> None:
        K = self.sh.shape[1]
        if K not in (1, 4, 9, 16):
            raise InputError(f"{where}: SH must have 1, 4, 9 or 16 coefficients per channel, got {K}")
        for name in ("means", "log_scales", "quats", "logit_opacities", "sh"):
            _check_finite(name, getattr(self, name), where)
        norms = np.linalg.norm(self.quats, axis=1)
        if len(norms) and np.any(norms < 1e-8):
            raise InputError(f"{where}: {int((norms < 1e-8).sum())} quaternion(s) have zero length")
        if self.bound:
            for name in ("bind_bary", "bind_offset", "bind_rot"):
                _check_finite(name, getattr(self, name), where)
            if len(self.bind_face) and self.bind_face.min() < 0:
                raise InputError(f"{where}: bind_face has negative face indices")
            if len(self.bind_rot) and np.any(np.linalg.norm(self.bind_rot, axis=1) < 1e-8):
                raise InputError(f"{where}: bind_rot has zero-length quaternions")
        check_frame(self.frame, where)

    @property
    def sh_degree(self) -> int:
        return int(round(math.sqrt(self.sh.shape[1]))) - 1

    @property
    def bound(self) -> bool:
        return self.bind_face is not None

    def __len__(self):
        return len(self.means)

    def summary(self) -> str:
        return f"Gaussians(N={len(self.means)}, sh_degree={self.sh_degree})"

    def ply_fields(self) -> list[str]:
        K = self.sh.shape[1]
        names = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
        names += [f"f_rest_{i}" for i in range(3 * (K - 1))]
        names += ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
        return names

    def save(self, directory: Path) -> list[str]:
        write_gaussians_ply(self, Path(directory) / "gaussians.ply")
        write_json(Path(directory) / "meta.json", {"part_names": self.part_names, "units": self.units, "frame": self.frame,
                                                   "bind_topology": self.bind_topology})
        return ["gaussians.ply", "meta.json"]

    @classmethod
    def load(cls, directory: Path) -> "Gaussians":
        g = read_gaussians_ply(Path(directory) / "gaussians.ply")
        meta_path = Path(directory) / "meta.json"
        if meta_path.exists():
            meta = read_json(meta_path)
            g.part_names, g.units, g.frame = meta["part_names"], meta["units"], meta["frame"]
            g.bind_topology = meta.get("bind_topology", g.bind_topology)
        return g


def write_gaussians_ply(g: Gaussians, path: Path) -> None:
    """INRIA layout: x y z nx ny nz f_dc_* f_rest_* (channel-major) opacity scale_* rot_* + extras."""
    from plyfile import PlyData, PlyElement

    if len(g) == 0:
        raise InputError(f"{path}: refusing to write an empty Gaussians PLY (viewers crash on it)")
    g.validate(str(path))
    K = g.sh.shape[1]
    cols = [g.means, np.zeros_like(g.means), g.sh[:, 0, :]]
    if K > 1:
        cols.append(g.sh[:, 1:, :].transpose(0, 2, 1).reshape(len(g), -1))  # channel-major
    cols += [g.logit_opacities[:, None], g.log_scales, g.quats]
    data = np.ascontiguousarray(np.concatenate(cols, 1), dtype="<f4")
    fields = [(n, "<f4") for n in g.ply_fields()] + [("part_id", "<i4")]
    if g.bound:
        fields += [("bind_face", "<i4"), ("bind_u", "<f4"), ("bind_v", "<f4"), ("bind_w", "<f4"), ("bind_offset", "<f4"),
                   ("bind_rot_0", "<f4"), ("bind_rot_1", "<f4"), ("bind_rot_2", "<f4"), ("bind_rot_3", "<f4")]
    v = np.empty(len(g), dtype=fields)
    # the INRIA float block is the packed head of each record: copy it as bytes in one pass
    v.view(np.uint8).reshape(len(g), -1)[:, : data.shape[1] * 4] = data.view(np.uint8).reshape(len(g), -1)
    v["part_id"] = g.part_id
    if g.bound:
        v["bind_face"] = g.bind_face
        v["bind_u"], v["bind_v"], v["bind_w"] = g.bind_bary.T
        v["bind_offset"] = g.bind_offset
        for i in range(4):
            v[f"bind_rot_{i}"] = g.bind_rot[:, i]
    comments = ["splatbridge_part_names " + json.dumps(list(g.part_names))]
    if g.bind_topology:
        comments.append("splatbridge_bind_topology " + g.bind_topology)
    PlyData([PlyElement.describe(v, "vertex")], text=False, byte_order="<", comments=comments).write(str(path))


def _ply_comment(ply, key: str) -> str | None:
    for c in getattr(ply, "comments", []):
        if c.startswith(key + " "):
            return c[len(key) + 1:]
    return None


def read_gaussians_ply(path: Path) -> Gaussians:
    """Read a 3DGS PLY by property name; tolerates extra columns/elements and SH degree 0-3."""
    from plyfile import PlyData

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: file not found")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file")
    try:
        ply = PlyData.read(str(path))
    except Exception as exc:
        raise InputError(f"{path}: not a readable PLY ({type(exc).__name__}: {exc})") from None
    if "vertex" not in [e.name for e in ply.elements]:
        raise InputError(f"{path}: no 'vertex' element; a 3DGS PLY stores one Gaussian per vertex")
    v = ply["vertex"].data
    names = set(v.dtype.names)
    required = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
                "rot_0", "rot_1", "rot_2", "rot_3"]
    missing = [n for n in required if n not in names]
    if missing:
        raise InputError(f"{path}: missing 3DGS properties {missing} (expected the INRIA layout)")
    n = len(v)
    if n == 0:
        raise InputError(f"{path}: the PLY holds no Gaussians")
    n_rest = len([k for k in names if k.startswith("f_rest_")])
    if n_rest % 3 or (n_rest // 3 + 1) not in (1, 4, 9, 16):
        raise InputError(f"{path}: {n_rest} f_rest_* properties do not match SH degree 0-3 (expect 0, 9, 24 or 45)")
    gaps = [f"f_rest_{i}" for i in range(n_rest) if f"f_rest_{i}" not in names]
    if gaps:
        raise InputError(f"{path}: f_rest_* properties must be numbered 0..{n_rest - 1}; missing {gaps[:5]}")
    bind_cols = ["bind_face", "bind_u", "bind_v", "bind_w", "bind_offset"] + [f"bind_rot_{i}" for i in range(4)]
    have_bind = [c for c in bind_cols if c in names]
    if have_bind and len(have_bind) != len(bind_cols):
        raise InputError(f"{path}: incomplete binding columns, missing {sorted(set(bind_cols) - set(have_bind))}")
    K = n_rest // 3 + 1
    from numpy.lib.recfunctions import structured_to_unstructured

    def cols(keys):  # (n, len(keys)) float32, one gather instead of a stack of strided columns
        return structured_to_unstructured(v[list(keys)], dtype=np.float32)

    col = lambda k: np.asarray(v[k], np.float32)  # noqa: E731
    sh = np.zeros((n, K, 3), np.float32)
    sh[:, 0] = cols(f"f_dc_{i}" for i in range(3))
    if K > 1:
        rest = cols(f"f_rest_{i}" for i in range(n_rest)).reshape(n, 3, K - 1)
        sh[:, 1:] = rest.transpose(0, 2, 1)
    quats = cols(f"rot_{i}" for i in range(4))
    means = cols("xyz")
    log_scales = cols(f"scale_{i}" for i in range(3))
    where = str(path)
    for nm, arr in (("position", means), ("sh", sh), ("opacity", col("opacity")), ("scale", log_scales),
                    ("rotation", quats)):
        _check_finite(nm, arr, where)
    bound = bool(have_bind)
    try:
        g = Gaussians(
            means,
            log_scales,
            quats, col("opacity"), sh,
            np.asarray(v["part_id"], np.int32) if "part_id" in names else None,
            bind_face=np.asarray(v["bind_face"], np.int32) if bound else None,
            bind_bary=cols(["bind_u", "bind_v", "bind_w"]) if bound else None,
            bind_offset=col("bind_offset") if bound else None,
            bind_rot=cols(f"bind_rot_{i}" for i in range(4)) if bound else None,
            bind_topology=_ply_comment(ply, "splatbridge_bind_topology") if bound else None,
        )
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    n_parts = int(g.part_id.max()) + 1 if g.part_id.size else 1
    g.part_names = _part_names(ply, n_parts, path)
    return g


def _part_names(ply, n_parts: int, path: Path) -> list[str]:
    """Part names from the ``splatbridge_part_names`` header comment; a PLY without it (another tool's)
    gets ``part0..``; a comment that is present but unusable is an InputError, never silently replaced."""
    raw = _ply_comment(ply, "splatbridge_part_names")
    if raw is None:
        return [f"part{i}" for i in range(max(n_parts, 1))]
    try:
        names = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: header comment 'splatbridge_part_names' is not JSON ({exc.msg}); expected a "
                         f"list of part-name strings, got {raw[:80]!r}") from None
    if not isinstance(names, list) or not all(isinstance(x, str) for x in names):
        raise InputError(f"{path}: header comment 'splatbridge_part_names' must be a JSON list of strings, "
                         f"got {raw[:80]!r}")
    if len(names) < n_parts:
        raise InputError(f"{path}: header comment 'splatbridge_part_names' names {len(names)} part(s), but "
                         f"part_id goes up to {n_parts - 1} ({n_parts} parts)")
    return names
