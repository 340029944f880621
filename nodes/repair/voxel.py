"""Voxel re-meshing: the boundary of a mesh's filled voxel solid, closed and two-manifold by construction.

The surface is sampled densely into a voxel grid, closed morphologically (gaps up to ``2 * close_voxels``
voxels are bridged), the outside is flood-filled from the grid border and everything else is the solid;
marching cubes (scikit-image, Lewiner) of the lightly smoothed solid gives the surface. Accuracy is about
one voxel, so it is the fallback when surgery on the mesh itself cannot close it.
"""

from __future__ import annotations

import numpy as np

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


def _closest_on_triangles(P: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Closest point to each P (..., 3) on triangle (A, B, C) (..., 3) (Ericson, Real-Time Collision Detection 5.1.5)."""
    ab, ac, ap = B - A, C - A, P - A
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = P - B
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = P - C
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    den = va + vb + vc
    den = np.where(np.abs(den) > 1e-300, den, 1e-300)
    v, w = vb / den, vc / den
    out = A + ab * v[..., None] + ac * w[..., None]  # interior
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    regions = [  # later entries win: edges, then vertices (Voronoi regions of the triangle)
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), A + ab * np.nan_to_num(t_ab)[..., None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), A + ac * np.nan_to_num(t_ac)[..., None]),
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), B + (C - B) * np.nan_to_num(t_bc)[..., None]),
        ((d1 <= 0) & (d2 <= 0), A), ((d3 >= 0) & (d4 <= d3), B), ((d6 >= 0) & (d5 <= d6), C),
    ]
    for mask, q in regions:
        out = np.where(mask[..., None], q, out)
    return out


def closest_points(V: np.ndarray, F: np.ndarray, P: np.ndarray) -> np.ndarray:
    """(P, 3) closest points on the mesh (V, F) to P, among the triangles with the nearest centroids."""
    from scipy.spatial import cKDTree

    T = V[F]
    k = min(PROJECT_CANDIDATES, len(F))
    _, cand = cKDTree(T.mean(1)).query(P, k=k, workers=2)
    cand = cand.reshape(len(P), k)
    Q = _closest_on_triangles(P[:, None, :], T[cand, 0], T[cand, 1], T[cand, 2])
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
