"""Closest points on triangles (numpy): the one exact point-to-triangle query of the nodes, used by the
voxel re-mesher's projection (repair) and by the distance colouring (report). Numpy only, so neither group
pulls in the other's native libraries."""

from __future__ import annotations

import numpy as np

DEN_FLOOR = 1e-300  # degenerate (zero-area) triangle: the Voronoi regions below always pick an edge or vertex


def closest_on_triangles(P: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """(..., 3) closest point to each P (..., 3) on the triangle (A, B, C) (..., 3), broadcasting
    (Ericson, Real-Time Collision Detection 5.1.5)."""
    ab, ac, ap = B - A, C - A, P - A
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = P - B
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = P - C
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    den = va + vb + vc
    den = np.where(np.abs(den) > DEN_FLOOR, den, DEN_FLOOR)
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
