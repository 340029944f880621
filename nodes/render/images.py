"""Training folders: a RenderSet written as images + transforms.json + COLMAP text, for other 3DGS trainers.

Layout (``path/``)::

    images/r_000.png ...      RGBA PNG, straight (un-premultiplied) colour, alpha = coverage
    transforms.json           nerfstudio / NeRF-synthetic cameras (c2w OpenGL), file_path images/<name>,
                              ply_file_path sparse_pc.ply
    sparse/0/cameras.txt      COLMAP PINHOLE cameras
    sparse/0/images.txt       COLMAP w2c poses (OpenCV), NAME = image file name in images/
    sparse/0/points3D.txt     surface points back-projected from the depth buffers (init for 3DGS)
    sparse_pc.ply             the same points as a PLY (x y z red green blue)

The layout is the one INRIA 3DGS's COLMAP loader (``-s path``: PINHOLE cameras, images/, points3D for
initialisation) and nerfstudio's ``nerfstudio-data`` parser (transforms.json) expect; both composite a
straight-alpha RGBA PNG over their own background. (Checked against their documented formats, not by
running them here: neither is installed.) The folder is written to a
temporary sibling and renamed into place, so a reader never sees half a dataset.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import Field

from splatbridge import InputError, NodeError, atomic, node, progress
from splatbridge.artifacts import Cameras, Metrics, RenderSet
from splatbridge.artifacts.cameras import write_colmap_text, write_transforms_json
from splatbridge.artifacts.frames import rigid_inverse

ALPHA_EPS = 1e-6  # alpha below this counts as empty when un-premultiplying colour
BACKGROUND_TOL = 1.0 / 512  # empty pixels agreeing within half an 8-bit step share one background


def straight_rgba(rgb: np.ndarray, alpha: np.ndarray, background) -> np.ndarray:
    """(H, W, 4) uint8 RGBA with straight colour: c = (rgb - (1 - α)·bg) / α, so c·α + (1 - α)·bg = rgb.

    rgb : (H, W, 3) float in [0, 1] composited over ``background``; alpha : (H, W) float in [0, 1].
    """
    a = np.clip(alpha, 0.0, 1.0)[..., None]
    bg = np.asarray(background, np.float32).reshape(1, 1, 3)
    c = np.where(a > ALPHA_EPS, (rgb - (1.0 - a) * bg) / np.maximum(a, ALPHA_EPS), 0.0)
    out = np.concatenate([np.clip(c, 0.0, 1.0), a], -1)
    return np.round(out * 255.0).astype(np.uint8)


def infer_background(renders: RenderSet) -> np.ndarray:
    """(3,) the colour of the empty (alpha = 0) pixels, which is the background the RGB was composited over.

    Raises InputError when empty pixels disagree (the caller must then say which background was used);
    black when no pixel is empty (then the background affects nothing but partly covered pixels).
    """
    empty = renders.alpha <= 0
    if not np.any(empty):
        return np.zeros(3, np.float32)
    px = renders.rgb[empty]
    bg = np.median(px, axis=0)
    if np.max(np.abs(px - bg)) > BACKGROUND_TOL:
        raise InputError("render.save_images: empty pixels (alpha = 0) have different colours, so the background "
                         "cannot be inferred; pass 'background' (the RGB the renders were composited over)")
    return bg.astype(np.float32)


def surface_points(renders: RenderSet, n_points: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) float64 world points and (P, 3) uint8 colours, back-projected from pixel-centre depths.

    Pixels with depth > 0 and alpha = 1 (fully covered) are candidates; ``n_points`` of them are drawn
    uniformly without replacement (all of them if fewer), with ``seed``.
    """
    cams, depth = renders.cameras, renders.depth
    if depth is None or n_points == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.uint8)
    valid = (depth > 0) & (renders.alpha >= 1.0)
    idx = np.flatnonzero(valid)
    if len(idx) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.uint8)
    rng = np.random.default_rng(seed)
    if len(idx) > n_points:
        idx = np.sort(rng.choice(idx, n_points, replace=False))
    c, y, x = np.unravel_index(idx, depth.shape)
    z = depth[c, y, x].astype(np.float64)
    pc = np.stack([(x + 0.5 - cams.cx[c]) / cams.fx[c] * z, (y + 0.5 - cams.cy[c]) / cams.fy[c] * z, z], 1)
    c2w = rigid_inverse(cams.w2c)[c]
    pw = np.einsum("nij,nj->ni", c2w[:, :3, :3], pc) + c2w[:, :3, 3]
    col = np.round(np.clip(renders.rgb[c, y, x], 0, 1) * 255).astype(np.uint8)
    return pw, col


