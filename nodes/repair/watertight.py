"""repair.watertight: a closed, two-manifold, outward-oriented surface, or an error naming the failed check.

``auto`` tries, in order, and returns the first result that passes every check of ``checks.py``
(manifold3d, trimesh, one fan per vertex):

1. pymeshlab surgery: merge duplicates, drop faces at non-manifold edges, split pinched vertices, close
   holes, orient coherently, then outward. Seconds on a 240k-face TSDF mesh.
2. the same, minus the connected components that still fail a check, when together they hold at most
   ``max_drop_area_fraction`` of the area (stray triangles and slivers of a TSDF mesh); the warning says
   how many components, faces and how much area were dropped.
3. voxel re-meshing (``voxel.py``) of the hole-closed surface: closed and two-manifold by construction,
   vertices projected back onto the input; voxels no finer than ``1/voxel_resolution`` of the bbox
   diagonal nor than the input's own triangles (about as many faces come out as went in).

``tetwild`` (explicit only: minutes on large meshes) returns the boundary of fTetWild's tetrahedralisation.
A result that fails any check is never returned: NodeError lists every attempt and what failed.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import NodeError, node, progress
from splatbridge.artifacts import Mesh

from .checks import _error_name, _manifold_or_status, edge_counts, manifold_status, non_manifold_vertices, watertight_problems  # noqa: F401
from .cleanup import _areas, _component_labels, _fix_non_manifold, orient_outward
from .meshset import arrays, compact, like, require_faces, to_meshset
from .voxel import voxel_remesh

OP = "repair.watertight"
# marching cubes of a voxel solid gives about this many triangles per voxel-face area of surface (measured
# 2.69 on the bridge demo's TSDF mesh at 384 voxels across): the voxel path sizes its voxels with it
MC_FACES_PER_VOXEL_AREA = 2.7


def is_closed(F: np.ndarray) -> bool:
    """Every edge shared by exactly two faces (trimesh's watertight)."""
    return bool(len(F)) and edge_counts(F) == (0, 0)


def _pymeshlab_path(mesh: Mesh, max_hole_edges: int) -> tuple[np.ndarray, np.ndarray]:
    ms = to_meshset(mesh)
    ms.meshing_remove_duplicate_vertices()
    ms.meshing_remove_duplicate_faces()
    ms.meshing_remove_null_faces()
    _fix_non_manifold(ms)
    ms.meshing_close_holes(maxholesize=int(max_hole_edges), selfintersection=False)
    _fix_non_manifold(ms)
    ms.meshing_re_orient_faces_coherently()
    V, F = arrays(ms)
    V, F = compact(V, F)
    return V, orient_outward(V, F) if len(F) else F


def bad_components(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(component label per face, bool per component: fails a check on its own).

    A component fails when one of its edges is not shared by exactly two faces, two of its faces share
    a directed edge (inconsistent winding), a vertex of it is pinched, or its volume is not positive."""
    lab = _component_labels(F, len(V))
    n_comp = int(lab.max()) + 1
    a, b = F.reshape(-1), F[:, [1, 2, 0]].reshape(-1)
    n = int(F.max()) + 1
    und, inv, cnt = np.unique(np.minimum(a, b) * n + np.maximum(a, b), return_inverse=True, return_counts=True)
    _, dinv, dcnt = np.unique(a * n + b, return_inverse=True, return_counts=True)
    face_bad = ((cnt[inv] != 2) | (dcnt[dinv] != 1)).reshape(-1, 3).any(1)
    bad = np.zeros(n_comp, bool)
    bad[lab[face_bad]] = True
    pinched = np.zeros(len(V), bool)
    pinched[non_manifold_vertices(F)] = True
    bad[lab[pinched[F].any(1)]] = True
    t = V[F]
    vol6 = np.bincount(lab, weights=np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])), minlength=n_comp)
    bad |= ~(vol6 > 0)
    return lab, bad



TETWILD_DEBUG_FILE = "__tracked_surface.stl"
TETWILD_TRIES = 3  # fTetWild calls before repair.watertight gives up (see the tetwild branch)


def tet_boundary(V: np.ndarray, F: np.ndarray, epsilon: float, edge_length_fac: float) -> tuple[np.ndarray, np.ndarray]:
    """Boundary triangles of fTetWild's tetrahedralisation of (V, F), oriented outward."""
    import pytetwild

    # only the boundary is kept, so tet shape quality matters little: a loose AMIPS stop (100, 20 passes)
    # is ~15x faster than fTetWild's default (10, 80). One thread: TBB spinning on a shared machine
    # made the default thread count ~6x slower, and one thread is deterministic.
    # fTetWild writes a debug copy of its tracked surface, "__tracked_surface.stl", into the current
    # directory; remove it unless it was there before (we never leave files in the user's folder)
    debug = Path.cwd() / TETWILD_DEBUG_FILE
    existed = debug.exists()
    try:
        TV, T = pytetwild.tetrahedralize(np.asarray(V, np.float64), np.asarray(F, np.int32), epsilon=float(epsilon),
                                         edge_length_fac=float(edge_length_fac), stop_energy=100.0, num_opt_iter=20,
                                         num_threads=1, quiet=True)
    finally:
        if not existed:
            debug.unlink(missing_ok=True)
    T = np.asarray(T, np.int64)
    if len(T) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    # the four faces of each tet, wound so their normal points away from the opposite vertex
    faces = np.concatenate([T[:, [1, 2, 3]], T[:, [0, 3, 2]], T[:, [0, 1, 3]], T[:, [0, 2, 1]]])
    key = np.sort(faces, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    bnd = faces[counts[inv.reshape(-1)] == 1]
    TV = np.asarray(TV, np.float64)
    BV, BF = compact(TV, bnd)
    return BV, orient_outward(BV, BF)


def _warn(message: str) -> None:
    warnings.warn(f"{OP}: {message}", UserWarning, stacklevel=3)


@node("repair.watertight", version="2", requires=("pymeshlab", "manifold3d", "pytetwild", "scikit-image"), resources={"pymeshlab": 1})
def watertight(
    mesh: Mesh,
    *,
    method: Literal["auto", "pymeshlab", "voxel", "tetwild"] = "auto",
    max_hole_edges: Annotated[int, Field(gt=2, description="pymeshlab surgery: close holes up to this many edges")] = 100_000,
    max_drop_area_fraction: Annotated[float, Field(ge=0, lt=1, description="auto/pymeshlab: components still failing a check may be dropped while together below this share of the area (0: never)")] = 0.01,
    voxel_resolution: Annotated[int, Field(ge=16, le=2048, description="voxel path: at most this many voxels across the bbox diagonal (fewer when the input's triangles are larger)")] = 384,
    tetwild_epsilon: Annotated[float, Field(gt=0, lt=0.1, description="fTetWild envelope, fraction of the bbox diagonal")] = 1e-3,
    tetwild_edge_length: Annotated[float, Field(gt=0, lt=1, description="fTetWild ideal edge length, fraction of the bbox diagonal")] = 0.02,
) -> Mesh:
    """Make a closed, two-manifold, outward-oriented mesh that manifold3d and trimesh both accept (auto:
    pymeshlab surgery, then minus small failing components, then voxel re-meshing). Raises NodeError
    naming each failed check when no path yields one; warns when it dropped components."""
    require_faces(mesh, OP)
    tried: list[str] = []
    closed = None  # pymeshlab's hole-closed surface, the voxel path's input when there is one

    def done(V, F, how):
        problems = watertight_problems(V, F)
        if not problems:
            return True
        tried.append(f"{how}: " + "; ".join(problems))
        return False

    if method in ("auto", "pymeshlab"):
        progress(1, 3, "pymeshlab surgery")
        V, F = _pymeshlab_path(mesh, max_hole_edges)
        closed = (V, F)
        if len(F) and done(V, F, "pymeshlab surgery"):
            return like(mesh, V, F, OP)
        if not len(F):
            tried.append("pymeshlab surgery: removed every face")
        elif max_drop_area_fraction > 0:
            lab, bad = bad_components(V, F)
            area = np.bincount(lab, weights=_areas(V, F), minlength=len(bad))
            share = float(area[bad].sum() / max(area.sum(), 1e-300))
            keep = ~bad[lab]
            if bad.any() and not bad.all() and share <= max_drop_area_fraction:
                V2, F2 = compact(V, F[keep])
                if done(V2, F2, f"pymeshlab surgery minus {int(bad.sum())} failing component(s)"):
                    _warn(f"dropped {int(bad.sum())} of {len(bad)} connected component(s) that stayed open or "
                          f"non-manifold after surgery: {int((~keep).sum())} of {len(F)} faces, {share:.3%} of the area")
                    return like(mesh, V2, F2, OP)
            elif bad.any():
                tried.append(f"pymeshlab surgery: {int(bad.sum())} of {len(bad)} component(s) fail, {share:.3%} of the "
                             f"area, more than max_drop_area_fraction {max_drop_area_fraction:g}")
    if method in ("auto", "voxel"):
        progress(2, 3, "voxel re-meshing")
        if closed is None:
            closed = _pymeshlab_path(mesh, max_hole_edges)
        src = closed if len(closed[1]) else (mesh.vertices, mesh.faces)
        diag = float(np.linalg.norm(np.ptp(src[0], axis=0)))
        # no finer than the input's own triangles: marching cubes then gives about as many faces as came in
        area = float(_areas(src[0], src[1]).sum())
        voxel = max(diag / voxel_resolution, np.sqrt(MC_FACES_PER_VOXEL_AREA * area / max(len(mesh.faces), 1)))
        V, F, info = voxel_remesh(src[0], src[1], voxel=voxel)
        if done(V, F, f"voxel re-meshing at {info['voxel']:.4g} {mesh.units}"):
            if info["solid_fraction"] < 1.5:
                _warn(f"voxel re-meshing found no enclosed volume (filled/surface voxels {info['solid_fraction']:.2f}): "
                      "holes wider than 2 voxels let the outside in; the result is a thickened shell of the surface")
            why = f"surgery could not close the mesh ({' | '.join(tried)})" if tried else "method voxel"
            _warn(f"{why}; re-meshed from voxels of {info['voxel']:.4g} {mesh.units}")
            return like(mesh, V, F, OP)
    if method == "tetwild":
        # fTetWild is not deterministic (its result changes from call to call, even on one thread), and about one
        # call in a few hundred leaves an edge where two inside tets meet only along that edge: the boundary is
        # then non-manifold there. Another call almost always gives a clean one.
        for attempt in range(1, TETWILD_TRIES + 1):
            progress(2, 3, "fTetWild" if attempt == 1 else f"fTetWild, try {attempt} of {TETWILD_TRIES}")
            V, F = tet_boundary(mesh.vertices, mesh.faces, tetwild_epsilon, tetwild_edge_length)
            if len(F) and done(V, F, f"fTetWild boundary (try {attempt})"):
                if attempt > 1:
                    _warn(f"fTetWild's boundary was not a closed 2-manifold on try 1; try {attempt} was")
                return like(mesh, V, F, OP)
            if not len(F):
                tried.append("fTetWild boundary: no tetrahedra")
                break
    raise NodeError(f"{OP}: could not make {mesh.summary()} watertight: " + " | ".join(tried))
