"""Marching tetrahedra: the level set of a field sampled at the vertices of a tetrahedral mesh.

Shared by extract.delaunay (a Delaunay tetrahedralisation of the Gaussians, crossing points refined by
binary search on the field) and extract.dmtet (a deformable regular grid, crossing points linear in the
SDF so they are differentiable in torch).

Convention: a vertex is *inside* where ``values < 0`` (an SDF; callers pass ``level - opacity`` for an
opacity field). One surface vertex per crossing edge, shared by every tet around that edge, so a tet mesh
that covers the inside (no inside vertex on its hull) gives a closed, manifold surface. Faces are
oriented outward: normal towards the outside vertices of their tet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]], np.int64)


def _case_tables() -> tuple[np.ndarray, np.ndarray]:
    """(16, 6) local edge ids of up to two triangles per inside-mask case, (16,) triangle counts.

    Case bit b is set when tet vertex b is inside. One inside (or one outside) vertex: a triangle on its
    three edges. Two inside: a quad on the four mixed edges, in cyclic order, split into two triangles.
    Orientation is fixed later from the geometry, so the tables need no winding.
    """
    edge_id = {tuple(e): i for i, e in enumerate(TET_EDGES.tolist())}
    eid = lambda a, b: edge_id[(min(a, b), max(a, b))]  # noqa: E731
    tri = np.full((16, 6), -1, np.int64)
    cnt = np.zeros(16, np.int64)
    for case in range(1, 15):
        ins = [v for v in range(4) if case >> v & 1]
        out = [v for v in range(4) if not case >> v & 1]
        if len(ins) in (1, 3):
            lone, others = (ins[0], out) if len(ins) == 1 else (out[0], ins)
            tri[case, :3] = [eid(lone, o) for o in others]
            cnt[case] = 1
        else:
            (a, b), (c, d) = ins, out
            quad = [eid(a, c), eid(a, d), eid(b, d), eid(b, c)]  # cyclic: a-c, a-d, b-d, b-c
            tri[case] = [quad[0], quad[1], quad[2], quad[0], quad[2], quad[3]]
            cnt[case] = 2
    return tri, cnt


TRI_TABLE, TRI_COUNT = _case_tables()


@dataclass
class Topology:
    """Discrete part of marching tets: which edges cross and which faces join them.

    edges : (E, 2) int64 tet-vertex ids of each crossing edge, first endpoint inside (values < 0)
    faces : (F, 3) int64 indices into ``edges`` (one surface vertex per crossing edge), not yet wound
    (``orient`` winds them once vertex positions are known)
    face_tet : (F,) int64 tet of each face
    """

    edges: np.ndarray
    faces: np.ndarray
    face_tet: np.ndarray


def topology(tets: np.ndarray, inside: np.ndarray) -> Topology:
    """Crossing edges and faces of the tets whose vertices are not all inside or all outside.

    tets : (T, 4) int64 vertex ids; inside : (P,) bool per vertex.
    """
    tets = np.asarray(tets, np.int64)
    occ = inside[tets]  # (T, 4)
    case = (occ * (1 << np.arange(4))).sum(1)
    active = np.flatnonzero(TRI_COUNT[case] > 0)
    if not len(active):
        z = np.zeros((0, 3), np.int64)
        return Topology(np.zeros((0, 2), np.int64), z, np.zeros(0, np.int64))
    t = tets[active]
    c = case[active]
    e = t[:, TET_EDGES]  # (A, 6, 2) global vertex ids per local edge
    e_sorted = np.sort(e, axis=2).reshape(-1, 2)
    crossing = inside[e_sorted[:, 0]] != inside[e_sorted[:, 1]]
    uniq, inv = np.unique(e_sorted[crossing], axis=0, return_inverse=True)
    local = np.full(len(e_sorted), -1, np.int64)
    local[crossing] = inv.reshape(-1)
    local = local.reshape(-1, 6)
    faces, ftet = [], []
    for k in (1, 2):
        sel = np.flatnonzero(TRI_COUNT[c] >= k)
        cols = TRI_TABLE[c[sel]][:, 3 * (k - 1):3 * k]
        faces.append(np.take_along_axis(local[sel], cols, 1))
        ftet.append(active[sel])
    F = np.concatenate(faces)
    # orient each crossing edge inside -> outside
    swap = ~inside[uniq[:, 0]]
    uniq[swap] = uniq[swap][:, ::-1]
    return Topology(uniq, F, np.concatenate(ftet))


def orient(V: np.ndarray, topo: Topology, points: np.ndarray, inside: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """(F, 3) faces wound so each normal points from the inside vertices of its tet to the outside ones."""
    F = topo.faces.copy()
    if not len(F):
        return F
    t = np.asarray(tets, np.int64)[topo.face_tet]
    occ = inside[t][..., None]
    P = points[t]
    c_in = (P * occ).sum(1) / np.maximum(occ.sum(1), 1)
    c_out = (P * ~occ).sum(1) / np.maximum((~occ).sum(1), 1)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    bad = (n * (c_out - c_in)).sum(1) < 0
    F[bad] = F[bad][:, ::-1]
    return F


def linear_crossings(points: np.ndarray, values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(E, 3) points where the linear interpolation of ``values`` along each edge is 0."""
    a, b = edges[:, 0], edges[:, 1]
    va, vb = values[a], values[b]
    t = va / (va - vb)
    return points[a] + t[:, None] * (points[b] - points[a])


