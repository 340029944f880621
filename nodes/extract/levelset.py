"""extract.opacity_levelset (marching Gaussians): the density Σ αᵢ Gᵢ(x) on a grid (Warp kernel over a
hash grid, so each voxel visits only nearby Gaussians), then marching cubes at a level (SuGaR: 0.3).

A grid can only sample what it resolves: each Gaussian's covariance is widened by (voxel/2)² I with its
peak kept (a thin disc would otherwise fall between voxel centres). A surface sheet's level set is a thin
shell on both sides of it; the exterior (below-level voxels connected to the grid border) is flood-filled
and everything else counted as inside, so marching cubes returns the outer surface only.
"""

from __future__ import annotations

import threading
from typing import Annotated

import numpy as np
import warp as wp
from pydantic import Field

from splatbridge import InputError, NodeError, node, progress
from splatbridge.artifacts import Gaussians, Mesh
from splatbridge.artifacts.frames import quat_wxyz_to_rotmat

from .components import keep_largest
from .views import check_gaussians, mesh_from, opacities, scene_box

CUTOFF_SIGMAS = 3.0  # a Gaussian contributes within 3σ (of its widened covariance) of its mean
MAX_DENSE_VOXELS = 600**3  # the density grid is dense: refuse sizes that would not fit in a few GB


@wp.kernel
def _density_kernel(grid: wp.uint64, means: wp.array(dtype=wp.vec3), precisions: wp.array(dtype=wp.mat33),
                    amps: wp.array(dtype=wp.float32), radii: wp.array(dtype=wp.float32), radius: float,
                    origin: wp.vec3, voxel: float, ny: int, nz: int, offset: int, out: wp.array(dtype=wp.float32)):
    tid = wp.tid() + offset
    i = tid // (ny * nz)
    j = (tid // nz) % ny
    k = tid % nz
    x = origin + voxel * wp.vec3(float(i), float(j), float(k))
    acc = float(0.0)
    query = wp.hash_grid_query(grid, x, radius)
    idx = int(0)
    while wp.hash_grid_query_next(query, idx):
        d = x - means[idx]
        if wp.length(d) <= radii[idx]:
            m = wp.dot(d, precisions[idx] * d)
            if m < 2.0 * 9.0 * 9.0:
                acc += amps[idx] * wp.exp(-0.5 * m)
    out[tid] = acc


def density_grid(gaussians: Gaussians, keep: np.ndarray, lo: np.ndarray, dims: np.ndarray, voxel: float,
                 threads: int = 2) -> np.ndarray:
    """(X, Y, Z) float32 Σ αᵢ exp(-½ dᵀ (Σᵢ + (voxel/2)² I)⁻¹ d) at voxel centres lo + voxel·(i, j, k)."""
    g = gaussians
    means = g.means[keep].astype(np.float64)
    R = quat_wxyz_to_rotmat(g.quats[keep])
    var = np.exp(2 * g.log_scales[keep].astype(np.float64)) + (0.5 * voxel) ** 2
    prec = np.einsum("nij,nj,nkj->nik", R, 1.0 / var, R)
    radii = CUTOFF_SIGMAS * np.sqrt(var.max(1))
    radius = float(radii.max())
    amps = opacities(g)[keep]
    dev = "cpu"
    wp_means = wp.array(means.astype(np.float32), dtype=wp.vec3, device=dev)
    hg = wp.HashGrid(128, 128, 128, device=dev)
    hg.build(wp_means, radius)
    n = int(np.prod(dims))
    out = wp.zeros(n, dtype=wp.float32, device=dev)
    args = [hg.id, wp_means, wp.array(prec.astype(np.float32), dtype=wp.mat33, device=dev),
            wp.array(amps.astype(np.float32), dtype=wp.float32, device=dev),
            wp.array(radii.astype(np.float32), dtype=wp.float32, device=dev), radius,
            wp.vec3(*lo.astype(np.float32)), float(voxel), int(dims[1]), int(dims[2])]
    bounds = np.linspace(0, n, max(1, threads) + 1).astype(np.int64)

    def run(a, b):
        wp.launch(_density_kernel, dim=int(b - a), inputs=args + [int(a), out], device=dev)

    ts = [threading.Thread(target=run, args=(bounds[i], bounds[i + 1])) for i in range(len(bounds) - 1)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    wp.synchronize_device(dev)
    return out.numpy().reshape(tuple(int(d) for d in dims))


def outer_field(density: np.ndarray, level: float) -> np.ndarray:
    """Density with every voxel not connected to the grid border below ``level`` raised above it."""
    from scipy import ndimage

    below = density < level
    lab, _ = ndimage.label(below)
    border = np.unique(np.concatenate([lab[0].ravel(), lab[-1].ravel(), lab[:, 0].ravel(), lab[:, -1].ravel(),
                                       lab[:, :, 0].ravel(), lab[:, :, -1].ravel()]))
    exterior = np.isin(lab, border[border > 0])
    out = density.copy()
    out[below & ~exterior] = 2.0 * level + 1.0  # enclosed cavity: inside
    return out


@node("extract.opacity_levelset", version="1", requires=("warp-lang", "scikit-image"))
def opacity_levelset(
    gaussians: Gaussians,
    *,
    level: Annotated[float, Field(gt=0, description="density level of the surface (SuGaR: 0.3)")] = 0.3,
    resolution: Annotated[int, Field(ge=16, le=600, description="voxels along the longest scene-box side")] = 192,
    min_opacity: Annotated[float, Field(ge=0, le=1, description="prune Gaussians below this opacity")] = 0.0,
    outer_only: bool = True,
    keep_components: Annotated[int, Field(ge=0, description="keep this many largest components; 0 = all")] = 50,
) -> Mesh:
    """Marching cubes of the Gaussians' opacity-weighted density Σ αᵢ Gᵢ(x) at ``level``.

    outer_only: flood-fill the exterior and return only the outer surface of the level-set shell (a closed
    surface); false returns both sides of it.
    """
    from skimage.measure import marching_cubes

    op = "extract.opacity_levelset"
    check_gaussians(gaussians, None, op)
    keep = opacities(gaussians) >= max(min_opacity, 1e-6)
    if not keep.any():
        raise NodeError(f"{op}: no Gaussian has opacity >= {min_opacity}")
    lo, hi = scene_box(gaussians)
    voxel = float((hi - lo).max() / resolution)
    lo = lo - 2 * voxel
    dims = np.ceil((hi + 2 * voxel - lo) / voxel).astype(np.int64) + 1
    if np.prod(dims) > MAX_DENSE_VOXELS:
        raise InputError(f"{op}: a {tuple(dims)} dense grid is too large; lower resolution (got {resolution})")
    progress(0, 2, f"{op}: density on a {tuple(int(d) for d in dims)} grid")
    dens = density_grid(gaussians, keep, lo, dims, voxel)
    peak = float(dens.max())
    if peak < level:
        raise NodeError(f"{op}: the density never reaches level {level} (max {peak:.3g} on a {voxel:.3g} grid); "
                        "lower the level or raise the opacities")
    field = outer_field(dens, level) if outer_only else dens
    progress(1, 2, f"{op}: marching cubes")
    V, F, _, _ = marching_cubes(field, level=level, gradient_direction="descent", allow_degenerate=False)
    V = lo + V.astype(np.float64) * voxel
    V, F = keep_largest(V, F.astype(np.int64), keep_components)
    return mesh_from(V, F, gaussians, op, f"marching cubes found no surface at level {level}")