def _write_points_ply(path: Path, pts: np.ndarray, cols: np.ndarray) -> None:
    from plyfile import PlyData, PlyElement

    fields = [("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    v = np.empty(len(pts), dtype=fields)
    v["x"], v["y"], v["z"] = pts.T
    v["red"], v["green"], v["blue"] = cols.T
    PlyData([PlyElement.describe(v, "vertex")], text=False).write(str(path))


def _image_names(cams: Cameras) -> list[str]:
    names = [n if n.lower().endswith(".png") else n + ".png" for n in cams.names]
    bad = [n for n in names if "/" in n or "\\" in n or n.startswith(".") or any(ch.isspace() for ch in n)]
    if bad or len(set(names)) != len(names):
        raise InputError(f"render.save_images: camera names must be unique plain file names without spaces, "
                         f"got {bad[:5] or 'duplicates'}")
    return names


def write_training_folder(renders: RenderSet, path, *, background=None, n_points: int = 20000,
                          seed: int = 0, overwrite: bool = True) -> dict:
    """Write the training folder (see module docstring) atomically; returns a summary dict."""
    from PIL import Image

    cams = renders.cameras
    if cams is None:
        raise InputError("render.save_images: the RenderSet has no cameras; a training folder needs poses")
    C, H, W, _ = renders.rgb.shape
    if len(cams) != C or (cams.width, cams.height) != (W, H):
        raise InputError(f"render.save_images: {C} views of {W}x{H} but cameras are {len(cams)} of "
                         f"{cams.width}x{cams.height}")
    if not np.any(renders.alpha > 0):
        raise InputError("render.save_images: every view is empty (alpha = 0 everywhere); check the cameras")
    names = _image_names(cams)
    background = infer_background(renders) if background is None else np.asarray(background, np.float32)
    out = Path(path).expanduser().resolve()
    if out.exists() and not out.is_dir():
        raise InputError(f"render.save_images: {out} exists and is not a folder")
    if out.exists() and not overwrite:
        raise InputError(f"render.save_images: {out} exists (set overwrite: true to replace it)")
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic.target_dir(out) as tmp:  # the folder is replaced as a whole: no mix of old and new files
        (tmp / "images").mkdir()
        for i, name in enumerate(names):
            rgba = straight_rgba(renders.rgb[i], renders.alpha[i], background)
            Image.fromarray(rgba, "RGBA").save(tmp / "images" / name)
            progress(i + 1, C + 1, "writing images")
        pts, cols = surface_points(renders, n_points, seed)
        cams_out = Cameras(cams.w2c, cams.fx, cams.fy, cams.cx, cams.cy, cams.width, cams.height, names, cams.frame)
        extra = {"ply_file_path": "sparse_pc.ply"} if len(pts) else None
        write_transforms_json(cams_out, tmp / "transforms.json", image_dir="images", extra=extra)
        write_colmap_text(cams_out, tmp / "sparse" / "0", points=pts, colors=cols)
        if len(pts):
            _write_points_ply(tmp / "sparse_pc.ply", pts, cols)
    progress(C + 1, C + 1, "done")
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    return {"path": str(out), "files": files, "n_images": C, "n_points": len(pts), "width": W, "height": H}


@node("render.save_images", version="1", always_run=True)
def save_images(
    renders: RenderSet,
    *,
    path: Annotated[str, Field(min_length=1, description="output folder; replaced atomically if it exists")],
    background: Annotated[tuple[float, float, float] | None, Field(
        description="the background the RGB was composited over (removed to write straight-alpha PNGs); "
                    "default: the colour of the empty pixels")] = None,
    n_points: Annotated[int, Field(ge=0, description="surface points back-projected from depth for "
                                   "points3D.txt (3DGS initialisation); 0 = none")] = 20000,
    seed: int = 0,
    overwrite: bool = True,
) -> Metrics:
    """Write a training folder other 3DGS trainers read: images/*.png (RGBA), transforms.json, sparse/0/.

    Returns a receipt (Metrics: n_images, n_points, width, height; provenance: path and file list), not
    the RenderSet: the folder is the product, and a receipt keeps the cache from storing the renders twice.
    """
    try:
        info = write_training_folder(renders, path, background=background, n_points=n_points, seed=seed,
                                     overwrite=overwrite)
    except OSError as exc:  # parent is a file, read-only folder, full disk: the temp folder is already removed
        raise NodeError(f"render.save_images: cannot write to '{path}' ({exc.strerror or exc})",
                        op="render.save_images") from exc
    return Metrics({k: info[k] for k in ("n_images", "n_points", "width", "height")},
                   provenance={"path": info["path"], "files": info["files"]})
