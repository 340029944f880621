"""Closed-surface checks: manifold3d's verdict (3.x status or 4.x ManifoldError), trimesh's, and our own.

A mesh is watertight here when every one of these holds, each named in ``watertight_problems``:
manifold3d builds a Manifold from it (status NoError, not empty); trimesh (``process=False``, so by vertex
index) finds every edge shared by exactly two faces, consistent winding and a positive volume; and every
vertex is surrounded by one fan of faces (no pinch points: pymeshlab's two-manifold vertices).
"""

from __future__ import annotations

import numpy as np

# ------------------------------------------------------------------------------------------ manifold3d
# manifold3d 3.x returns a Manifold whose status() names the problem; 4.x raises ManifoldError (the status
# as ``code``) from the constructor, or from the first call that evaluates a lazy result. Every use in
# splatbridge goes through _manifold_or_status, which answers (Manifold or None, status name) on both.


def _error_name(code) -> str:
    """'NotManifold' from manifold3d.Error.NotManifold (its str's tail on builds without ``.name``)."""
    name = getattr(code, "name", None)
    return str(name) if name else str(code).split(".")[-1]


def _manifold_or_status(V: np.ndarray, F: np.ndarray):
    """(manifold3d.Manifold, "NoError") or (None, error name) for (V, F), on manifold3d 3.x and 4.x.

    V : (V, 3) float, F : (F, 3) int. Only manifold3d's own error (4.x) becomes a status; anything
    else propagates (a bug, not a verdict on the mesh)."""
    import manifold3d as m3

    raising = getattr(m3, "ManifoldError", None)  # 4.x; absent in 3.x
    try:
        mesh = m3.Mesh(vert_properties=np.ascontiguousarray(V, np.float32), tri_verts=np.ascontiguousarray(F, np.uint32))
        solid = m3.Manifold(mesh)
        name = _error_name(solid.status())  # 3.x: the verdict; 4.x: NoError (else it has raised)
        if name == "NoError" and solid.is_empty():
            return None, "Empty"
    except Exception as exc:
        if raising is None or not isinstance(exc, raising):
            raise
        code = getattr(exc, "code", None)
        return None, _error_name(code) if code is not None else (str(exc) or type(exc).__name__)
    return (solid, name) if name == "NoError" else (None, name)


def manifold_status(V: np.ndarray, F: np.ndarray) -> str:
    """'NoError' when manifold3d accepts (V, F) as a closed oriented 2-manifold, else its error name
    ('NotManifold', 'VertexOutOfBounds', 'Empty', ...): the same answer on manifold3d 3.x and 4.x."""
    if len(F) == 0:
        return "Empty"
    return _manifold_or_status(V, F)[1]


# ------------------------------------------------------------------------------------------ topology


def edge_counts(F: np.ndarray) -> tuple[int, int]:
    """(boundary edges: one face, non-manifold edges: more than two faces), by vertex index."""
    F = np.asarray(F, np.int64)
    if len(F) == 0:
        return 0, 0
    a, b = F.reshape(-1), F[:, [1, 2, 0]].reshape(-1)
    _, counts = np.unique(np.minimum(a, b) * (int(F.max()) + 1) + np.maximum(a, b), return_counts=True)
    return int((counts == 1).sum()), int((counts > 2).sum())


def non_manifold_vertices(F: np.ndarray) -> np.ndarray:
    """Indices of vertices whose faces form more than one fan (pinch points), for an edge-manifold mesh.

    Corners (face, vertex) are joined across each edge to the corner of the same vertex in the face on
    the other side; a vertex with more than one group of corners is not two-manifold."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    F = np.asarray(F, np.int64)
    nF = len(F)
    if nF == 0:
        return np.zeros(0, np.int64)
    n = int(F.max()) + 1
    a, b = F.reshape(-1), F[:, [1, 2, 0]].reshape(-1)  # half-edge c: a[c] -> b[c], corner c is at a[c]
    key = a * n + b
    order = np.argsort(key)
    twin_key = b * n + a
    pos = np.clip(np.searchsorted(key[order], twin_key), 0, len(key) - 1)
    twin = order[pos]
    has = key[twin] == twin_key
    c = np.nonzero(has)[0]
    # the twin (b -> a) lies in face g; the corner of a in g is the next corner after the twin's start
    g, k = twin[c] // 3, twin[c] % 3
    other = g * 3 + (k + 1) % 3
    A = coo_matrix((np.ones(len(c), np.int8), (c, other)), shape=(3 * nF, 3 * nF))
    _, lab = connected_components(A, directed=False)
    pairs = np.unique(a * (int(lab.max()) + 1) + lab)  # one entry per (vertex, fan)
    verts, fans = np.unique(pairs // (int(lab.max()) + 1), return_counts=True)
    return verts[fans > 1]


def watertight_problems(V: np.ndarray, F: np.ndarray) -> list[str]:
    """Every failed check of a closed, oriented, two-manifold surface, each naming its checker; [] if none."""
    import trimesh

    V, F = np.asarray(V, np.float64), np.asarray(F, np.int64)
    if len(F) == 0:
        return ["the mesh has no faces"]
    problems = []
    st = manifold_status(V, F)
    if st != "NoError":
        problems.append(f"manifold3d rejects it (status {st})")
    tm = trimesh.Trimesh(V, F, process=False)
    if not tm.is_watertight:
        nb, nm = edge_counts(F)
        problems.append(f"trimesh: not watertight ({nb} boundary edge(s), {nm} edge(s) shared by more than 2 faces)")
    if not tm.is_winding_consistent:
        problems.append("trimesh: winding is not consistent (neighbouring faces disagree on orientation)")
    elif tm.is_watertight and not tm.volume > 0:
        problems.append(f"trimesh: volume {tm.volume:.6g} is not positive (the surface faces inward)")
    nmv = len(non_manifold_vertices(F)) if tm.is_winding_consistent else 0  # fans need consistent winding
    if nmv:
        problems.append(f"{nmv} non-manifold vertex(es) (faces around them form more than one fan)")
    return problems
