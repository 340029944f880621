"""Gaussian initialisation from a sparse point cloud (SfM points) and from image masks (visual hull).

``gaussians.from_points`` is the 3DGS initialisation (Kerbl et al. 2023, ``create_from_pcd``): one
isotropic Gaussian per point, standard deviation = the mean distance to its 3 nearest neighbours
(the INRIA code uses the root of the mean squared distance, ``distCUDA2``; the mean distance is what the
paper states and is within a few per cent of it), identity rotation, opacity 0.1, SH DC from the point
colour and zero higher bands. ``gaussians.from_masks`` makes such a point cloud when the cameras are given
and no SfM points exist: voxels of the scene box whose projection lies inside every mask that sees them
(a visual hull), kept on the hull's surface, coloured from the images.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from splatbridge import InputError, node
from splatbridge.artifacts import Cameras, Gaussians, RenderSet, SurfaceSamples

from .initialize import RGB, Probability, SHDegree, gaussians_from_frames

# 3DGS's ``inverse_sigmoid(0.1 * ones)``: the initial opacity of SfM-initialised Gaussians
INIT_OPACITY = 0.1
# neighbours in the scale rule (3DGS ``distCUDA2``: the 3 nearest)
KNN = 3
# a voxel is inside the hull when its centre projects to mask >= this in every view that sees it
MASK_INSIDE = 0.5


def knn_scales(points: np.ndarray, k: int = KNN) -> np.ndarray:
    """(N,) mean distance of each point to its ``k`` nearest other points (scene units).

    Duplicate points (distance 0) would give a zero scale: those get the smallest positive mean distance
    of the cloud; a cloud of coincident points is refused."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, np.float64)
    k_eff = min(k, len(pts) - 1)
    d, _ = cKDTree(pts).query(pts, k=k_eff + 1)
    d = np.asarray(d, np.float64).reshape(len(pts), -1)[:, 1:]
    mean = d.mean(axis=1)
    pos = mean[mean > 0]
    if not len(pos):
        raise InputError("gaussians.from_points: all points coincide; no scale can follow from their spacing")
    return np.where(mean > 0, mean, pos.min())


def from_points_fn(points: SurfaceSamples, *, scale_factor: float = 1.0, opacity: float = INIT_OPACITY,
                   sh_degree: int = 3, default_color=(0.5, 0.5, 0.5), max_points: int = 0, seed: int = 0) -> Gaussians:
    """Plain-function form of ``gaussians.from_points`` (same arguments)."""
    if not isinstance(points, SurfaceSamples):
        raise InputError(f"gaussians.from_points: expected SurfaceSamples (points with colours), got "
                         f"{type(points).__name__}")
    if len(points) < 2:
        raise InputError(f"gaussians.from_points: needs at least 2 points for the k-NN scale rule, got {len(points)}")
    idx = np.arange(len(points))
    if max_points and len(points) > max_points:
        idx = np.sort(np.random.default_rng(seed).choice(len(points), max_points, replace=False))
    pts = points.points[idx]
    sig = scale_factor * knn_scales(pts)
    if points.colors is not None:
        col = np.clip(points.colors[idx].astype(np.float64), 0.0, 1.0)
    else:
        col = np.broadcast_to(np.asarray(default_color, np.float64), (len(pts), 3))
    frames = np.broadcast_to(np.eye(3), (len(pts), 3, 3))
    return gaussians_from_frames(pts, frames, np.stack([sig, sig, sig], 1), col, points.part_id[idx], opacity=opacity,
                                 sh_degree=sh_degree, part_names=points.part_names, units=points.units,
                                 frame=points.frame)


@node("gaussians.from_points", version="1")
def from_points(
    points: SurfaceSamples,
    *,
    scale_factor: Annotated[float, Field(gt=0, le=10, description="σ = factor · mean distance to the 3 nearest "
                                                                  "points (3DGS: 1)")] = 1.0,
    opacity: Probability = INIT_OPACITY,
    sh_degree: SHDegree = 3,
    default_color: Annotated[RGB, Field(description="rgb in [0, 1] where the points have no colour")] = (0.5, 0.5, 0.5),
    max_points: Annotated[int, Field(ge=0, description="keep at most this many points, a seeded random subset "
                                                       "(0 = all)")] = 0,
    seed: int = 0,
) -> Gaussians:
    """One isotropic Gaussian per point (3DGS init): σ = mean distance to the 3 nearest neighbours,
    identity rotation, opacity 0.1, SH DC from the point colour and zero higher bands; part ids kept.
    Normals of the points are not used (SfM points have none)."""
    return from_points_fn(points, scale_factor=scale_factor, opacity=opacity, sh_degree=sh_degree,
                          default_color=default_color, max_points=max_points, seed=seed)


