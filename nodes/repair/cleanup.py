"""Topological clean-up ops: small components, non-manifold edges/vertices, holes, orientation."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from splatbridge import node
from splatbridge.artifacts import Mesh

from .meshset import arrays, like, require_faces, to_meshset

MAX_NON_MANIFOLD_PASSES = 5  # removing faces at a non-manifold edge can expose another one


def _component_labels(F: np.ndarray, n_vertices: int) -> np.ndarray:
    from scipy.sparse import bmat, coo_matrix
    from scipy.sparse.csgraph import connected_components

    nF = len(F)
    A = coo_matrix((np.ones(3 * nF, np.int8), (np.repeat(np.arange(nF), 3), F.reshape(-1))),
                   shape=(nF, n_vertices)).tocsr()
    _, lab = connected_components(bmat([[None, A], [A.T, None]], format="csr"), directed=False)
    return lab[:nF]


def _areas(V, F):
    t = V[F]
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


@node("repair.remove_small_components", version="1")
def remove_small_components(
    mesh: Mesh,
    *,
    min_area_fraction: Annotated[float, Field(ge=0, lt=1, description="drop components with less than this fraction of the total area")] = 0.01,
) -> Mesh:
    """Remove connected components (faces sharing a vertex) whose area is below a fraction of the total."""
    op = "repair.remove_small_components"
    require_faces(mesh, op)
    V, F = mesh.vertices, mesh.faces
    lab = _component_labels(F, len(V))
    area = np.bincount(lab, weights=_areas(V, F))
    keep = area >= min_area_fraction * area.sum()
    return like(mesh, V, F[keep[lab]], op)


def _fix_non_manifold(ms) -> None:
    for _ in range(MAX_NON_MANIFOLD_PASSES):
        t = ms.get_topological_measures()
        if t["non_two_manifold_edges"] == 0 and t["non_two_manifold_vertices"] == 0:
            return
        ms.meshing_repair_non_manifold_edges(method="Remove Faces")
        ms.meshing_repair_non_manifold_vertices(vertdispratio=0)
        ms.meshing_remove_unreferenced_vertices()


@node("repair.remove_non_manifold", version="1", requires=("pymeshlab",), resources={"pymeshlab": 1})
def remove_non_manifold(mesh: Mesh) -> Mesh:
    """Merge duplicate vertices/faces, drop faces at non-manifold edges and split non-manifold vertices
    (pymeshlab), repeated until the mesh is two-manifold."""
    op = "repair.remove_non_manifold"
    require_faces(mesh, op)
    ms = to_meshset(mesh)
    ms.meshing_remove_duplicate_vertices()
    ms.meshing_remove_duplicate_faces()
    ms.meshing_remove_null_faces()
    _fix_non_manifold(ms)
    return like(mesh, *arrays(ms), op)


@node("repair.close_holes", version="1", requires=("pymeshlab",), resources={"pymeshlab": 1})
def close_holes(
    mesh: Mesh,
    *,
    max_hole_edges: Annotated[int, Field(gt=2, description="close boundary loops with at most this many edges")] = 1000,
    refine: bool = False,
) -> Mesh:
    """Close boundary loops up to ``max_hole_edges`` edges (pymeshlab; needs a two-manifold input: run
    repair.remove_non_manifold first)."""
    op = "repair.close_holes"
    require_faces(mesh, op)
    ms = to_meshset(mesh)
    t = ms.get_topological_measures()
    if not t["is_mesh_two_manifold"]:
        from splatbridge import InputError

        raise InputError(f"{op}: the mesh has {t['non_two_manifold_edges']} non-manifold edges and "
                         f"{t['non_two_manifold_vertices']} non-manifold vertices; run repair.remove_non_manifold first")
    ms.meshing_close_holes(maxholesize=int(max_hole_edges), selfintersection=False, refinehole=bool(refine))
    return like(mesh, *arrays(ms), op)


def orient_outward(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Flip components whose signed volume is negative (closed components then face outward)."""
    lab = _component_labels(F, len(V))
    t = V[F]
    vol6 = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2]))
    flip = np.bincount(lab, weights=vol6) < 0
    F = F.copy()
    F[flip[lab]] = F[flip[lab]][:, ::-1]
    return F


@node("repair.reorient", version="1", requires=("pymeshlab",), resources={"pymeshlab": 1})
def reorient(mesh: Mesh) -> Mesh:
    """Make face winding coherent within each component (pymeshlab), then outward (positive signed volume)."""
    op = "repair.reorient"
    require_faces(mesh, op)
    ms = to_meshset(mesh)
    ms.meshing_re_orient_faces_coherently()
    V, F = arrays(ms)
    return like(mesh, V, orient_outward(V, F), op)
