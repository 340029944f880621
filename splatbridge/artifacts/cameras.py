"""The Cameras artifact (pinhole, w2c OpenCV) and its file formats: NeRF-synthetic / nerfstudio
``transforms.json`` and COLMAP text and binary models (parsed once, distortion kept, by ``colmap.py``; the
pinhole Cameras are built from that model here). Frame and axis conventions are in ``frames``.

Conventions (docs/conventions.md): ``Cameras.w2c`` is world->camera with OpenCV axes (x right, y down,
z forward); ``transforms.json`` stores per frame ``transform_matrix`` = camera->world with OpenGL axes
(x right, y up, z backward); COLMAP ``images.txt`` stores world->camera (OpenCV) as a unit quaternion
``QW QX QY QZ`` and translation ``TX TY TZ``; intrinsics are pixels with pixel centres at +0.5 in all three
(COLMAP and nerfstudio share that convention, so no half-pixel shift is applied anywhere).

Numbers are written with ``repr`` precision (the shortest string that reads back to the same float64), so
what a file holds is exactly what was in memory; a write/read round trip of ``w2c`` differs from the
original only by the float64 rounding of one rigid inversion / quaternion conversion (~1e-16 relative).

Every reader validates everything it reads and raises one ``InputError`` naming the file and each bad
field (missing key, wrong shape, NaN, non-rigid matrix, non-unit quaternion, unsupported camera model).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from .. import atomic
from ..errors import InputError
from .artifact import Artifact, _check_finite, read_json
from .frames import FRAMES, GL_FROM_CV, rigid_inverse, rotmat_to_quat_wxyz

RIGID_TOL = 1e-5   # max |RᵀR - I| and |last row - [0 0 0 1]| accepted in a file (6-digit writers stay inside)
MAX_PROBLEMS = 12  # problems listed in one error message
_DISTORTION_KEYS = ("k1", "k2", "k3", "k4", "p1", "p2")


@dataclass(eq=False)
class Cameras(Artifact):
    """Pinhole cameras.

    w2c : (C, 4, 4) float64 world-to-camera, OpenCV axes (x right, y down, z forward)
    fx, fy, cx, cy : (C,) float64 pixels; pixel centres at +0.5
    width, height : int (shared by all cameras)
    names : per-camera image names (``r_000.png`` ...)
    """

    kind: ClassVar[str] = "cameras"
    w2c: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    cx: np.ndarray
    cy: np.ndarray
    width: int
    height: int
    names: list[str] | None = None
    frame: str = "z_up"

    def __post_init__(self):
        self.w2c = np.ascontiguousarray(self.w2c, np.float64).reshape(-1, 4, 4)
        C = len(self.w2c)
        for k in ("fx", "fy", "cx", "cy"):
            setattr(self, k, np.broadcast_to(np.asarray(getattr(self, k), np.float64), (C,)).copy())
        self.width, self.height = int(self.width), int(self.height)
        if self.names is None:
            self.names = [f"r_{i:03d}.png" for i in range(C)]
        if len(self.names) != C:
            raise InputError(f"Cameras: {len(self.names)} names for {C} cameras")
        _check_finite("w2c", self.w2c, "Cameras")
        if self.width <= 0 or self.height <= 0:
            raise InputError(f"Cameras: width and height must be > 0, got {self.width}x{self.height}")

    def __len__(self):
        return len(self.w2c)

    @property
    def c2w(self) -> np.ndarray:
        return np.linalg.inv(self.w2c)

    @property
    def c2w_gl(self) -> np.ndarray:
        """camera-to-world with OpenGL camera axes (x right, y up, z backward), as in transforms.json."""
        return self.c2w @ GL_FROM_CV

    def K(self, i: int) -> np.ndarray:
        return np.array([[self.fx[i], 0, self.cx[i]], [0, self.fy[i], self.cy[i]], [0, 0, 1.0]])

    def subset(self, idx) -> "Cameras":
        idx = np.asarray(idx, dtype=int)
        return Cameras(self.w2c[idx], self.fx[idx], self.fy[idx], self.cx[idx], self.cy[idx], self.width,
                       self.height, [self.names[i] for i in idx], self.frame)

    def summary(self) -> str:
        return f"Cameras(C={len(self)}, {self.width}x{self.height})"

    def save(self, directory: Path) -> list[str]:
        directory = Path(directory)
        write_transforms_json(self, directory / "transforms.json")
        (directory / "sparse").mkdir(exist_ok=True)
        write_colmap_text(self, directory / "sparse")
        return ["transforms.json", "sparse/cameras.txt", "sparse/images.txt", "sparse/points3D.txt"]

    @classmethod
    def load(cls, directory: Path) -> "Cameras":
        return read_transforms_json(Path(directory) / "transforms.json")


# --------------------------------------------------------------------------------------------------
# helpers of the file formats


def _num(x) -> str:
    """repr precision: the shortest decimal that reads back to the same float64."""
    return repr(float(x))


def _raise(path, problems: list[str]) -> None:
    if problems:
        shown = problems[:MAX_PROBLEMS]
        more = f"\n  ... and {len(problems) - MAX_PROBLEMS} more" if len(problems) > MAX_PROBLEMS else ""
        if len(shown) == 1:
            raise InputError(f"{path}: {shown[0]}")
        raise InputError(f"{path}: {len(problems)} problems:\n" + "\n".join(f"  - {p}" for p in shown) + more)


def _check_rigid(m: np.ndarray, where: str, problems: list[str]) -> bool:
    if not np.all(np.isfinite(m)):
        problems.append(f"{where} has NaN or inf")
        return False
    if np.max(np.abs(m[3] - [0, 0, 0, 1])) > RIGID_TOL:
        problems.append(f"{where} last row must be [0, 0, 0, 1], got {m[3].tolist()}")
        return False
    r = m[:3, :3]
    err = np.max(np.abs(r.T @ r - np.eye(3)))
    if err > RIGID_TOL or np.linalg.det(r) <= 0:
        problems.append(f"{where} rotation is not orthonormal with det +1 (max |RᵀR - I| = {err:.3g}, "
                        f"det = {np.linalg.det(r):.6g}); scaled or mirrored poses are not pinhole cameras")
        return False
    return True


def _intrinsics_uniform(cams: Cameras) -> bool:
    return all(np.all(getattr(cams, k) == getattr(cams, k)[0]) for k in ("fx", "fy", "cx", "cy"))


# --------------------------------------------------------------------------------------------------
# transforms.json


def write_transforms_json(cams: Cameras, path, *, image_dir: str = "images", extra: dict | None = None) -> None:
    """Write ``cams`` as a nerfstudio / NeRF-synthetic ``transforms.json`` (c2w, OpenGL axes).

    Shared intrinsics go top level (``fl_x fl_y cx cy w h camera_angle_x camera_angle_y``, camera_model
    OPENCV with zero distortion), per-camera ones also per frame. ``file_path`` = ``image_dir/name``.
    ``extra``: more top-level keys (e.g. ``ply_file_path``). The write is atomic (temp file + rename).
    """
    path = Path(path)
    c2w_gl = rigid_inverse(cams.w2c) @ GL_FROM_CV
    uniform = _intrinsics_uniform(cams)
    w, h = int(cams.width), int(cams.height)

    def intr(i):
        return {"fl_x": float(cams.fx[i]), "fl_y": float(cams.fy[i]), "cx": float(cams.cx[i]), "cy": float(cams.cy[i])}

    doc: dict = {"camera_model": "OPENCV", "w": w, "h": h, "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0}
    if len(cams):
        doc.update(intr(0))
        doc["camera_angle_x"] = 2.0 * math.atan(w / (2.0 * float(cams.fx[0])))
        doc["camera_angle_y"] = 2.0 * math.atan(h / (2.0 * float(cams.fy[0])))
    doc["frame"] = cams.frame
    if extra:
        doc.update(extra)
    frames = []
    for i, name in enumerate(cams.names):
        fr = {"file_path": f"{image_dir}/{name}" if image_dir else name,
              "transform_matrix": [[float(v) for v in row] for row in c2w_gl[i]]}
        if not uniform:
            fr.update(intr(i))
        frames.append(fr)
    doc["frames"] = frames
    # json writes floats with repr precision: the file holds exactly the float64 values above
    atomic.write_text(path, json.dumps(doc, indent=1) + "\n")


def _image_size(path: Path, file_path: str) -> tuple[int, int] | None:
    """(w, h) of the image a NeRF-synthetic frame names (``./train/r_0`` means ``train/r_0.png``)."""
    base = path.parent / file_path
    for cand in (base, base.with_name(base.name + ".png")):
        if cand.is_file():
            try:
                from PIL import Image

                with Image.open(cand) as im:
                    return im.size
            except Exception:  # PIL raises many types on unreadable images
                return None
    return None


def _frame_pose(fr: dict, where: str, problems: list[str]) -> np.ndarray | None:
    """w2c (OpenCV) of one transforms.json frame, or None with the problem appended."""
    tm = fr.get("transform_matrix")
    try:
        m = np.array(tm, dtype=np.float64)
    except (TypeError, ValueError):
        m = None
    if m is None or m.shape != (4, 4):
        shape = None if m is None else m.shape
        problems.append(f"{where}.transform_matrix must be a 4x4 array of numbers, got "
                        f"{'shape ' + str(shape) if shape is not None else repr(tm)[:60]}")
    elif _check_rigid(m, f"{where}.transform_matrix", problems):
        return rigid_inverse(m @ GL_FROM_CV)
    return None


def _frame_intrinsics(path: Path, i: int, fr: dict, doc: dict, fp: str, sizes: list, where: str,
                      problems: list[str]) -> list[float] | None:
    """[fx, fy, cx, cy] of one frame (frame keys override top-level ones; its size is appended to
    ``sizes``), or None with the problem appended."""
    # intrinsics: frame overrides top level
    get = lambda k, fr=fr: fr.get(k, doc.get(k))  # noqa: E731
    for k in _DISTORTION_KEYS:
        v = get(k)
        if v is not None and (not isinstance(v, (int, float)) or v != 0):
            problems.append(f"{where}: distortion '{k}' = {v!r}; only undistorted pinhole cameras are supported")
    wh = [get("w"), get("h")]
    if any(v is None for v in wh):
        size = _image_size(path, fp) if i == 0 or not sizes else sizes[0]
        if size is None:
            problems.append(f"{where}: no 'w'/'h' fields and the image '{fp}' cannot be read for its size")
            return None
        wh = [size[0] if wh[0] is None else wh[0], size[1] if wh[1] is None else wh[1]]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 and float(v).is_integer()
               for v in wh):
        problems.append(f"{where}: 'w'/'h' must be positive integers, got {wh}")
        return None
    w, h = int(wh[0]), int(wh[1])
    sizes.append((w, h))
    fx, fy = get("fl_x"), get("fl_y")
    if fx is None:
        ax = get("camera_angle_x")
        if ax is None:
            problems.append(f"{where}: no focal length: expected 'fl_x' or 'camera_angle_x'")
            return None
        if not isinstance(ax, (int, float)) or not 0 < ax < math.pi:
            problems.append(f"{where}: 'camera_angle_x' must be in (0, pi) radians, got {ax!r}")
            return None
        fx = 0.5 * w / math.tan(0.5 * ax)
    if fy is None:
        ay = get("camera_angle_y")
        if ay is None:
            fy = fx
        elif isinstance(ay, (int, float)) and 0 < ay < math.pi:
            fy = 0.5 * h / math.tan(0.5 * ay)
        else:
            problems.append(f"{where}: 'camera_angle_y' must be in (0, pi) radians, got {ay!r}")
            return None
    cx, cy = get("cx"), get("cy")
    cx = 0.5 * w if cx is None else cx
    cy = 0.5 * h if cy is None else cy
    vals = {"fl_x": fx, "fl_y": fy, "cx": cx, "cy": cy}
    bad = [k for k, v in vals.items()
           if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v)]
    bad += [k for k in ("fl_x", "fl_y") if k not in bad and vals[k] <= 0]
    if bad:
        problems.append(f"{where}: intrinsics {bad} must be finite numbers (focal lengths > 0), got "
                        f"{ {k: vals[k] for k in bad} }")
        return None
    return [float(fx), float(fy), float(cx), float(cy)]


def read_transforms_json(path, *, frame: str | None = None) -> Cameras:
    """Read a NeRF-synthetic or nerfstudio ``transforms.json`` into Cameras (w2c, OpenCV axes).

    Intrinsics: per-frame ``fl_x fl_y cx cy w h`` override top-level ones; without focal lengths
    ``camera_angle_x`` (and ``camera_angle_y``) are used with ``cx, cy`` at the image centre; without
    ``w, h`` the size is read from the first frame's image (NeRF-synthetic files do not store it).
    Nonzero distortion and non-pinhole camera models are refused (undistort first).
    frame: up axis of the world (``z_up``/``y_up``); default the file's ``frame`` key, else ``z_up``.
    Image names are the ``file_path`` base names (``.png`` added where the path has no extension).
    """
    path = Path(path)
    if path.is_dir():
        path = path / "transforms.json"
    if path.is_file() and path.stat().st_size == 0:
        raise InputError(f"{path}: empty file, expected a transforms.json object with 'frames'")
    doc = read_json(path)
    if not isinstance(doc, dict):
        raise InputError(f"{path}: top level must be a JSON object with 'frames', got {type(doc).__name__}")
    frames = doc.get("frames")
    if not isinstance(frames, list) or not frames:
        raise InputError(f"{path}: field 'frames' must be a non-empty list of camera frames, got {frames!r:.80}")
    problems: list[str] = []
    model = doc.get("camera_model", "OPENCV")
    if model not in ("OPENCV", "PINHOLE", "SIMPLE_PINHOLE"):
        problems.append(f"field 'camera_model' is {model!r}; only pinhole cameras (OPENCV with zero distortion, "
                        f"PINHOLE) are supported")
    w2cs, intr, names, sizes = [], [], [], []
    for i, fr in enumerate(frames):
        where = f"frames[{i}]"
        if not isinstance(fr, dict):
            problems.append(f"{where} must be an object, got {type(fr).__name__}")
            continue
        fp = fr.get("file_path")
        if not isinstance(fp, str) or not fp:
            problems.append(f"{where}.file_path must be a non-empty string, got {fp!r}")
            fp = f"r_{i:03d}"
        name = Path(fp).name
        names.append(name if Path(name).suffix else name + ".png")
        w2c = _frame_pose(fr, where, problems)
        if w2c is not None:
            w2cs.append(w2c)
        k = _frame_intrinsics(path, i, fr, doc, fp, sizes, where, problems)
        if k is not None:
            intr.append(k)
    if len(set(sizes)) > 1:
        problems.append(f"all frames must share one image size, got {sorted(set(sizes))}")
    fr_name = frame if frame is not None else doc.get("frame", "z_up")
    if fr_name not in FRAMES:
        problems.append(f"field 'frame' must be one of {FRAMES}, got {fr_name!r}")
    _raise(path, problems)
    k = np.array(intr)
    w, h = sizes[0]
    return Cameras(np.stack(w2cs), k[:, 0], k[:, 1], k[:, 2], k[:, 3], w, h, names, fr_name)


# --------------------------------------------------------------------------------------------------
# COLMAP text


def write_colmap_text(cams: Cameras, folder, *, points: np.ndarray | None = None,
                      colors: np.ndarray | None = None) -> list[str]:
    """Write COLMAP ``cameras.txt`` (PINHOLE, one camera per distinct intrinsics), ``images.txt``
    (w2c as QW QX QY QZ TX TY TZ, OpenCV axes) and ``points3D.txt`` into ``folder``.

    points : (P, 3) float64 world points and colors : (P, 3) uint8 for ``points3D.txt`` (no tracks);
    without them the file has only its header. Returns the written file names.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    bad = [n for n in cams.names if not n or any(ch.isspace() for ch in n)]
    if bad:
        raise InputError(f"{folder}: COLMAP image names may not be empty or contain white space, got {bad[:5]}")
    intr = np.stack([cams.fx, cams.fy, cams.cx, cams.cy], 1)
    cam_ids: dict[tuple, int] = {}
    per_image = []
    for row in intr:
        key = tuple(float(v) for v in row)
        per_image.append(cam_ids.setdefault(key, len(cam_ids) + 1))
    lines = ["# Camera list with one line of data per camera:",
             "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
             f"# Number of cameras: {len(cam_ids)}"]
    for key, cid in cam_ids.items():
        lines.append(f"{cid} PINHOLE {int(cams.width)} {int(cams.height)} " + " ".join(_num(v) for v in key))
    atomic.write_text(folder / "cameras.txt", "\n".join(lines) + "\n")

    lines = ["# Image list with two lines of data per image:",
             "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
             "#   POINTS2D[] as (X, Y, POINT3D_ID)",
             f"# Number of images: {len(cams)}, mean observations per image: 0"]
    for i in range(len(cams)):
        q = rotmat_to_quat_wxyz(cams.w2c[i, :3, :3])
        t = cams.w2c[i, :3, 3]
        lines.append(f"{i + 1} " + " ".join(_num(v) for v in (*q, *t)) + f" {per_image[i]} {cams.names[i]}")
        lines.append("")  # POINTS2D line (no observations)
    atomic.write_text(folder / "images.txt", "\n".join(lines) + "\n")

    pts = np.zeros((0, 3)) if points is None else np.asarray(points, np.float64).reshape(-1, 3)
    cols = np.full((len(pts), 3), 128, np.uint8) if colors is None else np.asarray(colors, np.uint8).reshape(-1, 3)
    lines = ["# 3D point list with one line of data per point:",
             "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)",
             f"# Number of points: {len(pts)}, mean track length: 0"]
    for j, (p, c) in enumerate(zip(pts, cols)):
        lines.append(f"{j + 1} {_num(p[0])} {_num(p[1])} {_num(p[2])} {int(c[0])} {int(c[1])} {int(c[2])} 0.0")
    atomic.write_text(folder / "points3D.txt", "\n".join(lines) + "\n")
    return ["cameras.txt", "images.txt", "points3D.txt"]