def bisect_crossings(points: np.ndarray, values: np.ndarray, edges: np.ndarray, field, n_steps: int,
                     chunk: int = 1 << 18) -> np.ndarray:
    """(E, 3) crossing points refined by ``n_steps`` bisections of ``field`` along each edge.

    field : callable (M, 3) float64 -> (M,) float64 with the sign convention of ``values`` (< 0 inside).
    Starts from the bracket [inside end, outside end]; after k steps the point is within |edge| / 2^k of a
    sign change of the field (the linear guess is used inside the final bracket).
    """
    a, b = edges[:, 0], edges[:, 1]
    lo = points[a].astype(np.float64).copy()  # inside end
    hi = points[b].astype(np.float64).copy()
    vlo, vhi = values[a].astype(np.float64).copy(), values[b].astype(np.float64).copy()
    for _ in range(n_steps):
        mid = 0.5 * (lo + hi)
        vm = np.concatenate([field(mid[i:i + chunk]) for i in range(0, len(mid), chunk)]) if len(mid) else np.zeros(0)
        ins = vm < 0
        lo[ins], vlo[ins] = mid[ins], vm[ins]
        hi[~ins], vhi[~ins] = mid[~ins], vm[~ins]
    denom = vlo - vhi
    t = np.where(np.abs(denom) > 0, vlo / np.where(denom == 0, 1, denom), 0.5).clip(0, 1)
    return lo + t[:, None] * (hi - lo)


def marching_tets(points: np.ndarray, tets: np.ndarray, values: np.ndarray, *, field=None,
                  n_bisect: int = 0, orient_points: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Surface (V, F) of ``values < 0`` over a tet mesh; crossings linear, or bisected on ``field``.

    points : (P, 3) float; tets : (T, 4) int; values : (P,) float (< 0 inside). Returns (V, 3) float64,
    (F, 3) int64 oriented outward; one vertex per crossing edge. orient_points : (P, 3) positions of the
    same vertices in which every tet is valid (a deformed grid's rest positions), used only to wind the faces.
    """
    points = np.asarray(points, np.float64)
    values = np.asarray(values, np.float64)
    inside = values < 0
    topo = topology(tets, inside)
    if not len(topo.faces):
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    if field is not None and n_bisect > 0:
        V = bisect_crossings(points, values, topo.edges, field, n_bisect)
    else:
        V = linear_crossings(points, values, topo.edges)
    if orient_points is not None:
        op = np.asarray(orient_points, np.float64)
        return V, orient(linear_crossings(op, values, topo.edges), topo, op, inside, tets)
    return V, orient(V, topo, points, inside, tets)


def marching_tets_torch(points, tets: np.ndarray, sdf, orient_points: np.ndarray | None = None):
    """Differentiable marching tets: (V (E, 3) torch, F (F, 3) int64 numpy) from torch ``points`` (P, 3)
    and ``sdf`` (P,) (< 0 inside). The topology is discrete (from the signs); each vertex is the linear
    zero crossing ``(p_a s_b - p_b s_a) / (s_b - s_a)``, so gradients flow to points and sdf. Faces are
    wound on ``orient_points`` (rest positions, every tet valid) when given, else on ``points``."""
    import torch

    with torch.no_grad():
        inside = (sdf < 0).cpu().numpy()
    topo = topology(tets, inside)
    if not len(topo.faces):
        return points.new_zeros((0, 3)), np.zeros((0, 3), np.int64)
    ea = torch.from_numpy(topo.edges[:, 0])
    eb = torch.from_numpy(topo.edges[:, 1])
    sa, sb = sdf[ea][:, None], sdf[eb][:, None]
    V = (points[ea] * sb - points[eb] * sa) / (sb - sa)
    s64 = sdf.detach().cpu().numpy().astype(np.float64)
    ref = (np.asarray(orient_points, np.float64) if orient_points is not None
           else points.detach().cpu().numpy().astype(np.float64))
    F = orient(linear_crossings(ref, s64, topo.edges), topo, ref, inside, tets)
    return V, F


def regular_tet_grid(lo: np.ndarray, hi: np.ndarray, res: int) -> tuple[np.ndarray, np.ndarray, float]:
    """A conforming tet grid over the box: (P, 3) vertices, (T, 4) tets (6 per cube, Kuhn split along the
    main diagonal, so neighbouring cubes share faces), and the cell edge. ``res`` cells along the longest side."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    h = float((hi - lo).max() / res)
    n = np.maximum(np.ceil((hi - lo) / h).astype(np.int64), 1)
    nx, ny, nz = n + 1
    ii, jj, kk = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    P = lo + h * np.stack([ii, jj, kk], -1).reshape(-1, 3).astype(np.float64)
    vid = lambda i, j, k: (i * ny + j) * nz + k  # noqa: E731
    ci, cj, ck = (a.reshape(-1) for a in np.meshgrid(np.arange(n[0]), np.arange(n[1]), np.arange(n[2]), indexing="ij"))
    corner = np.stack([vid(ci + (c >> 2 & 1), cj + (c >> 1 & 1), ck + (c & 1)) for c in range(8)], 1)  # bit2 x, bit1 y, bit0 z
    # Kuhn: 6 tets 0 -> 7 along the diagonal, one per axis order
    kuhn = [(0, 4, 6, 7), (0, 4, 5, 7), (0, 2, 6, 7), (0, 2, 3, 7), (0, 1, 5, 7), (0, 1, 3, 7)]
    T = np.concatenate([corner[:, list(k)] for k in kuhn])
    return P, T, h
