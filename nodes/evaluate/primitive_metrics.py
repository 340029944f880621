"""Primitive-fit metrics against CAD ground truth: face types, parameters, segmentation, rebuilt B-rep distance."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import InputError, node
from splatbridge.artifacts import BRep, Mesh, Metrics, Primitives, SurfaceSamples

# a face / primitive counts as split over another region when that region holds this share of it
SEGMENT_SHARE = 0.2
RADIUS_KEYS = {"cylinder": ("radius", "radius"), "sphere": ("radius", "radius"), "torus": ("minor_radius", "minor_radius")}


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / max(np.linalg.norm(v), 1e-300)


def _axis_angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(abs(_unit(a) @ _unit(b)), 0, 1))))


def point_labels(primitives: Primitives, n: int) -> np.ndarray:
    """(n,) int primitive index per sample, -1 where no primitive claims it."""
    lab = np.full(n, -1, np.int64)
    for k, it in enumerate(primitives.items):
        idx = np.asarray(it["inliers"], np.int64)
        if len(idx) and (idx.min() < 0 or idx.max() >= n):
            raise InputError(f"evaluate.primitives: primitive {k} has inlier indices outside [0, {n}): "
                             "the Primitives were fitted on other samples")
        lab[idx] = k
    return lab


def param_errors(pred: dict, gt: dict) -> dict:
    """{radius_err_pct, axis_err_deg, ...} between one fitted primitive and one CAD face of the same type."""
    t, p, g = pred["type"], pred["params"], gt["params"]
    out = {}
    if t == "plane" and "normal" in p and "normal" in g:
        out["axis_err_deg"] = _axis_angle_deg(p["normal"], g["normal"])
    if t in ("cylinder", "cone", "torus") and "axis" in p and "axis" in g:
        out["axis_err_deg"] = _axis_angle_deg(p["axis"], g["axis"])
    if t in RADIUS_KEYS and RADIUS_KEYS[t][0] in p and RADIUS_KEYS[t][1] in g:
        pk, gk = RADIUS_KEYS[t]
        out["radius_err_pct"] = 100 * abs(p[pk] - g[gk]) / g[gk]
    if t == "torus" and "major_radius" in p and "major_radius" in g:
        out["major_radius_err_pct"] = 100 * abs(p["major_radius"] - g["major_radius"]) / g["major_radius"]
    if t == "cone" and "half_angle" in p and "semi_angle" in g:
        out["angle_err_deg"] = float(np.degrees(abs(p["half_angle"] - g["semi_angle"])))
    return out


@node("evaluate.primitives", version="1")
def primitives(primitives: Primitives, samples: SurfaceSamples, reference: Mesh, *,
               share: Annotated[float, Field(gt=0, lt=1, description="share of a region that counts as split off")] = SEGMENT_SHARE,
               assign: Annotated[Literal["auto", "face_id", "nearest"], Field(
                   description="how samples map to reference faces: their face_id (samples of the reference itself), "
                               "the nearest reference face (samples of another surface, e.g. an extracted mesh), "
                               "or auto: face_id when it fits the reference, else nearest")] = "auto") -> Metrics:
    """Score fitted primitives against the CAD faces of the reference tessellation (``cad_faces``).

    Each CAD face gets the primitive holding most of its samples; values: ``type_accuracy_area`` (CAD
    area share of faces whose primitive has the face's type), ``type_accuracy_points``, per type-matched
    face ``radius_err_pct`` / ``axis_err_deg`` (mean and max), ``iou_mean_area`` (area-weighted IoU of a
    face's samples with its primitive's inliers), ``over_segmentation`` (share of faces split over
    several primitives), ``under_segmentation`` (share of primitives spanning several faces), coverage.
    Samples of the reference map to CAD faces through their face_id; samples of another surface (an
    extracted or repaired mesh) through the nearest reference face (``assign``).
    """
    n = len(samples.points)
    if primitives.n_points and primitives.n_points != n:
        raise InputError(f"evaluate.primitives: Primitives were fitted on {primitives.n_points} samples, got {n}")
    if not reference.cad_faces:
        raise InputError("evaluate.primitives: the reference Mesh has no cad_faces (tessellate it with cad.tessellate)")
    if n == 0:
        raise InputError("evaluate.primitives: no samples")
    fid = samples.face_id
    fits = fid.min() >= 0 and fid.max() < len(reference.faces)
    if assign == "face_id" and not fits:
        raise InputError(f"evaluate.primitives: SurfaceSamples.face_id must index the reference's {len(reference.faces)} "
                         "faces (sample the reference mesh itself, or use assign: nearest)")
    if assign == "nearest" or (assign == "auto" and not fits):
        import trimesh

        tm = trimesh.Trimesh(reference.vertices, reference.faces, process=False)
        _, _, fid = trimesh.proximity.closest_point(tm, samples.points)
        fid = np.asarray(fid, np.int64)
    cad = reference.face_cad_id[fid]
    lab = point_labels(primitives, n)
    types = np.array([it["type"] for it in primitives.items] + ["none"], dtype=object)
    gt_types = np.array([f["type"] for f in reference.cad_faces], dtype=object)
    K, C = len(primitives.items), len(reference.cad_faces)
    # contingency table: CAD face x (primitive | none)
    ok = cad >= 0
    table = np.zeros((C, K + 1), np.int64)
    np.add.at(table, (cad[ok], np.where(lab[ok] >= 0, lab[ok], K)), 1)
    areas = np.array([f.get("area", np.nan) for f in reference.cad_faces], float)
    if not np.all(np.isfinite(areas)):  # fall back to the tessellated area per CAD face
        tri = reference.vertices[reference.faces]
        fa = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        areas = np.bincount(np.maximum(reference.face_cad_id, 0), fa * (reference.face_cad_id >= 0), C)
    seen = table.sum(1) > 0
    match = np.argmax(table[:, :K], 1) if K else np.zeros(C, np.int64)
    has = (table[:, :K].max(1) > 0) if K else np.zeros(C, bool)
    correct = seen & has & (types[match] == gt_types)
    w = areas * seen
    values = {
        "type_accuracy_area": float((w * correct).sum() / max(w.sum(), 1e-300)),
        "type_accuracy_faces": float(correct[seen].mean()) if seen.any() else 0.0,
        "type_accuracy_points": float((types[np.where(lab >= 0, lab, K)][ok] == gt_types[cad[ok]]).mean()) if ok.any() else 0.0,
        "coverage": float((lab >= 0).mean()),
        "n_primitives": K,
        "n_cad_faces": int(seen.sum()),
    }
    rad, ax, ang, rows = [], [], [], []
    ious = np.zeros(C)
    for f in np.flatnonzero(seen):
        row = {"face": int(f), "type": gt_types[f], "area": float(areas[f]), "pred": None}
        if has[f]:
            k = int(match[f])
            inter = table[f, k]
            union = table[f].sum() + table[:, k].sum() - inter
            ious[f] = inter / union
            row.update(pred=types[k], primitive=k, iou=float(ious[f]))
            if correct[f]:
                e = param_errors(primitives.items[k], reference.cad_faces[f])
                row.update(e)
                rad += [e["radius_err_pct"]] if "radius_err_pct" in e else []
                ax += [e["axis_err_deg"]] if "axis_err_deg" in e else []
                ang += [e["angle_err_deg"]] if "angle_err_deg" in e else []
        rows.append(row)
    for name, arr in (("radius_err_pct", rad), ("axis_err_deg", ax), ("cone_angle_err_deg", ang)):
        values[f"{name}_mean"] = float(np.mean(arr)) if arr else float("nan")
        values[f"{name}_max"] = float(np.max(arr)) if arr else float("nan")
    values["iou_mean_area"] = float((w * ious).sum() / max(w.sum(), 1e-300))
    frac_face = table[:, :K] / np.maximum(table.sum(1, keepdims=True), 1)
    values["over_segmentation"] = float(((frac_face >= share).sum(1) >= 2)[seen].mean()) if seen.any() else 0.0
    if K:
        frac_prim = table[:, :K] / np.maximum(table[:, :K].sum(0, keepdims=True), 1)
        values["under_segmentation"] = float(((frac_prim >= share).sum(0) >= 2).mean())
    else:
        values["under_segmentation"] = 0.0
    return Metrics(values, provenance={"op": "evaluate.primitives", "share": share}, tables={"faces": rows})


def _shape_points(shape, n: int, seed: int = 0):
    """Area-uniform points on a build123d/OCP shape via its tessellation, and its exact area."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepGProp import BRepGProp
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.GProp import GProp_GProps
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS

    s = getattr(shape, "wrapped", shape)
    props = GProp_GProps()
    BRepGProp.SurfaceProperties_s(s, props)
    BRepMesh_IncrementalMesh(s, 0.05, False, 0.2, True)
    tris = []
    exp = TopExp_Explorer(s, TopAbs_FACE)
    while exp.More():
        face = TopoDS.Face(exp.Current())
        loc = TopLoc_Location()
        tri = BRep_Tool.Triangulation_s(face, loc)
        if tri is not None:
            tr = loc.Transformation()
            V = np.array([[p.X(), p.Y(), p.Z()] for p in (tri.Node(i).Transformed(tr) for i in range(1, tri.NbNodes() + 1))])
            F = np.array([[t.Value(1), t.Value(2), t.Value(3)] for t in (tri.Triangle(i) for i in range(1, tri.NbTriangles() + 1))]) - 1
            tris.append(V[F])
        exp.Next()
    if not tris:
        raise InputError("evaluate.brep: the B-rep has no triangulable faces")
    T = np.concatenate(tris)
    return _tri_points(T, n, seed), float(props.Mass())


def _tri_samples(T: np.ndarray, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n area-uniform points on the triangles T (m, 3, 3) and the index of the triangle each lies on."""
    a = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    f = rng.choice(len(T), n, p=a / a.sum())
    u, v = rng.random(n), rng.random(n)
    m = u + v > 1
    u[m], v[m] = 1 - u[m], 1 - v[m]
    return T[f, 0] + u[:, None] * (T[f, 1] - T[f, 0]) + v[:, None] * (T[f, 2] - T[f, 0]), f


def _tri_points(T: np.ndarray, n: int, seed: int) -> np.ndarray:
    return _tri_samples(T, n, seed)[0]


@node("evaluate.brep", version="1")
def brep(brep: BRep, reference: Mesh, *,
         n: Annotated[int, Field(gt=0, description="points sampled on each surface for the Chamfer distance")] = 20000,
         seed: int = 0) -> Metrics:
    """Distance and area of a rebuilt B-rep against the reference mesh (the original CAD tessellation).

    chamfer_l1 = ½(mean accuracy + mean completeness) (unsquared, DTU/ONet), chamfer_l2_sq_sum (the sum of
    squared means), f_score at 1 % of the reference bbox diagonal, area and area_rel_err, plus the B-rep's
    is_solid / is_valid / n_faces.
    """
    from scipy.spatial import cKDTree

    if len(reference.faces) == 0:
        raise InputError("evaluate.brep: the reference mesh has no faces")
    P, area = _shape_points(brep.shape, n, seed)
    T = reference.vertices[reference.faces]
    Q = _tri_points(T, n, seed + 1)
    ref_area = float(0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1).sum())
    acc = cKDTree(Q).query(P)[0]
    comp = cKDTree(P).query(Q)[0]
    tau = 0.01 * float(np.linalg.norm(reference.vertices.max(0) - reference.vertices.min(0)))
    prec, rec = float((acc < tau).mean()), float((comp < tau).mean())
    vals = {
        "chamfer_l1": 0.5 * float(acc.mean() + comp.mean()),
        "chamfer_l2_sq_sum": float((acc ** 2).mean() + (comp ** 2).mean()),
        "accuracy_mean": float(acc.mean()), "completeness_mean": float(comp.mean()),
        "f_score": 2 * prec * rec / max(prec + rec, 1e-300), "f_score_tau": tau,
        "area": area, "reference_area": ref_area, "area_rel_err": abs(area - ref_area) / ref_area,
        "is_solid": bool(brep.info.get("is_solid", False)), "is_valid": bool(brep.info.get("is_valid", False)),
        "n_faces": int(brep.info.get("n_faces", 0)),
    }
    return Metrics(vals, provenance={"op": "evaluate.brep", "n": n, "seed": seed})