def read_colmap_text(folder, *, frame: str = "z_up") -> Cameras:
    """Read COLMAP ``cameras.txt`` + ``images.txt`` from ``folder`` into Cameras (images in file order).

    Pinhole models, or distorted ones (SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV) only when all their
    distortion parameters are 0 (``images.load`` undistorts the others). frame: the world's up axis
    (COLMAP does not record it). The parser is ``splatbridge.artifacts.colmap``.
    """
    return _pinhole_cameras(folder, frame, binary=False)


def read_colmap_binary(folder, *, frame: str = "z_up") -> Cameras:
    """Read a COLMAP binary model (``cameras.bin`` + ``images.bin`` in ``folder``), like ``read_colmap_text``."""
    return _pinhole_cameras(folder, frame, binary=True)


def _pinhole_cameras(folder, frame: str, *, binary: bool) -> Cameras:
    from .colmap import _raise, read_model

    folder = Path(folder)
    if frame not in FRAMES:
        raise InputError(f"{folder}: frame must be one of {FRAMES}, got {frame!r}")
    ext = "bin" if binary else "txt"
    if not (folder / f"cameras.{ext}").is_file():
        raise InputError(f"{folder / f'cameras.{ext}'}: file not found (a COLMAP model needs cameras.{ext} and "
                         f"images.{ext})")
    model = read_model(folder, prefer="binary" if binary else "text")
    cams, images = model.cameras, model.images
    _raise(folder / f"cameras.{ext}", [
        f"camera {cid} ({c.model}) has nonzero distortion {c.distortion}; only undistorted pinhole cameras are "
        f"supported here (images.load undistorts; or run 'colmap image_undistorter')"
        for cid, c in cams.items() if c.distorted])
    sizes = sorted({(cams[im.camera_id].width, cams[im.camera_id].height) for im in images})
    if len(sizes) > 1:
        _raise(folder / f"images.{ext}", [f"all images must share one camera size, got {sizes}"])
    k = np.array([cams[im.camera_id].intrinsics for im in images])
    (w, h), = sizes
    return Cameras(np.stack([im.w2c for im in images]), k[:, 0], k[:, 1], k[:, 2], k[:, 3], w, h,
                   [im.name for im in images], frame)


__all__ = ["Cameras", "write_transforms_json", "read_transforms_json", "write_colmap_text", "read_colmap_text",
           "read_colmap_binary"]
