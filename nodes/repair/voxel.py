"""Voxel re-meshing: the boundary of a mesh's filled voxel solid, closed and two-manifold by construction.

The surface is sampled densely into a voxel grid, closed morphologically (gaps up to ``2 * close_voxels``
voxels are bridged), the outside is flood-filled from the grid border and everything else is the solid;
marching cubes (scikit-image, Lewiner) of the lightly smoothed solid gives the surface. Accuracy is about
one voxel, so it is the fallback when surgery on the mesh itself cannot close it.
"""

from __future__ import annotations

import numpy as np

from .._triangles import closest_on_triangles

SMOOTH_SIGMA_VOXELS = 0.6  # Gaussian blur of the 0/1 solid before marching cubes: no staircase, < 1 voxel shift
PAD_VOXELS = 3  # empty border so the flood fill reaches around everything
PROJECT_CANDIDATES = 8  # triangles (nearest centroids) tried per projected vertex


def surface_points(V: np.ndarray, F: np.ndarray, spacing: float) -> np.ndarray:
    """(P, 3) points on every triangle on a barycentric lattice no coarser than ``spacing`` (scene units)."""
    T = V[F]
    edge = np.linalg.norm(T - T[:, [1, 2, 0]], axis=2).max(1)
    steps = np.maximum(1, np.ceil(edge / spacing)).astype(np.int64)
    out = [T.reshape(-1, 3)]
    for n in np.unique(steps):
        if n == 1:
            continue
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        w = np.c_[i[keep], j[keep]] / n  # barycentric (u, v); w0 = 1 - u - v
        sel = T[steps == n]
        p = sel[:, None, 0] + w[None, :, :1] * (sel[:, None, 1] - sel[:, None, 0]) + w[None, :, 1:] * (sel[:, None, 2] - sel[:, None, 0])
        out.append(p.reshape(-1, 3))
    return np.concatenate(out)


def closest_points(V: np.ndarray, F: np.ndarray, P: np.ndarray) -> np.ndarray:
    """(P, 3) closest points on the mesh (V, F) to P, among the triangles with the nearest centroids."""
    from scipy.spatial import cKDTree

    T = V[F]
    k = min(PROJECT_CANDIDATES, len(F))
    _, cand = cKDTree(T.mean(1)).query(P, k=k, workers=2)
    cand = cand.reshape(len(P), k)
    Q = closest_on_triangles(P[:, None, :], T[cand, 0], T[cand, 1], T[cand, 2])
    best = np.argmin(((Q - P[:, None, :]) ** 2).sum(-1), axis=1)
    return Q[np.arange(len(P)), best]


def voxel_remesh(V: np.ndarray, F: np.ndarray, *, voxel: float, close_voxels: int = 1,
                 project: bool = True) -> tuple[np.ndarray, np.ndarray, dict]:
    """Closed two-manifold surface of the solid bounded by (V, F), at voxel size ``voxel`` (scene units).

    project: move each marching-cubes vertex to the closest point of the input surface (of the
    PROJECT_CANDIDATES triangles with the nearest centroids), which removes
    the outward offset of up to a voxel; the connectivity, hence closedness, is unchanged.
    Returns (V, F, info) with info: grid shape, voxel, solid_fraction (filled / occupied-by-surface
    voxels; ~1 means the outside leaked in and only a thickened shell was found)."""
    from scipy import ndimage
    from skimage.measure import marching_cubes

    V = np.asarray(V, np.float64)
    lo = V.min(0) - (PAD_VOXELS + close_voxels) * voxel
    shape = tuple(np.ceil((V.max(0) - lo) / voxel).astype(int) + PAD_VOXELS + close_voxels + 1)
    occ = np.zeros(shape, bool)
    samples = surface_points(V, F, voxel / 2)
    idx = np.floor((samples - lo) / voxel).astype(np.int64)
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    n_surface = int(occ.sum())
    ball = ndimage.generate_binary_structure(3, 1)
    shut = ndimage.binary_dilation(occ, ball, iterations=close_voxels) if close_voxels else occ
    lab, _ = ndimage.label(~shut, ball)
    outside = lab == lab[0, 0, 0]
    solid = ~outside
    if close_voxels:  # undo the dilation (closing is extensive: the surface voxels all stay solid)
        solid = ndimage.binary_erosion(solid, ball, iterations=close_voxels, border_value=0) | occ
    field = ndimage.gaussian_filter(solid.astype(np.float32), SMOOTH_SIGMA_VOXELS)
    verts, faces, _, _ = marching_cubes(field, level=0.5, spacing=(voxel,) * 3, allow_degenerate=False)
    verts = verts.astype(np.float64) + lo + 0.5 * voxel  # grid point i is the centre of voxel i
    if project:  # the voxel surface lies up to a voxel outside: move each vertex onto the input surface
        verts = closest_points(V, F, verts)
    info = {"grid": [int(s) for s in shape], "voxel": float(voxel), "solid_fraction": float(solid.sum() / max(n_surface, 1))}
    # marching cubes winds faces towards increasing field (inward here): flip to face outward
    return verts, np.asarray(faces, np.int64)[:, ::-1].copy(), info
