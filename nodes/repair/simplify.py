"""repair.simplify: quadric edge-collapse decimation (Garland-Heckbert, pymeshlab) to a face budget."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from splatbridge import node
from splatbridge.artifacts import Mesh

from .meshset import arrays, like, require_faces, to_meshset


@node("repair.simplify", version="1", requires=("pymeshlab",), resources={"pymeshlab": 1})
def simplify(
    mesh: Mesh,
    *,
    target_faces: Annotated[int, Field(ge=4, description="face count to reach")] = 50_000,
    preserve_boundary: bool = True,
    preserve_topology: bool = True,
    quality_threshold: Annotated[float, Field(ge=0, le=1, description="penalise collapses making triangles worse than this")] = 0.3,
) -> Mesh:
    """Quadric decimation to ``target_faces`` (a mesh already below it is returned unchanged, as a copy)."""
    op = "repair.simplify"
    require_faces(mesh, op)
    if len(mesh.faces) <= target_faces:
        return like(mesh, mesh.vertices, mesh.faces, op)
    ms = to_meshset(mesh)
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(target_faces), preserveboundary=preserve_boundary,
                                                preservetopology=preserve_topology, qualitythr=quality_threshold,
                                                optimalplacement=True, planarquadric=True, autoclean=True)
    return like(mesh, *arrays(ms), op)
