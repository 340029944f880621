"""extract.ball_pivoting: pymeshlab ball pivoting over Gaussian centres with shortest-axis normals."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from splatbridge import NodeError, node
from splatbridge.artifacts import Gaussians, Mesh

from .views import check_gaussians, mesh_from, opacities, shortest_axes


@node("extract.ball_pivoting", version="1", requires=("pymeshlab",), resources={"pymeshlab": 1})
def ball_pivoting(
    gaussians: Gaussians,
    *,
    radius: Annotated[float | None, Field(gt=0, description="ball radius, scene units; None = 2 x median nearest-centre distance")] = None,
    min_opacity: Annotated[float, Field(ge=0, le=1, description="prune Gaussians below this opacity")] = 0.5,
    clustering: Annotated[float, Field(gt=0, le=100, description="MeshLab: % of radius within which points merge")] = 20.0,
    crease_deg: Annotated[float, Field(gt=0, le=180, description="MeshLab: max angle between pivoted faces")] = 90.0,
) -> Mesh:
    """Ball pivoting (Bernardini 1999, pymeshlab) on the centres of the opaque Gaussians: interpolates the
    points, so it keeps their noise and leaves holes where they are sparse; a baseline for comparison."""
    import pymeshlab
    from scipy.spatial import cKDTree

    op = "extract.ball_pivoting"
    check_gaussians(gaussians, None, op)
    keep = opacities(gaussians) >= min_opacity
    if keep.sum() < 3:
        raise NodeError(f"{op}: {int(keep.sum())} Gaussians have opacity >= {min_opacity}; need at least 3")
    P = gaussians.means[keep].astype(np.float64)
    n, _ = shortest_axes(gaussians)
    if radius is None:
        d, _ = cKDTree(P).query(P, k=2, workers=2)
        radius = float(2.0 * np.median(d[:, 1]))
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=P, v_normals_matrix=n[keep]))
    ms.generate_surface_reconstruction_ball_pivoting(ballradius=pymeshlab.PureValue(radius), clustering=clustering,
                                                     creasethr=crease_deg)
    m = ms.current_mesh()
    V, F = np.asarray(m.vertex_matrix(), np.float64), np.asarray(m.face_matrix(), np.int64)
    if len(F):
        used = np.unique(F)
        remap = np.full(len(V), -1, np.int64)
        remap[used] = np.arange(len(used))
        V, F = V[used], remap[F]
    return mesh_from(V, F, gaussians, op, f"no ball of radius {radius:.4g} rests on three centres; raise radius")
