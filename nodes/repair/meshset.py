"""Round trips between Mesh and pymeshlab, and carrying per-face provenance across a repair.

Repairs change the triangles, so per-face part and CAD face ids are re-attached from the input: each
output face takes the ids of the input face nearest to its centroid.
"""

from __future__ import annotations


import numpy as np

from splatbridge import InputError, NodeError
from splatbridge.artifacts import Mesh


def to_meshset(mesh: Mesh):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.asarray(mesh.vertices, np.float64),
                               face_matrix=np.asarray(mesh.faces, np.int32)))
    return ms


def arrays(ms) -> tuple[np.ndarray, np.ndarray]:
    m = ms.current_mesh()
    V = np.asarray(m.vertex_matrix(), np.float64)
    F = np.asarray(m.face_matrix(), np.int64).reshape(-1, 3)
    return V, F


def compact(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop unreferenced vertices."""
    if len(F) == 0:
        return np.zeros((0, 3)), F
    used = np.unique(F)
    remap = np.full(len(V), -1, np.int64)
    remap[used] = np.arange(len(used))
    return V[used], remap[F]


def like(source: Mesh, V: np.ndarray, F: np.ndarray, op: str) -> Mesh:
    """A Mesh with source's metadata; face_part / face_cad_id from the nearest source face centroid."""
    from scipy.spatial import cKDTree

    if len(F) == 0:
        raise NodeError(f"{op}: the repair removed every face of {source.summary()}")
    V, F = compact(V, F)
    if len(source.faces):
        _, idx = cKDTree(source.vertices[source.faces].mean(1)).query(V[F].mean(1), workers=2)
        part, cad = source.face_part[idx], source.face_cad_id[idx]
    else:
        part, cad = None, None
    return Mesh(V, F, face_part=part, face_cad_id=cad, part_names=list(source.part_names),
                part_colors=source.part_colors, cad_faces=list(source.cad_faces), units=source.units,
                frame=source.frame)


def require_faces(mesh: Mesh, op: str) -> None:
    if len(mesh.faces) == 0:
        raise InputError(f"{op}: the input mesh has no faces")
