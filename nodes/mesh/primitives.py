"""`mesh.primitive`: analytic shapes (sphere, box, cylinder, torus, capsule) tessellated by trimesh,
labelled with their exact surface type and parameters so they serve as ground truth like CAD parts."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import node
from splatbridge.artifacts import Mesh

Positive = Annotated[float, Field(gt=0)]


def _classify_cylinder(mesh, radius: float, height: float):
    """Cylinder faces: 0 = side (cylinder), 1 = bottom plane, 2 = top plane, by face normal."""
    nz = mesh.face_normals[:, 2]
    ids = np.zeros(len(mesh.faces), np.int32)
    ids[nz < -0.99] = 1
    ids[nz > 0.99] = 2
    faces = [
        {"type": "cylinder", "part": 0, "params": {"origin": [0, 0, -height / 2], "axis": [0, 0, 1], "radius": radius},
         "area": 2 * np.pi * radius * height},
        {"type": "plane", "part": 0, "params": {"origin": [0, 0, -height / 2], "normal": [0, 0, -1]}, "area": np.pi * radius**2},
        {"type": "plane", "part": 0, "params": {"origin": [0, 0, height / 2], "normal": [0, 0, 1]}, "area": np.pi * radius**2},
    ]
    return ids, faces


@node("mesh.primitive", version="1", requires=("trimesh",))
def primitive(
    *,
    shape: Literal["sphere", "box", "cylinder", "torus", "capsule"] = "sphere",
    size: Annotated[float, Field(gt=0, description="radius (sphere, cylinder, capsule, torus major) or edge (box), mm")] = 20.0,
    height: Annotated[float, Field(gt=0, description="cylinder/capsule height or box z extent as a factor of size")] = 1.0,
    minor: Annotated[float, Field(gt=0, lt=1, description="torus minor radius as a fraction of size")] = 0.3,
    detail: Annotated[int, Field(ge=8, le=512, description="segments around / subdivision level")] = 64,
    color: list[float] = [0.8, 0.45, 0.2],
) -> Mesh:
    """An analytic shape centred at the origin (Z-up, mm), with exact surface type labels per face."""
    import trimesh

    r = size
    if shape == "sphere":
        subdiv = int(np.clip(np.log2(detail / 8) + 2, 2, 6))
        m = trimesh.creation.icosphere(subdivisions=subdiv, radius=r)
        ids = np.zeros(len(m.faces), np.int32)
        faces = [{"type": "sphere", "part": 0, "params": {"center": [0, 0, 0], "radius": r}, "area": 4 * np.pi * r**2}]
    elif shape == "box":
        ext = np.array([r, r, r * height])
        m = trimesh.creation.box(extents=ext)
        n = m.face_normals
        axis = np.abs(n).argmax(1)
        sign = (n[np.arange(len(n)), axis] > 0).astype(int)
        ids = (axis * 2 + sign).astype(np.int32)
        faces = []
        for a in range(3):
            for s in (0, 1):
                nrm = [0.0, 0.0, 0.0]
                nrm[a] = 1.0 if s else -1.0
                o = [0.0, 0.0, 0.0]
                o[a] = ext[a] / 2 * (1 if s else -1)
                others = [ext[i] for i in range(3) if i != a]
                faces.append({"type": "plane", "part": 0, "params": {"origin": o, "normal": nrm},
                              "area": float(others[0] * others[1])})
    elif shape == "cylinder":
        h = r * 2 * height
        m = trimesh.creation.cylinder(radius=r, height=h, sections=detail)
        ids, faces = _classify_cylinder(m, r, h)
    elif shape == "torus":
        rm = r * minor
        m = trimesh.creation.torus(major_radius=r, minor_radius=rm, major_sections=detail, minor_sections=max(8, detail // 2))
        ids = np.zeros(len(m.faces), np.int32)
        faces = [{"type": "torus", "part": 0, "params": {"center": [0, 0, 0], "axis": [0, 0, 1], "major_radius": r,
                                                          "minor_radius": rm}, "area": 4 * np.pi**2 * r * rm}]
    else:  # capsule: cylinder side + two spherical caps
        h = r * 2 * height
        m = trimesh.creation.capsule(height=h, radius=r, count=[detail, detail])
        z = m.triangles_center[:, 2]
        ids = np.where(z > h / 2, 2, np.where(z < -h / 2, 1, 0)).astype(np.int32)
        faces = [
            {"type": "cylinder", "part": 0, "params": {"origin": [0, 0, -h / 2], "axis": [0, 0, 1], "radius": r},
             "area": 2 * np.pi * r * h},
            {"type": "sphere", "part": 0, "params": {"center": [0, 0, -h / 2], "radius": r}, "area": 2 * np.pi * r**2},
            {"type": "sphere", "part": 0, "params": {"center": [0, 0, h / 2], "radius": r}, "area": 2 * np.pi * r**2},
        ]
    rgb = np.clip(np.asarray(color, float), 0, 1)
    vc = np.tile(np.r_[np.round(rgb * 255), 255].astype(np.uint8), (len(m.vertices), 1))
    return Mesh(m.vertices, m.faces, m.vertex_normals, vc, np.zeros(len(m.faces)), ids, [shape], [rgb.tolist()],
                faces, "mm", "z_up")
