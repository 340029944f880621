"""Per-view depth, alpha and normal maps of Gaussians (rendered one view at a time) and the scene box.

Extraction nodes read the Gaussians only through the project's rasteriser (``render.autograd.rasterize``),
so depth means exactly what ``render.gaussians`` renders: expected camera z or median depth (where the
accumulated alpha crosses 0.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from splatbridge import InputError, NodeError, progress
from splatbridge.artifacts import Cameras, Gaussians, Mesh
from splatbridge.artifacts.frames import quat_wxyz_to_rotmat

DEPTH_MODES = ("median", "expected")


@dataclass
class ViewMaps:
    """depth, alpha : (C, H, W) float32 (depth = camera z, 0 = none); normal : (C, H, W, 3) float32 world or None."""

    depth: np.ndarray
    alpha: np.ndarray
    normal: np.ndarray | None
    w2c: np.ndarray  # (C, 4, 4) float64 OpenCV
    intrinsics: np.ndarray  # (C, 4) float64 [fx, fy, cx, cy]


def intrinsics_of(cameras: Cameras) -> np.ndarray:
    return np.stack([cameras.fx, cameras.fy, cameras.cx, cameras.cy], 1).astype(np.float64)


def check_gaussians(gaussians: Gaussians, cameras: Cameras | None, op: str) -> None:
    if len(gaussians) == 0:
        raise InputError(f"{op}: the Gaussians are empty; nothing to extract")
    if cameras is not None and len(cameras) == 0:
        raise InputError(f"{op}: no cameras; depth-based extraction needs at least one view")


def render_maps(gaussians: Gaussians, cameras: Cameras, *, depth: str = "median", normals: bool = False,
                op: str = "extract", mode: str = "3dgs", scale: float = 1.0, antialiased: bool = False) -> ViewMaps:
    """Render depth (+ alpha, optional normals) of every camera with the Warp rasteriser, one view at a time.

    mode: the rasteriser's mode ("3dgs": a Gaussian's depth is its centre's z; "surfel": the z of the
    ray's intersection with the disk spanned by its two largest axes, so tilted flat Gaussians carry no
    centre-depth bias). scale: render at round(scale x width) x round(scale x height) pixels with the
    intrinsics scaled alike (same cameras, finer depth samples); the returned intrinsics are the scaled ones.
    antialiased: the rasteriser's antialiased mode (3dgs only; for Gaussians fitted with
    ``fit.gaussians(antialiased=true)``, so depth and alpha mean what the fit saw).
    """
    import torch

    try:
        from splatbridge.nodes.render.autograd import rasterize
    except ImportError as exc:  # the rasteriser is part of this distribution; a broken install says so
        raise NodeError(f"{op}: cannot import the Gaussian rasteriser splatbridge.nodes.render.autograd ({exc})") from None
    if depth not in DEPTH_MODES:
        raise InputError(f"{op}: depth must be one of {DEPTH_MODES}, got {depth!r}")
    g = gaussians
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a, np.float32))  # noqa: E731
    means, ls, q, lo, sh = t(g.means), t(g.log_scales), t(g.quats), t(g.logit_opacities), t(g.sh)
    if not scale > 0:
        raise InputError(f"{op}: render scale must be > 0, got {scale}")
    C = len(cameras)
    H, W = max(1, round(cameras.height * scale)), max(1, round(cameras.width * scale))
    D = np.zeros((C, H, W), np.float32)
    A = np.zeros((C, H, W), np.float32)
    N = np.zeros((C, H, W, 3), np.float32) if normals else None
    K = intrinsics_of(cameras)
    if scale != 1.0:
        K = np.stack([K[:, 0] * W / cameras.width, K[:, 1] * H / cameras.height,
                      K[:, 2] * W / cameras.width, K[:, 3] * H / cameras.height], 1)
    key = "median_depth" if depth == "median" else "depth"
    with torch.no_grad():
        for c in range(C):
            out = rasterize(means, ls, q, lo, sh, t(cameras.w2c[c]), t(K[c]), W, H, mode=mode,
                            antialiased=antialiased)
            D[c] = out[key].numpy()
            A[c] = out["alpha"].numpy()
            if normals:
                N[c] = out["normal"].numpy()
            progress(c + 1, C, f"{op}: rendering depth")
    if not np.any(D > 0):
        raise NodeError(f"{op}: the Gaussians render no depth in any of the {C} views "
                        "(cameras look away from them, or every opacity is ~0)")
    return ViewMaps(D, A, N, cameras.w2c.copy(), K)


def scene_box(gaussians: Gaussians, min_opacity: float = 1.0 / 255.0) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box (lo, hi) of the means of Gaussians with opacity >= min_opacity, padded by their 3σ extent."""
    op = 1.0 / (1.0 + np.exp(-gaussians.logit_opacities.astype(np.float64)))
    keep = op >= min_opacity
    if not keep.any():
        raise NodeError(f"extract: every Gaussian has opacity < {min_opacity:.3g}; nothing to extract")
    m = gaussians.means[keep].astype(np.float64)
    r = 3.0 * np.exp(gaussians.log_scales[keep].astype(np.float64)).max(1, keepdims=True)
    return (m - r).min(0), (m + r).max(0)


def transfer_parts(V: np.ndarray, F: np.ndarray, gaussians: Gaussians) -> np.ndarray:
    """(F,) int32 part id of each face = part of the Gaussian nearest to the face centroid."""
    from scipy.spatial import cKDTree

    if len(F) == 0 or len(gaussians.part_names) <= 1:
        return np.zeros(len(F), np.int32)
    _, idx = cKDTree(gaussians.means).query(V[F].mean(1), workers=2)
    return gaussians.part_id[idx].astype(np.int32)


def mesh_from(V: np.ndarray, F: np.ndarray, gaussians: Gaussians, op: str, hint: str) -> Mesh:
    """A Mesh in the Gaussians' units/frame with transferred part ids; an empty result is a NodeError."""
    if len(F) == 0:
        raise NodeError(f"{op} produced an empty mesh: {hint}")
    return Mesh(V, F, face_part=transfer_parts(V, F, gaussians), part_names=list(gaussians.part_names),
                units=gaussians.units, frame=gaussians.frame)


def opacities(gaussians: Gaussians) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-gaussians.logit_opacities.astype(np.float64)))


def shortest_axes(gaussians: Gaussians) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) unit world direction of each Gaussian's shortest axis and (N,) flatness σ_min / σ_mid."""
    R = quat_wxyz_to_rotmat(gaussians.quats)  # (N, 3, 3), columns = local axes in world
    s = gaussians.log_scales.astype(np.float64)
    order = np.argsort(s, axis=1)
    n = np.take_along_axis(R, order[:, None, :1].repeat(3, 1), 2)[..., 0]
    ss = np.exp(np.take_along_axis(s, order, 1))
    return n, ss[:, 0] / np.maximum(ss[:, 1], 1e-30)
