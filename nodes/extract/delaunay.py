"""extract.delaunay (Gaussian Opacity Fields style): tetrahedralise the Gaussians, evaluate their view
opacity field at the tet vertices, marching tetrahedra with a binary search along the crossing edges.

Points: the centres of the opaque Gaussians plus the 8 corners of each one's ±3σ box (in its own frame),
so the tets straddle the surface closely where the Gaussians are (a flat Gaussian's corners sit ±3σ_n
either side of it), plus the 8 corners of a padded scene box so the hull is outside. scipy's Delaunay
(Qhull) tetrahedralises them. Bounded memory: when there are more than ``max_points`` points, they are
thinned on a voxel grid (one per cell, the cell grown until at most ``max_points`` remain), so Qhull's
memory is bounded whatever N is; the Gaussians themselves are only read through rendered depth maps.
The field is ``viewfield.ViewOpacityField``; its 0.5 level is the surface.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import NodeError, node, progress
from splatbridge.artifacts import Cameras, Gaussians, Mesh
from splatbridge.artifacts.frames import quat_wxyz_to_rotmat

from .components import keep_largest
from .marching_tets import marching_tets
from .viewfield import ViewOpacityField
from .views import check_gaussians, mesh_from, opacities, render_maps, scene_box

BOX_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64)
GROW = 1.25  # voxel-thinning cell growth per try


def tet_points(gaussians: Gaussians, keep: np.ndarray, box_sigmas: float) -> np.ndarray:
    """(N·9, 3) float64: centres, then the 8 corners of each kept Gaussian's ±box_sigmas·σ box."""
    m = gaussians.means[keep].astype(np.float64)
    R = quat_wxyz_to_rotmat(gaussians.quats[keep])  # (N, 3, 3), columns = local axes
    s = box_sigmas * np.exp(gaussians.log_scales[keep].astype(np.float64))
    corners = m[:, None, :] + np.einsum("nij,nkj->nki", R, BOX_CORNERS[None] * s[:, None, :])
    return np.concatenate([m, corners.reshape(-1, 3)])


def thin(points: np.ndarray, max_points: int, cell0: float) -> np.ndarray:
    """Indices of at most ``max_points`` points, one per voxel cell (the first in input order), cell >= cell0."""
    if len(points) <= max_points:
        return np.arange(len(points))
    lo = points.min(0)
    cell = cell0
    while True:
        q = np.floor((points - lo) / cell).astype(np.int64)
        _, first = np.unique(q, axis=0, return_index=True)
        if len(first) <= max_points:
            return np.sort(first)
        cell *= GROW


def level_surface(points: np.ndarray, field, *, n_bisect: int, n_outside: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Delaunay tets of ``points`` (Qhull), marching tets of ``field < 0`` with ``n_bisect`` bisections per
    crossing edge. field : callable (M, 3) -> (M,), < 0 inside. The last ``n_outside`` points (the hull
    box) are outside whatever the field says, so no surface reaches the hull and the result is closed.
    Returns (V, F) oriented outward."""
    from scipy.spatial import Delaunay, QhullError

    try:
        tets = Delaunay(points).simplices.astype(np.int64)
    except QhullError as exc:
        raise NodeError(f"extract.delaunay: Qhull failed on {len(points)} points ({str(exc).splitlines()[0]})") from None
    progress(1, 2, f"extract.delaunay: marching tets over {len(tets)} tets")
    values = field(points)
    if n_outside:
        values[len(points) - n_outside:] = np.maximum(values[len(points) - n_outside:], 1.0)
    return marching_tets(points, tets, values, field=field, n_bisect=n_bisect)


@node("extract.delaunay", version="3", requires=("scipy", "warp-lang"))
def delaunay(
    gaussians: Gaussians,
    cameras: Cameras,
    *,
    level: Annotated[float, Field(gt=0, lt=1, description="opacity level of the surface (GOF: 0.5)")] = 0.5,
    box_sigmas: Annotated[float, Field(gt=0, le=5, description="tet points on each Gaussian's ±kσ box corners")] = 3.0,
    min_opacity: Annotated[float, Field(ge=0, le=1, description="Gaussians below this opacity add no tet points")] = 0.1,
    max_points: Annotated[int, Field(ge=1000, le=20_000_000, description="at most this many tet points "
                                     "(voxel-thinned beyond it): bounds Qhull's memory")] = 200_000,
    n_bisect: Annotated[int, Field(ge=0, le=30, description="bisection steps on each crossing edge (0 = linear)")] = 6,
    band_px: Annotated[float, Field(gt=0, le=10, description="opacity ramp half-width around the median depth, "
                                    "in pixel footprints at the scene centre")] = 0.5,
    mode: Literal["3dgs", "surfel"] = "surfel",
    render_scale: Annotated[float, Field(gt=0, le=8, description="depth maps at this multiple of the cameras' resolution")] = 2.0,
    alpha_min: Annotated[float, Field(ge=0, le=1, description="pixels below this alpha are free space")] = 0.5,
    keep_components: Annotated[int, Field(ge=0, description="keep this many largest components; 0 = all")] = 50,
) -> Mesh:
    """Delaunay tets of the Gaussian centres + 3σ box corners, view opacity field at the vertices (min over
    cameras of the opacity accumulated in front of the point, from rendered median depth/alpha), marching
    tets at ``level`` with ``n_bisect`` bisections per crossing edge. A closed surface by construction."""
    op = "extract.delaunay"
    check_gaussians(gaussians, cameras, op)
    keep = opacities(gaussians) >= min_opacity
    if keep.sum() < 4:
        raise NodeError(f"{op}: {int(keep.sum())} Gaussians have opacity >= {min_opacity}; need at least 4")
    lo, hi = scene_box(gaussians)
    maps = render_maps(gaussians, cameras, depth="median", op=op, mode=mode, scale=render_scale)
    dist = np.linalg.norm(cameras.c2w[:, :3, 3] - 0.5 * (lo + hi), axis=1).mean()
    footprint = float(dist / maps.intrinsics[:, 0].mean())
    field = ViewOpacityField(maps, band=band_px * footprint, alpha_min=alpha_min)
    pad = 0.05 * np.linalg.norm(hi - lo)
    box = (lo - pad) + (hi - lo + 2 * pad) * (BOX_CORNERS > 0)
    P = tet_points(gaussians, keep, box_sigmas)
    P = P[np.all((P >= lo - pad) & (P <= hi + pad), axis=1)]
    sel = thin(P, max_points - len(box), cell0=0.25 * footprint)
    P = np.concatenate([P[sel], box])
    progress(0, 2, f"{op}: Delaunay of {len(P)} points")
    V, F = level_surface(P, lambda x: level - field(x), n_bisect=n_bisect, n_outside=len(box))
    V, F = keep_largest(V, F, keep_components)
    return mesh_from(V, F, gaussians, op, f"no tet vertex reaches opacity {level} (the cameras see no "
                     f"foreground with alpha >= {alpha_min}, or the Gaussians are too transparent)")