def _project(cams: Cameras, i: int, pts: np.ndarray):
    """Pixel (u, v) and camera z of world points in camera i (pixel centres at +0.5)."""
    pc = pts @ cams.w2c[i, :3, :3].T + cams.w2c[i, :3, 3]
    z = pc[:, 2]
    zs = np.where(z > 1e-12, z, 1.0)
    return cams.fx[i] * pc[:, 0] / zs + cams.cx[i], cams.fy[i] * pc[:, 1] / zs + cams.cy[i], z


def _scene_box(cams: Cameras) -> tuple[np.ndarray, np.ndarray]:
    """A box around what the cameras look at: the least-squares point nearest to every optical axis,
    with half-size the mean camera distance to it times the tangent of half the field of view."""
    c2w = cams.c2w
    centres, axes = c2w[:, :3, 3], c2w[:, :3, 2]
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for c, d in zip(centres, axes):
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ c
    target = np.linalg.lstsq(A, b, rcond=None)[0]
    dist = np.linalg.norm(centres - target, axis=1).mean()
    half_fov = np.arctan(0.5 * max(cams.width, cams.height) / np.mean(np.minimum(cams.fx, cams.fy)))
    half = dist * np.tan(half_fov)
    return target - half, target + half


def hull_points(images: RenderSet, cams: Cameras, resolution: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Surface voxels of the visual hull: (M, 3) centres, (M, 3) rgb (mean over the views that see the
    voxel inside their mask), and the voxel size."""
    lo, hi = _scene_box(cams)
    size = float((hi - lo).max()) / resolution
    axes = [lo[d] + (np.arange(resolution) + 0.5) * size for d in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    inside = np.ones(len(grid), bool)
    seen = np.zeros(len(grid), np.int32)
    H, W = images.alpha.shape[1:]
    masks = images.mask if getattr(images, "mask", None) is not None else images.alpha  # photos: mask; renders: alpha
    for i in range(len(cams)):
        u, v, z = _project(cams, i, grid)
        ui, vi = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        vis = (z > 0) & (ui >= 0) & (ui < W) & (vi >= 0) & (vi < H)
        m = np.zeros(len(grid), np.float32)
        m[vis] = masks[i][vi[vis], ui[vis]]
        inside &= ~vis | (m >= MASK_INSIDE)
        seen += vis
    inside &= seen > 0
    occ = inside.reshape((resolution,) * 3)
    pad = np.pad(occ, 1)
    interior = np.ones_like(occ)
    for d in range(3):
        for s in (-1, 1):
            interior &= np.roll(pad, s, axis=d)[1:-1, 1:-1, 1:-1]
    surf = (occ & ~interior).reshape(-1)
    pts = grid[surf]
    col_sum, n = np.zeros((len(pts), 3)), np.zeros(len(pts))
    for i in range(len(cams)):
        u, v, z = _project(cams, i, pts)
        ui, vi = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        vis = (z > 0) & (ui >= 0) & (ui < W) & (vi >= 0) & (vi < H)
        col_sum[vis] += images.rgb[i][vi[vis], ui[vis]]
        n += vis
    return pts, col_sum / np.maximum(n, 1)[:, None], size


@node("gaussians.from_masks", version="1")
def from_masks(
    images: RenderSet,
    cameras: Cameras,
    *,
    resolution: Annotated[int, Field(ge=8, le=512, description="voxels along the longest side of the box the "
                                                              "cameras look at")] = 64,
    opacity: Probability = INIT_OPACITY,
    sh_degree: SHDegree = 3,
    units: Annotated[str, Field(description="units of the cameras' frame, recorded on the Gaussians")] = "mm",
) -> Gaussians:
    """Visual-hull init for given cameras without SfM points: voxels of the box the cameras look at that
    project inside every mask (RenderSet.mask, else alpha, >= 0.5) seeing them, kept on the hull's surface, coloured
    by the mean of the images there; then the 3DGS k-NN scale rule (``gaussians.from_points``).

    Needs masks: images whose alpha is 1 everywhere give the whole box's surface, a poor start."""
    if len(images) != len(cameras):
        raise InputError(f"gaussians.from_masks: 'images' has {len(images)} views but 'cameras' has {len(cameras)}")
    if images.rgb.shape[1:3] != (cameras.height, cameras.width):
        raise InputError(f"gaussians.from_masks: images are {images.rgb.shape[2]}x{images.rgb.shape[1]}, cameras "
                         f"{cameras.width}x{cameras.height}")
    pts, col, _ = hull_points(images, cameras, resolution)
    if len(pts) < 2:
        raise InputError(f"gaussians.from_masks: the visual hull of {len(images)} masks is empty at resolution "
                         f"{resolution}; check the masks (alpha) and that the cameras look at the object")
    samples = SurfaceSamples(pts, np.zeros_like(pts), colors=col, units=units, frame=cameras.frame)
    return from_points_fn(samples, opacity=opacity, sh_degree=sh_degree)
