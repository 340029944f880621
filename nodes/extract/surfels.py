"""2DGS surfel extraction (extract.surfels): points on each surfel disk with its normal -> screened Poisson
(the helpers in poisson.py)."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from splatbridge import InputError, NodeError, node
from splatbridge.artifacts import Cameras, Gaussians, Mesh
from splatbridge.artifacts.frames import quat_wxyz_to_rotmat

from .poisson import VISIBLE_TOL_SIGMAS, _subsample, orient_by_visibility, screened_poisson
from .views import check_gaussians, mesh_from, opacities, render_maps, scene_box, shortest_axes

FLAT_RATIO_MAX = 0.3  # surfels: median σ_min / σ_mid must be below this (2DGS disks have σ_min ~ 0)


@node("extract.surfels", version="3", requires=("pymeshlab",), resources={"pymeshlab": 1})
def surfels(
    gaussians: Gaussians,
    cameras: Cameras | None = None,
    *,
    samples_per_disk: Annotated[int, Field(ge=1, le=64, description="points drawn on each disk within 1σ")] = 4,
    depth: Annotated[int, Field(ge=4, le=14, description="Poisson octree depth")] = 10,
    trim_quantile: Annotated[float, Field(ge=0, lt=1, description="drop vertices below this density quantile")] = 0.1,
    min_opacity: Annotated[float, Field(ge=0, le=1, description="prune disks below this opacity")] = 0.5,
    max_points: Annotated[int, Field(gt=0)] = 400_000,
    seed: int = 0,
) -> Mesh:
    """2DGS path: points on each surfel disk (centre + samples within 1σ of its two tangent axes) with the
    disk normal -> screened Poisson. Normals are the disk axis as stored (2DGS: local z), or oriented
    towards the views that see them when cameras are given. Refuses non-flat Gaussians."""
    op = "extract.surfels"
    check_gaussians(gaussians, cameras, op)
    n, flat = shortest_axes(gaussians)
    med = float(np.median(flat))
    if med > FLAT_RATIO_MAX:
        raise InputError(f"{op}: the Gaussians are not surfels (median σ_min/σ_mid = {med:.2f} > {FLAT_RATIO_MAX}); "
                         "use extract.poisson with source: centers, or fit in 2DGS mode")
    keep = opacities(gaussians) >= min_opacity
    if not keep.any():
        raise NodeError(f"{op}: no surfel has opacity >= min_opacity={min_opacity}")
    lo, hi = scene_box(gaussians)
    g_means = gaussians.means[keep].astype(np.float64)
    normals = n[keep]
    if cameras is not None:
        maps = render_maps(gaussians, cameras, depth="median", op=op)
        sig_n = np.exp(gaussians.log_scales[keep].astype(np.float64)).min(1)
        normals = orient_by_visibility(g_means, normals, VISIBLE_TOL_SIGMAS * sig_n, maps)
    # tangent axes (the two larger scales) and their σ
    R = quat_wxyz_to_rotmat(gaussians.quats[keep])
    s = np.exp(gaussians.log_scales[keep].astype(np.float64))
    order = np.argsort(s, axis=1)
    t1 = np.take_along_axis(R, order[:, None, 2:3].repeat(3, 1), 2)[..., 0] * np.take_along_axis(s, order[:, 2:3], 1)
    t2 = np.take_along_axis(R, order[:, None, 1:2].repeat(3, 1), 2)[..., 0] * np.take_along_axis(s, order[:, 1:2], 1)
    rng = np.random.default_rng(seed)
    k = samples_per_disk
    if k == 1:
        P, N = g_means, normals
    else:
        r = np.sqrt(rng.random((len(g_means), k - 1)))  # uniform in the unit (1σ) disk
        a = 2 * np.pi * rng.random((len(g_means), k - 1))
        off = (r * np.cos(a))[..., None] * t1[:, None] + (r * np.sin(a))[..., None] * t2[:, None]
        P = np.concatenate([g_means, (g_means[:, None] + off).reshape(-1, 3)])
        N = np.concatenate([normals, np.repeat(normals, k - 1, 0)])
    idx = _subsample(len(P), max_points, seed)
    V, F = screened_poisson(P[idx], N[idx], depth=depth, trim_quantile=trim_quantile, lo=lo, hi=hi, op=op)
    return mesh_from(V, F, gaussians, op, f"Poisson + trimming removed every face (trim_quantile={trim_quantile})")
