"""COLMAP sparse models as stored: cameras with their model and distortion parameters, registered images
with w2c poses, in text (``cameras.txt``, ``images.txt``) or binary (``cameras.bin``, ``images.bin``) form.

This is the raw model (distortion kept) that ``images.load`` undistorts; ``Cameras`` (pinhole only) is
built from it by ``pinhole_cameras``. Layout and byte order follow COLMAP's ``reconstruction_io.cc``
(little-endian; image names NUL-terminated). Conventions: w2c with OpenCV axes, pixel centres at +0.5.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from .frames import quat_wxyz_to_rotmat

QUAT_TOL = 1e-4  # max | |q| - 1 | accepted before normalising (text written at %.6g)
# model name -> (binary id, number of params, [indices of fx, fy, cx, cy] in params)
MODELS = {
    "SIMPLE_PINHOLE": (0, 3, [0, 0, 1, 2]), "PINHOLE": (1, 4, [0, 1, 2, 3]),
    "SIMPLE_RADIAL": (2, 4, [0, 0, 1, 2]), "RADIAL": (3, 5, [0, 0, 1, 2]), "OPENCV": (4, 8, [0, 1, 2, 3]),
    "FULL_OPENCV": (6, 12, [0, 1, 2, 3]),
}
_BY_ID = {v[0]: k for k, v in MODELS.items()}
_OTHER_IDS = {5: "OPENCV_FISHEYE", 7: "FOV", 8: "SIMPLE_RADIAL_FISHEYE", 9: "RADIAL_FISHEYE", 10: "THIN_PRISM_FISHEYE"}


@dataclass
class ColmapCamera:
    model: str
    width: int
    height: int
    params: list[float]

    @property
    def intrinsics(self) -> list[float]:
        """[fx, fy, cx, cy] pixels."""
        return [float(self.params[i]) for i in MODELS[self.model][2]]

    @property
    def distortion(self) -> list[float]:
        n_pin = 3 if self.model in ("SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL") else 4
        return [float(v) for v in self.params[n_pin:]]

    @property
    def distorted(self) -> bool:
        return any(d != 0 for d in self.distortion)


@dataclass
class ColmapImage:
    image_id: int
    name: str
    camera_id: int
    w2c: np.ndarray  # (4, 4) float64


@dataclass
class ColmapModel:
    folder: Path
    cameras: dict[int, ColmapCamera]
    images: list[ColmapImage]  # in file order
    binary: bool


def find_model(folder: Path) -> Path:
    """The folder holding cameras.{bin,txt}: ``folder`` itself, ``folder/sparse/0`` or ``folder/sparse``."""
    folder = Path(folder)
    for sub in (folder, folder / "sparse" / "0", folder / "sparse"):
        if (sub / "cameras.bin").is_file() or (sub / "cameras.txt").is_file():
            return sub
    raise InputError(f"{folder}: no COLMAP model: expected cameras.bin/images.bin or cameras.txt/images.txt "
                     f"in ., sparse/0 or sparse")


def read_model(folder, *, prefer: str = "binary") -> ColmapModel:
    """Read the COLMAP model in ``folder`` (binary when ``cameras.bin`` is there and ``prefer`` is binary,
    else text); raises one InputError naming the file and every bad record."""
    folder = find_model(Path(folder))
    has_bin, has_txt = (folder / "cameras.bin").is_file(), (folder / "cameras.txt").is_file()
    binary = has_bin and (prefer == "binary" or not has_txt)
    ext = "bin" if binary else "txt"
    read_cams, read_images = (_read_cameras_bin, _read_images_bin) if binary else (_read_cameras_txt, _read_images_txt)
    cams = read_cams(folder / f"cameras.{ext}")
    images = read_images(folder / f"images.{ext}")
    _raise(folder / f"images.{ext}", [f"image {im.name!r}: CAMERA_ID {im.camera_id} is not in cameras.{ext}"
                                      for im in images if im.camera_id not in cams])
    return ColmapModel(folder, cams, images, binary)


def _raise(path: Path, problems: list[str]) -> None:
    if problems:
        if len(problems) == 1:
            raise InputError(f"{path}: {problems[0]}")
        raise InputError(f"{path}: {len(problems)} problems:\n" + "\n".join(f"  - {p}" for p in problems[:12]))


def _check_camera(cid: int, cam: ColmapCamera, where: str, problems: list[str]) -> None:
    if cam.width <= 0 or cam.height <= 0:
        problems.append(f"{where}: camera {cid} WIDTH and HEIGHT must be > 0, got {cam.width}x{cam.height}")
    if not all(math.isfinite(v) for v in cam.params):
        problems.append(f"{where}: camera {cid} has NaN or inf PARAMS")
    elif min(cam.intrinsics[:2]) <= 0:
        problems.append(f"{where}: camera {cid} focal lengths must be > 0, got {cam.intrinsics[:2]}")


def _pose(q, t, where: str, problems: list[str]) -> np.ndarray | None:
    q = np.asarray(q, np.float64)
    if not np.all(np.isfinite(q)) or not np.all(np.isfinite(t)):
        problems.append(f"{where}: NaN or inf in the pose")
        return None
    nq = float(np.linalg.norm(q))
    if abs(nq - 1.0) > QUAT_TOL:
        problems.append(f"{where}: quaternion QW QX QY QZ must be unit length, |q| = {nq:.6g}")
        return None
    m = np.eye(4)
    m[:3, :3] = quat_wxyz_to_rotmat(q / nq, normalize=False)
    m[:3, 3] = t
    return m


def _data_lines(path: Path) -> list[tuple[int, str]]:
    """(line number, stripped text) of every line; callers skip comments (images.txt needs blank lines)."""
    if not path.is_file():
        raise InputError(f"{path}: file not found (a COLMAP text model needs cameras.txt and images.txt)")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file (binary COLMAP models are cameras.bin/images.bin; or convert "
                         f"with 'colmap model_converter --output_type TXT')") from None
    return [(i + 1, ln.strip()) for i, ln in enumerate(text.splitlines())]


def _floats(tokens: list[str], where: str, problems: list[str]) -> list[float] | None:
    try:
        return [float(t) for t in tokens]
    except ValueError:
        problems.append(f"{where}: expected numbers, got {' '.join(tokens)[:60]!r}")
        return None


def _read_cameras_txt(path: Path) -> dict[int, ColmapCamera]:
    cams: dict[int, ColmapCamera] = {}
    problems: list[str] = []
    for ln, text in _data_lines(path):
        if not text or text.startswith("#"):
            continue
        tok = text.split()
        where = f"line {ln}"
        if len(tok) < 4:
            problems.append(f"{where}: expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS...', got {text[:60]!r}")
            continue
        model = tok[1]
        if model not in MODELS:
            problems.append(f"{where}: camera MODEL {model!r} is not supported; expected one of {sorted(MODELS)} "
                            f"(undistort others with 'colmap image_undistorter')")
            continue
        if len(tok) != 4 + MODELS[model][1]:
            problems.append(f"{where}: model {model} needs {MODELS[model][1]} PARAMS, got {len(tok) - 4}")
            continue
        try:
            cid, w, h = int(tok[0]), int(tok[2]), int(tok[3])
        except ValueError:
            problems.append(f"{where}: CAMERA_ID, WIDTH and HEIGHT must be integers, "
                            f"got {tok[0]!r} {tok[2]!r} {tok[3]!r}")
            continue
        params = _floats(tok[4:], f"{where} PARAMS", problems)
        if params is None:
            continue
        if cid in cams:
            problems.append(f"{where}: CAMERA_ID {cid} defined twice")
        cams[cid] = ColmapCamera(model, w, h, params)
        _check_camera(cid, cams[cid], where, problems)
    if not cams and not problems:
        problems.append("no cameras defined")
    _raise(path, problems)
    return cams


def _read_images_txt(path: Path) -> list[ColmapImage]:
    lines = _data_lines(path)
    out: list[ColmapImage] = []
    problems: list[str] = []
    i = 0
    while i < len(lines):
        ln, text = lines[i]
        i += 1
        if not text or text.startswith("#"):
            continue
        i += 1  # the POINTS2D line that follows every image line (may be empty)
        tok = text.split()
        where = f"line {ln}"
        try:
            iid, cid, name = int(tok[0]), int(tok[8]), " ".join(tok[9:])
            if not name:
                raise IndexError
        except (ValueError, IndexError):
            problems.append(f"{where}: expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME', got {text[:60]!r}")
            continue
        v = _floats(tok[1:8], f"{where} QW..TZ", problems)
        m = None if v is None else _pose(v[:4], v[4:7], where, problems)
        if m is not None:
            out.append(ColmapImage(iid, name, cid, m))
    if not out and not problems:
        problems.append("no images defined")
    _raise(path, problems)
    return out


class _Bin:
    def __init__(self, path: Path):
        if not path.is_file():
            raise InputError(f"{path}: file not found (a COLMAP binary model needs cameras.bin and images.bin)")
        self.path, self.data, self.pos = path, path.read_bytes(), 0

    def read(self, fmt: str):
        n = struct.calcsize(fmt)
        if self.pos + n > len(self.data):
            raise InputError(f"{self.path}: truncated at byte {self.pos} of {len(self.data)} "
                             f"(expected {n} more bytes); the file is damaged or not a COLMAP binary model")
        vals = struct.unpack_from(fmt, self.data, self.pos)
        self.pos += n
        return vals

    def cstring(self) -> str:
        end = self.data.find(b"\0", self.pos)
        if end < 0:
            raise InputError(f"{self.path}: image name at byte {self.pos} has no terminating NUL (damaged file)")
        s = self.data[self.pos:end].decode("utf-8", errors="replace")
        self.pos = end + 1
        return s


def _read_cameras_bin(path: Path) -> dict[int, ColmapCamera]:
    f = _Bin(path)
    (n,) = f.read("<Q")
    cams: dict[int, ColmapCamera] = {}
    problems: list[str] = []
    for k in range(n):
        cid, mid, w, h = f.read("<iiQQ")
        model = _BY_ID.get(mid)
        if model is None:
            raise InputError(f"{path}: camera {cid} has model {_OTHER_IDS.get(mid, f'id {mid}')}; supported: "
                             f"{sorted(MODELS)}")
        cams[cid] = ColmapCamera(model, int(w), int(h), list(f.read(f"<{MODELS[model][1]}d")))
        _check_camera(cid, cams[cid], f"camera record {k}", problems)
    if f.pos != len(f.data):
        problems.append(f"{len(f.data) - f.pos} bytes after the {n} camera records (damaged file?)")
    _raise(path, problems)
    return cams


def _read_images_bin(path: Path) -> list[ColmapImage]:
    f = _Bin(path)
    (n,) = f.read("<Q")
    out: list[ColmapImage] = []
    problems: list[str] = []
    for k in range(n):
        vals = f.read("<i7di")
        name = f.cstring()
        (n2d,) = f.read("<Q")
        if f.pos + 24 * n2d > len(f.data):
            raise InputError(f"{path}: image {name!r} claims {n2d} 2D points past the end of the file (damaged)")
        f.pos += 24 * n2d  # x, y (double), point3D_id (int64)
        m = _pose(vals[1:5], vals[5:8], f"image {name!r}", problems)
        if m is not None:
            out.append(ColmapImage(vals[0], name, vals[8], m))
    if not out and not problems:
        problems.append("no images defined")
    _raise(path, problems)
    return out


__all__ = ["ColmapCamera", "ColmapImage", "ColmapModel", "MODELS", "find_model", "read_model"]
