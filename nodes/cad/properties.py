"""Exact CAD properties (OCP mass properties) next to the tessellated mesh's, per part and assembly.

The exact values are the ground truth other areas test against; the mesh values show what the
tessellation tolerance costs (relative errors are reported, not hidden).
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from splatbridge import InputError, node
from splatbridge.artifacts import CadModel, Mesh, Metrics

from .tessellate import DEFAULT_ANGULAR_TOLERANCE, DEFAULT_TOLERANCE_MM, tessellate


def shape_properties(shape) -> dict:
    """Exact area (mm²), volume (mm³), centre of mass and tight bbox of one build123d/TopoDS shape."""
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    s = getattr(shape, "wrapped", shape)
    vp, sp = GProp_GProps(), GProp_GProps()
    BRepGProp.VolumeProperties_s(s, vp)
    BRepGProp.SurfaceProperties_s(s, sp)
    box = Bnd_Box()
    BRepBndLib.AddOptimal_s(s, box, False, False)
    p0, p1 = box.CornerMin(), box.CornerMax()
    xmin, ymin, zmin, xmax, ymax, zmax = p0.X(), p0.Y(), p0.Z(), p1.X(), p1.Y(), p1.Z()
    c = vp.CentreOfMass()
    return {"area": sp.Mass(), "volume": vp.Mass(), "center": [c.X(), c.Y(), c.Z()],
            "bbox_min": [xmin, ymin, zmin], "bbox_max": [xmax, ymax, zmax]}


def mesh_part_properties(mesh: Mesh, part: int) -> dict:
    """Area, signed volume (divergence theorem; exact for a closed mesh), bbox, watertightness of a part."""
    F = mesh.faces[mesh.face_part == part]
    if not len(F):
        return {"area": 0.0, "volume": 0.0, "bbox_min": [np.nan] * 3, "bbox_max": [np.nan] * 3, "watertight": False}
    a, b, c = (mesh.vertices[F[:, k]] for k in range(3))
    cr = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cr, axis=1).sum()
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
    import trimesh

    used = mesh.vertices[np.unique(F)]
    return {"area": float(area), "volume": float(vol), "bbox_min": used.min(0).tolist(), "bbox_max": used.max(0).tolist(),
            "watertight": bool(trimesh.Trimesh(mesh.vertices, F, process=False).is_watertight)}


def properties(model: CadModel, mesh: Mesh | None = None, tolerance: float = DEFAULT_TOLERANCE_MM,
               angular_tolerance: float = DEFAULT_ANGULAR_TOLERANCE) -> Metrics:
    """Per-part and assembly area/volume/bbox, exact (OCP) and from the mesh (tessellated if not given)."""
    if mesh is None:
        mesh = tessellate(model, tolerance=tolerance, angular_tolerance=angular_tolerance)
    if list(mesh.part_names) != list(model.labels):
        raise InputError(f"cad.properties: mesh parts {mesh.part_names} do not match CAD parts {model.labels}")
    values, rows = {}, []
    tot = {"area_cad": 0.0, "volume_cad": 0.0, "area_mesh": 0.0, "volume_mesh": 0.0}
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for i, (part, label) in enumerate(zip(model.parts, model.labels)):
        ex, me = shape_properties(part), mesh_part_properties(mesh, i)
        row = {"part": i, "label": label, "area_cad": ex["area"], "volume_cad": ex["volume"],
               "area_mesh": me["area"], "volume_mesh": me["volume"],
               "area_rel_err": me["area"] / ex["area"] - 1 if ex["area"] else float("nan"),
               "volume_rel_err": me["volume"] / ex["volume"] - 1 if ex["volume"] else float("nan"),
               "watertight": me["watertight"],
               **{f"bbox_{k}_cad": v for k, v in zip(("xmin", "ymin", "zmin"), ex["bbox_min"])},
               **{f"bbox_{k}_cad": v for k, v in zip(("xmax", "ymax", "zmax"), ex["bbox_max"])},
               **{f"bbox_{k}_mesh": v for k, v in zip(("xmin", "ymin", "zmin"), me["bbox_min"])},
               **{f"bbox_{k}_mesh": v for k, v in zip(("xmax", "ymax", "zmax"), me["bbox_max"])}}
        rows.append(row)
        for k, v in row.items():
            if k not in ("part", "label"):
                values[f"part{i}.{k}"] = v
        for k in tot:
            tot[k] += row[k]
        lo, hi = np.minimum(lo, ex["bbox_min"]), np.maximum(hi, ex["bbox_max"])
    values.update({f"assembly.{k}": v for k, v in tot.items()})
    values["assembly.area_rel_err"] = tot["area_mesh"] / tot["area_cad"] - 1
    values["assembly.volume_rel_err"] = tot["volume_mesh"] / tot["volume_cad"] - 1
    values["assembly.watertight_parts"] = sum(r["watertight"] for r in rows)
    values["assembly.n_parts"] = len(rows)
    values["assembly.n_triangles"] = len(mesh.faces)
    for k, a, b in zip("xyz", lo, hi):
        values[f"assembly.bbox_{k}min"], values[f"assembly.bbox_{k}max"] = float(a), float(b)
    return Metrics(values, provenance={"op": "cad.properties", "model": model.name, "units": "mm"},
                   tables={"parts": rows})


@node("cad.properties", version="1")
def properties_node(
    cad: CadModel,
    mesh: Mesh | None = None,
    *,
    tolerance: Annotated[float, Field(gt=0, description="linear deflection (mm) when no mesh is given")] = DEFAULT_TOLERANCE_MM,
    angular_tolerance: Annotated[float, Field(gt=0, description="angular deflection (rad) when no mesh is given")] = DEFAULT_ANGULAR_TOLERANCE,
) -> Metrics:
    """Area (mm²), volume (mm³) and bbox per part and for the assembly, exact from OCP and from the
    tessellated mesh, with relative errors and watertightness. Keys: ``part{i}.area_cad``, ...,
    ``assembly.volume_rel_err``; table ``parts`` has one row per part with its label."""
    return properties(cad, mesh, tolerance=tolerance, angular_tolerance=angular_tolerance)
