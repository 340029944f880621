"""Benchmark: reverse.primitives vs CGAL's Efficient RANSAC (cgal wheel) vs pyransac3d, same clouds.

Clouds: one synthetic cloud per primitive type (0.5 % noise, 20 % outliers) and CAD test parts sampled
from their tessellation. Per method: type accuracy (synthetic: type of the largest shape; CAD: area-
weighted type accuracy from evaluate.primitives), parameter errors (radius %, axis °) and time.
Peers get the same ε, cluster ε, normal threshold, min points and probability (CGAL's binding defaults
differ: min_points 1, planes only, probability 0.01); CGAL reorders its point set in place, so original
indices ride along in an int property map. pyransac3d has planes, spheres and cylinders only; it is
run as sequential extraction (best of the three types by inlier count, remove, repeat; at most 3
shapes, 300 iterations per fit, synthetic clouds only at full size: it needs minutes per CAD part).

    python benchmarks/reverse.py          # full size (62.5 k points per cloud; --n to change)
    python benchmarks/reverse.py --tiny   # seconds; CI smoke test
    python benchmarks/reverse.py --gearbox [--bridge-cache DIR]   # reverse.prisms: gearbox (+ bridge mesh) and held-out prisms
Needs: cgal, pyransac3d (the `bench` extra). Missing peers are reported and skipped.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import numpy as np

from splatbridge.artifacts import Primitives
from splatbridge.nodes.evaluate.primitive_metrics import primitives as evaluate_primitives
from splatbridge.nodes.reverse.primitives import primitives as ours
from splatbridge.nodes.reverse.synthetic import primitive_cloud

KINDS = ["plane", "sphere", "cylinder", "cone", "torus"]
CAD_PARTS = ["block_with_hole", "flanged_shaft", "capped_pin", "torus_ring", "cone"]


# ---------------------------------------------------------------------------------------------- peers

def _vec(s):
    return [float(x) for x in s.strip("() ").split(",")]


def _parse_cgal(text: str) -> tuple[str, dict]:
    try:
        return _parse_cgal_fields(text)
    except (KeyError, AttributeError, ValueError):  # a format we do not know: keep the type, no params
        print(f"cgal: could not parse {text!r}", file=sys.stderr)
        return text.split()[1], {"raw": text}


def _parse_cgal_fields(text: str) -> tuple[str, dict]:
    """CGAL's binding returns shapes as strings: 'Type: cylinder center: (..) axis: (..) radius:0.3 #Pts: 289'."""
    t = text.split()[1]
    if t == "plane":
        m = re.search(r"\(([^)]*)\)x - (\S+)= 0", text)
        n = _vec(m.group(1))  # the binding prints n·x + d as '(n)x - d' with d's own sign (checked on inliers)
        return t, {"normal": n, "d": float(m.group(2))}
    kv = {k: v for k, v in re.findall(r"(\w+):\s*(\([^)]*\)|[-+\d.eE]+)", text)}
    if t == "sphere":
        return t, {"center": _vec(kv["center"]), "radius": float(kv["radius"])}
    if t == "cylinder":
        return t, {"point": _vec(kv["center"]), "axis": _vec(kv["axis"]), "radius": float(kv["radius"])}
    if t == "cone":
        return t, {"apex": _vec(kv["apex"]), "axis": _vec(kv["axis"]), "half_angle": float(kv["angle"])}
    if t == "torus":  # 'center(..) axis(..) major radius = 1.02 minor radius = 0.29'
        c, a = re.search(r"center\s*(\([^)]*\))", text).group(1), re.search(r"axis\s*(\([^)]*\))", text).group(1)
        R = float(re.search(r"major radius\s*=\s*([-+\d.eE]+)", text).group(1))
        r = float(re.search(r"minor radius\s*=\s*([-+\d.eE]+)", text).group(1))
        return t, {"center": _vec(c), "axis": _vec(a), "major_radius": R, "minor_radius": r}
    return t, {}


def run_cgal(samples, eps, ceps, min_points, normal_threshold=0.9):
    from CGAL.CGAL_Kernel import Point_3, Vector_3
    from CGAL.CGAL_Point_set_3 import Point_set_3
    from CGAL.CGAL_Shape_detection import efficient_RANSAC

    ps = Point_set_3()
    ps.add_normal_map()
    orig = ps.add_int_map("orig")
    for i, (p, n) in enumerate(zip(samples.points, samples.normals)):
        orig.set(ps.insert(Point_3(*map(float, p)), Vector_3(*map(float, n))), i)
    shape_map = ps.add_int_map("shape")
    t0 = time.perf_counter()
    shapes = efficient_RANSAC(ps, shape_map, min_points=int(min_points), epsilon=eps, cluster_epsilon=ceps,
                              normal_threshold=normal_threshold, probability=0.05, planes=True, cylinders=True,
                              spheres=True, cones=True, tori=True)
    dt = time.perf_counter() - t0
    lab = np.array([shape_map.get(i) for i in ps.indices()])
    o = np.array([orig.get(i) for i in ps.indices()])
    items = []
    for k, text in enumerate(shapes):
        t, params = _parse_cgal(text)
        items.append({"type": t, "params": params, "inliers": np.sort(o[lab == k]).tolist(), "rms": float("nan")})
    return Primitives(items, n_points=len(samples)), dt


def run_pyransac3d(samples, eps, min_points, iterations, max_shapes=3):
    import pyransac3d as pyr

    P = samples.points
    remaining = np.arange(len(P))
    items = []
    t0 = time.perf_counter()
    while len(remaining) >= min_points and len(items) < max_shapes:
        X = P[remaining]
        cands = []
        r = pyr.Plane().fit(X, eps, maxIteration=iterations)
        cands.append(("plane", {"normal": list(r.equation[:3]), "d": float(r.equation[3])}, np.asarray(r.inliers)))
        r = pyr.Sphere().fit(X, eps, maxIteration=iterations)
        cands.append(("sphere", {"center": list(map(float, r.center)), "radius": float(r.radius)}, np.asarray(r.inliers)))
        r = pyr.Cylinder().fit(X, eps, maxIteration=iterations)
        cands.append(("cylinder", {"point": list(map(float, r.center)), "axis": list(map(float, r.axis)),
                                   "radius": float(r.radius)}, np.asarray(r.inliers)))
        t, params, inl = max(cands, key=lambda c: len(c[2]))
        if len(inl) < min_points:
            break
        items.append({"type": t, "params": params, "inliers": np.sort(remaining[inl]).tolist(), "rms": float("nan")})
        keep = np.ones(len(remaining), bool)
        keep[inl] = False
        remaining = remaining[keep]
    return Primitives(items, n_points=len(P)), time.perf_counter() - t0


# ---------------------------------------------------------------------------------------------- scoring

def _angle(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.degrees(np.arccos(np.clip(abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b), 0, 1))))


def score_synthetic(prim: Primitives, truth: dict) -> dict:
    if not prim.items:
        return {"type_ok": 0.0, "radius_err_pct": float("nan"), "axis_err_deg": float("nan")}
    best = max(prim.items, key=lambda it: len(it["inliers"]))
    ok = best["type"] == truth["type"]
    p = best["params"]
    rad = ax = float("nan")
    if ok:
        key = {"sphere": "radius", "cylinder": "radius", "torus": "minor_radius"}.get(truth["type"])
        if key and key in p and np.isfinite(p[key]):
            rad = 100 * abs(p[key] - truth[key]) / truth[key]
        if truth["type"] == "cone":
            rad = 100 * abs(np.tan(p["half_angle"]) - truth["radius"]) / truth["radius"]  # radius at unit height
        a = p.get("normal", p.get("axis"))
        if a is not None and truth["type"] != "sphere":
            ax = _angle(a, truth["axis"])
    return {"type_ok": float(ok), "radius_err_pct": rad, "axis_err_deg": ax}


def _fmt(v):
    return "—" if v is None or (isinstance(v, float) and not np.isfinite(v)) else (f"{v:.3g}" if isinstance(v, float) else str(v))


# ---------------------------------------------------------------------------------------------- held-out parts

# The held-out set: part families the method was not developed on (nodes/cad/part_families.py), drawn from
# this seed, which was never used while developing (development used other seeds). Parts 0..N/2-1 are the
# tuning half, N/2..N-1 the held-out half; each family appears equally often in both halves.
HELDOUT_SEED = 20261217
HELDOUT_PARTS = 32
TYPE_ORDER = ["plane", "sphere", "cylinder", "cone", "torus", "bspline", "other"]
PRED_ORDER = ["plane", "sphere", "cylinder", "cone", "torus", "none"]


def _flat_params(it):
    from splatbridge.nodes.reverse import shapes

    if it["type"] not in shapes.TYPES:
        return None
    try:
        p = shapes.from_dict(it["type"], it["params"])
    except (KeyError, TypeError, ValueError):
        return None
    return p if np.all(np.isfinite(p)) else None


def _far_torus_as_cylinder(p: np.ndarray, X: np.ndarray, N: np.ndarray) -> tuple[np.ndarray, str]:
    """The cylinder a torus of huge major radius is near its own inliers (CGAL fits a hole's wall so, with the
    centre ~1e14 away). CGAL's binding prints 6 significant digits, so the centre and major radius it reports are
    off by ~1e9 and projecting onto that torus is meaningless. Kept from CGAL: the tube direction (⊥ its axis and
    the radial direction) and the minor radius; the axis position is recovered from its inliers, like the apex
    angle of a far cone above. Its type stays "torus" for type accuracy; only its geometry is scored so."""
    axis, r = p[3:6] / np.linalg.norm(p[3:6]), p[7]
    radial = X.mean(0) - p[:3]
    a = np.cross(axis, radial)
    a /= np.linalg.norm(a)
    best = None
    for sign in (1.0, -1.0):  # which side the material is on is not known: take the side that fits
        c = X - sign * r * N
        c -= np.outer((c - c.mean(0)) @ a, a)  # axis points, flattened onto one cross-section
        q = np.array([*c.mean(0), *a, r])
        dev = np.abs(np.linalg.norm(np.cross(X - q[:3], a), axis=1) - r).mean()
        if best is None or dev < best[0]:
            best = (dev, q)
    return best[1], "cylinder"


def surface_chamfer(prim: Primitives, samples, reference_points: np.ndarray) -> float:
    """Chamfer-L1 (½ accuracy + ½ completeness, unsquared) between the fitted surfaces and the CAD surface,
    free of the sampling's own spacing: accuracy = each inlier's distance to its primitive (the inliers lie on
    the CAD tessellation); completeness = for each point of an independent sampling of the CAD surface, the
    distance to the primitive owning its nearest sample when that sample is within 3 spacings, else to the
    nearest fitted surface point (inliers projected onto their primitive): unexplained area counts."""
    from scipy.spatial import cKDTree

    from splatbridge.nodes.reverse import shapes

    X = samples.points
    owner = np.full(len(X), -1)
    acc, Y, prm, kinds = [], [], [], []
    for k, it in enumerate(prim.items):
        p = _flat_params(it)
        prm.append(p)
        kinds.append(it["type"])
        idx = np.asarray(it["inliers"], np.int64)
        if p is None or not len(idx):
            continue
        t = it["type"]
        if t == "torus" and p[6] > 1e3 * np.ptp(X[idx], 0).max():
            p, t = _far_torus_as_cylinder(p, X[idx], samples.normals[idx])
            prm[k], kinds[k] = p, t
        far = np.linalg.norm(p[:3] - X[idx].mean(0)) > 1e3 * np.ptp(X[idx], 0).max() if t == "cone" else False
        if far:  # CGAL prints near-cylindrical cones (apex ~1e14 away) with their angle rounded to 0:
            v = X[idx] - p[:3]  # recover the angle its apex and axis imply for its own inliers
            h = v @ p[3:6]
            p[6] = float(np.median(np.arctan2(np.linalg.norm(v - np.outer(h, p[3:6]), axis=1), np.abs(h))))
            prm[k] = p
        proj = shapes.project(t, p, X[idx])
        if t == "cone":  # CGAL's cone axis sign is not documented: take the nappe that fits
            q = p.copy()
            q[3:6] *= -1
            proj2 = shapes.project(t, q, X[idx])
            if np.linalg.norm(proj2 - X[idx], axis=1).mean() < np.linalg.norm(proj - X[idx], axis=1).mean():
                proj, prm[k] = proj2, q
        owner[idx] = k
        acc.append(np.linalg.norm(proj - X[idx], axis=1))
        Y.append(proj)
    if not Y:
        return float("inf")
    acc, Y = np.concatenate(acc), np.concatenate(Y)
    tree = cKDTree(X)
    spacing = float(np.median(tree.query(X[::max(1, len(X) // 4000)], 2)[0][:, 1]))
    d, j = tree.query(reference_points)
    comp = cKDTree(Y).query(reference_points)[0]
    near = (d <= 3 * spacing) & (owner[j] >= 0)
    for k in np.unique(owner[j[near]]):
        sel = np.flatnonzero(near & (owner[j] == k))
        Q = reference_points[sel]
        dk, _ = shapes.distances(kinds[k], prm[k][None], Q, np.tile([0, 0, 1.0], (len(Q), 1)))
        comp[sel] = np.minimum(comp[sel], dk[0])
    return 0.5 * float(acc.mean() + comp.mean())


def confusion(rows: list[dict]) -> dict:
    """Area-weighted (CAD type, predicted type) -> area from evaluate.primitives' face table."""
    out: dict = {}
    for r in rows:
        key = (r["type"], r["pred"] or "none")
        out[key] = out.get(key, 0.0) + r["area"]
    return out


def heldout_parts(indices, n_samples: int, peers: dict, brep: bool = False) -> list[dict]:
    """Run ours and CGAL on each part in ``indices`` of the held-out set; one result row per (part, method)."""
    from splatbridge.artifacts import CadModel
    from splatbridge.nodes.cad import tessellate
    from splatbridge.nodes.cad.part_families import generate_part
    from splatbridge.nodes.evaluate.primitive_metrics import _tri_points
    from splatbridge.nodes.reverse.prefilter import mesh_samples
    from splatbridge.nodes.reverse.primitives import resolve_parameters

    rows = []
    for i in indices:
        name, solid, _ = generate_part(HELDOUT_SEED, i)
        mesh = tessellate(CadModel([solid], [name], [[0.6, 0.6, 0.6]], name=name))
        s = mesh_samples(mesh, n=n_samples, seed=0)
        diag = float(np.linalg.norm(mesh.vertices.max(0) - mesh.vertices.min(0)))
        ref = _tri_points(mesh.vertices[mesh.faces], max(2 * n_samples, 20000), 12345)
        runs = {}
        t0 = time.perf_counter()
        runs["splatbridge"] = (ours(s, seed=0), time.perf_counter() - t0)
        eps, ceps, n_min, cos_min = resolve_parameters(s.points, None, None, None, s.normals, None)
        if "cgal" in peers:
            runs["cgal"] = run_cgal(s, eps, ceps, n_min, cos_min)
        for mth, (prim, dt) in runs.items():
            m = evaluate_primitives(prim, s, mesh)
            row = {"part": name, "index": i, "method": mth, "accuracy": m["type_accuracy_area"],
                   "radius_err_pct": m["radius_err_pct_mean"], "axis_err_deg": m["axis_err_deg_mean"],
                   "chamfer_pct": 100 * surface_chamfer(prim, s, ref) / diag, "n_shapes": len(prim.items),
                   "n_faces": m["n_cad_faces"], "seconds": dt, "confusion": confusion(m.tables["faces"])}
            if brep and mth == "splatbridge":
                row.update(_brep_row(prim, s, mesh, diag))
            rows.append(row)
            print({k: v for k, v in row.items() if k != "confusion"}, flush=True)
    return rows


def _brep_row(prim, s, mesh, diag) -> dict:
    from splatbridge.nodes.evaluate.primitive_metrics import brep as evaluate_brep
    from splatbridge.nodes.reverse.brep import brep as reverse_brep

    t0 = time.perf_counter()
    try:
        b = reverse_brep(prim, s)
        e = evaluate_brep(b, mesh)
    except Exception as exc:  # noqa: BLE001  (report the failure in the table, keep benchmarking)
        return {"brep_error": f"{type(exc).__name__}: {exc}"[:120], "brep_seconds": time.perf_counter() - t0}
    return {"brep_chamfer_pct": 100 * e["chamfer_l1"] / diag, "brep_solid": bool(e["is_solid"]),
            "brep_valid": bool(e["is_valid"]), "brep_free_edges": int(b.info.get("free_edges", -1)),
            "brep_coverage": brep_coverage(b, mesh, BREP_COVER_TAU * diag), "brep_method": b.info.get("method", "fuse"),
            "brep_seconds": time.perf_counter() - t0}


BREP_COVER_TAU = 0.005  # a CAD surface point is covered when the B-rep surface is within 0.5 % of the diagonal


def brep_coverage(b, mesh, tau: float, n: int = 200000, seed: int = 7) -> float:
    """Share of the CAD surface area (area-uniform samples of its tessellation) within ``tau`` of the B-rep
    (sampled 10x denser than the CAD points, so sampling adds ~0.1 % of the diagonal, not ~0.4 %)."""
    from scipy.spatial import cKDTree

    from splatbridge.nodes.evaluate.primitive_metrics import _shape_points, _tri_points

    P, _ = _shape_points(b.shape, n, seed)
    Q = _tri_points(mesh.vertices[mesh.faces], n // 10, seed + 1)
    return float((cKDTree(P).query(Q)[0] < tau).mean())


def gearbox_brep(n_samples: int = 20000) -> int:
    """cad.template planetary_gearbox -> tessellate -> mesh_samples -> primitives (min_points 0.002) -> nurbs ->
    reverse.brep (cells=True); prints what it gave and the CPU seconds of reverse.brep (process + forked children)."""
    import resource

    from splatbridge.nodes.cad import tessellate
    from splatbridge.nodes.cad.templates import build_template
    from splatbridge.nodes.reverse.brep import brep as reverse_brep
    from splatbridge.nodes.reverse.nurbs import nurbs
    from splatbridge.nodes.reverse.prefilter import mesh_samples
    from splatbridge.nodes.reverse.primitives import primitives

    def cpu():
        a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime

    mesh = tessellate(build_template("planetary_gearbox"))
    s = mesh_samples(mesh, n=n_samples, seed=0)
    p = nurbs(s, primitives(s, min_points=0.002, seed=0))
    diag = float(np.linalg.norm(mesh.vertices.max(0) - mesh.vertices.min(0)))
    c0, w0 = cpu(), time.perf_counter()
    b = reverse_brep(p, s, cells=True)
    dc, dw = cpu() - c0, time.perf_counter() - w0
    i = b.info
    print(f"gearbox: {len(p.items)} items; reverse.brep method {i.get('method')}, solid {i['is_solid']}, valid "
          f"{i['is_valid']}, {i.get('free_edges')} free edges, {i['n_faces']} faces, {i.get('n_shells')} shells, CAD area "
          f"coverage {brep_coverage(b, mesh, BREP_COVER_TAU * diag):.3f}; {dc:.1f} CPU s, {dw:.1f} s wall")
    print("  why not solid:", i.get("why_not_solid"), "| cell tries:", i.get("fuse_failures", [])[:1])
    return 0


# ---------------------------------------------------------------------------------------------- prisms (issue 17 item 4)

# developed on: the default gearbox from its CAD tessellation and from the bridge's repaired TSDF mesh;
# held out (run once, parameters untouched): these templates, all at the node's defaults
PRISM_HELDOUT = [("geneva_drive", {}), ("planetary_gearbox", {"sun_teeth": 24, "planet_teeth": 15, "module": 1.5,
                                                               "face_width": 9.0, "sun_rotation_deg": 7.0})]
# wave 10 looked at the 24/15-tooth gearbox's bridge mesh while building gear_teeth (its ring's defect set the
# splice of a differing tooth), so it is no longer held out for reverse.prisms v7: this gearbox is, run through the
# bridge only after v7 was fixed
PRISM_HELDOUT_BRIDGE = {"sun_teeth": 21, "planet_teeth": 18, "module": 1.75, "face_width": 10.0, "sun_rotation_deg": 3.0}
# wave 11 looked at the 21/18 and 24/15 bridge meshes' standard-gear fits (while choosing gear_standards' gate), so
# neither is held out for reverse.prisms v8. This gearbox was, until its planet 1 (a neighbour's piece fused to two
# teeth) set gear_teeth's per-lobe start and its gate over the rebuilt teeth
PRISM_SEEN_V8 = {"sun_teeth": 27, "planet_teeth": 15, "module": 2.25, "face_width": 11.0, "sun_rotation_deg": 5.0}
# ... and so was this one, until its ring (folded about a centre 0.84 mm off) set the fold's side-share check
PRISM_SEEN_V8_FOLD = {"sun_teeth": 18, "planet_teeth": 21, "module": 1.25, "face_width": 8.0, "sun_rotation_deg": 9.0}
# held out for v8: run through the bridge only after v8 was fixed
PRISM_HELDOUT_V8 = {"sun_teeth": 22, "planet_teeth": 20, "module": 2.0, "face_width": 9.0, "sun_rotation_deg": 6.0}


def _cad_face_type(face: dict) -> str:
    """The CAD face's type as the B-rep would name it: spline flanks (extruded B-spline curves) are 'bspline'."""
    t = face.get("type")
    if t == "other" and (face.get("params") or {}).get("occ_type") in ("SurfaceOfExtrusion", "BSplineSurface", "BezierSurface"):
        return "bspline"
    return t


# the nearest B-rep face of a CAD point: exact (the closest of the triangles of its EXACT_CANDIDATES nearest B-rep
# samples, point-to-triangle) or, EXACT_NEAREST False, the face of the nearest sample (wave 7 and before: 200 000
# samples lie ~0.2 mm apart on the gearbox, so a CAD point within ~0.1-0.2 mm of a face's edge took the
# neighbour's type about half the time: on the CAD tessellation, 2.5x the errors in the 1.2 mm next to each cap)
EXACT_NEAREST = True
EXACT_CANDIDATES = 16


def score_brep_against_cad(b, mesh, tau: float, n: int = 200000, seed: int = 7, exact: bool | None = None) -> dict:
    """CAD-area coverage (share of area-uniform CAD points within tau of the B-rep) and area-weighted face-type
    accuracy (share whose nearest B-rep face, within tau, has the CAD face's type), overall and per CAD part."""
    from scipy.spatial import cKDTree

    from splatbridge.nodes._triangles import closest_on_triangles
    from splatbridge.nodes.evaluate.primitive_metrics import _tri_samples
    from splatbridge.nodes.report.colouring import brep_mesh

    exact = EXACT_NEAREST if exact is None else exact
    bm = brep_mesh(b.shape, relative_tolerance=2e-4)
    P, f = _tri_samples(bm.vertices[bm.faces], n, seed)
    Q, fc = _tri_samples(mesh.vertices[mesh.faces], n // 4, seed + 1)
    ctype = np.array([_cad_face_type(mesh.cad_faces[i]) if i >= 0 else "none" for i in mesh.face_cad_id[fc]])
    if exact:  # candidates: the triangles of the nearest samples and of the nearest triangle centroids
        T = bm.vertices[bm.faces]
        pts = np.concatenate([P, T.mean(1)])
        fid = np.concatenate([f, np.arange(len(T))])
        _, jj = cKDTree(pts).query(Q, k=EXACT_CANDIDATES)
        tri = fid[jj]
        C = closest_on_triangles(Q[:, None, :], T[tri, 0], T[tri, 1], T[tri, 2])
        dd = np.linalg.norm(C - Q[:, None, :], axis=-1)
        k = np.argmin(dd, 1)
        d, ftri = dd[np.arange(len(Q)), k], tri[np.arange(len(Q)), k]
    else:
        d, j = cKDTree(P).query(Q)
        ftri = f[j]
    ptype = np.array([bm.cad_faces[i]["type"] for i in bm.face_cad_id[ftri]])
    cov = d < tau
    ok = cov & (ptype == ctype)
    out = {"coverage": float(cov.mean()), "type_accuracy": float(ok.mean()), "parts": {}, "by_type": {}}
    part = mesh.face_part[fc]
    for k in np.unique(part):
        sel = part == k
        out["parts"][mesh.part_names[k]] = {"coverage": float(cov[sel].mean()), "type_accuracy": float(ok[sel].mean())}
    for t in np.unique(ctype):
        sel = ctype == t
        out["by_type"][str(t)] = {"area_share": float(sel.mean()), "coverage": float(cov[sel].mean()),
                                  "type_accuracy": float(ok[sel].mean())}
    return out


def _cpu_all() -> float:
    import resource

    a, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + c.ru_utime + c.ru_stime


def bridge_mesh(cache_dir: str, options: dict | None = None):
    """The bridge graph's ``repaired`` mesh and its CAD tessellation ``mesh``, run with this cache (cold: minutes);
    ``options``: the planetary_gearbox template's options instead of its defaults (a graph override of its cad node)."""
    from splatbridge.cache import Cache
    from splatbridge.graph import load_graph
    from splatbridge.manifest import registry
    from splatbridge.runner import run_graph

    overrides = {"outputs": ["repaired", "mesh"]}
    if options:
        overrides["nodes"] = {"cad": {"params": {"options": options}}}
    g = load_graph(Path(__file__).resolve().parents[1] / "graphs" / "bridge.yaml", overrides, registry=registry())
    res = run_graph(g, cache=Cache(cache_dir), workers=1)
    return res.artifact("repaired"), res.artifact("mesh")


def _gear_cell(part: dict) -> str:
    """The part's loops rebuilt as gear outlines: teeth each, the standard module and surface offset (or the free
    fit), and how many teeth kept their measured shape."""
    cells = []
    for g in part.get("gears", []):
        std = g.get("standard") or {}
        kind = (f", m {std['module']:g} offset {std['offset']:+.2f}" if "why" not in std else ", free fit") if std else ""
        cells.append(f"{g['teeth']}{kind}" + (f" ({len(g['differing_teeth'])} as measured)" if g["differing_teeth"] else ""))
    return ", ".join(cells) or "—"


def prism_case(label: str, mesh, reference) -> tuple[dict, list[str]]:
    """reverse.prisms on ``mesh`` scored against the CAD tessellation ``reference``: one summary row + part rows."""
    from splatbridge.nodes.reverse.prisms import prisms

    diag = float(np.linalg.norm(reference.vertices.max(0) - reference.vertices.min(0)))
    c0, w0 = _cpu_all(), time.perf_counter()
    try:
        b = prisms(mesh)
    except Exception as exc:  # noqa: BLE001  (a failure is a row of the table)
        return {"case": label, "error": f"{type(exc).__name__}: {exc}"[:300]}, []
    dc, dw = _cpu_all() - c0, time.perf_counter() - w0
    sc = score_brep_against_cad(b, reference, BREP_COVER_TAU * diag)
    sc0 = score_brep_against_cad(b, reference, BREP_COVER_TAU * diag, exact=False)  # wave 7's nearest-sample scoring
    i = b.info
    row = {"case": label, "coverage": sc["coverage"], "type_accuracy": sc["type_accuracy"],
           "type_accuracy_sampled": sc0["type_accuracy"], "valid": i["is_valid"],
           "closed": i["is_solid"], "n_prisms": i["n_prisms"], "n_parts": i["n_parts"], "n_faces": i["n_faces"],
           "surface_types": i["surface_types"], "cpu_s": dc, "wall_s": dw, "by_type": sc["by_type"]}
    lines = []
    for p in i["parts"]:
        ps = sc["parts"].get(p["name"], {})
        st = ", ".join(f"{k} {v}" for k, v in (p.get("surface_types") or {}).items())
        lines.append(f"| {label} | {p['name']} | {'yes' if p.get('built') else 'no'} | "
                     f"{_fmt(ps.get('coverage'))} | {_fmt(ps.get('type_accuracy'))} | {st or '—'} | "
                     f"{p.get('is_valid', '—')} | {p.get('closed', '—')} | {_fmt(p.get('explained_share'))} | "
                     f"{_fmt(p.get('fit_tolerance'))} | {(p.get('pattern') or {}).get('order', '—')} | "
                     f"{_gear_cell(p)} | "
                     f"{p.get('why', '') if not p.get('built') else ''} |")
    return row, lines


def gearbox_prisms(bridge_cache: str | None) -> int:
    """reverse.prisms on the gearbox (CAD tessellation; the bridge's TSDF mesh with --bridge-cache) and, held out,
    on PRISM_HELDOUT; prints markdown tables (summary, per part, per CAD face type)."""
    from splatbridge.nodes.cad import tessellate
    from splatbridge.nodes.cad.templates import build_template

    cases = []
    ref = tessellate(build_template("planetary_gearbox"))
    cases.append(("gearbox, CAD tessellation (dev)", ref, ref))
    if bridge_cache:
        rep, ref_b = bridge_mesh(bridge_cache)
        cases.append(("gearbox, bridge TSDF mesh (dev)", rep, ref_b))
        # the whole bridge (fit, TSDF, repair) on other gearboxes' parameters: what each was held out to
        for opts, seen in ((dict(PRISM_HELDOUT)["planetary_gearbox"], "held out to v6; seen by v7, v8"),
                           (PRISM_HELDOUT_BRIDGE, "held out to v7; seen by v8"), (PRISM_SEEN_V8, "held out to v7; seen by v8"),
                           (PRISM_SEEN_V8_FOLD, "held out to v7; seen by v8"), (PRISM_HELDOUT_V8, "held out")):
            rep, ref_b = bridge_mesh(bridge_cache, opts)
            tag = ",".join(f"{k}={v}" for k, v in opts.items())
            cases.append((f"gearbox {tag}, bridge TSDF mesh ({seen})", rep, ref_b))
    for name, opts in PRISM_HELDOUT:
        m = tessellate(build_template(name, **opts))
        tag = name + ("" if not opts else " " + ",".join(f"{k}={v}" for k, v in opts.items()))
        cases.append((f"{tag} (held out)", m, m))
    import splatbridge.nodes.reverse.prisms as prisms_module

    rows, part_lines = [], []
    for label, mesh, reference in cases:
        # the ablation in the same process: free gear fits only (v8 without standard gears)
        for standard in (True, False):
            prisms_module.GEAR_STANDARDS = standard
            try:
                row, lines = prism_case(label if standard else f"{label}, free gear fits only", mesh, reference)
            finally:
                prisms_module.GEAR_STANDARDS = True
            print({k: v for k, v in row.items() if k != "by_type"}, flush=True)
            rows.append(row)
            part_lines += lines
    print(f"\nCAD-area coverage within {100 * BREP_COVER_TAU:g} % of the diagonal; type accuracy: share of the CAD "
          "area whose nearest B-rep face (within that) has the CAD face's type (extruded spline flanks = bspline); "
          "exact nearest face (point to triangle), and in brackets the face of the nearest of 200 000 B-rep samples\n")
    print("| case | CAD-area coverage | face-type accuracy | (nearest sample) | valid | closed solid per part | prisms / parts | faces "
          "(plane / cyl / bspline) | CPU s | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            print(f"| {r['case']} | error: {r['error']} ||||||||")
            continue
        st = r["surface_types"]
        print(f"| {r['case']} | {r['coverage']:.3f} | {r['type_accuracy']:.3f} | {r['type_accuracy_sampled']:.3f} | {r['valid']} | {r['closed']} | "
              f"{r['n_prisms']} / {r['n_parts']} | {r['n_faces']} ({st.get('plane', 0)} / {st.get('cylinder', 0)} / "
              f"{st.get('bspline', 0)}) | {r['cpu_s']:.1f} | {r['wall_s']:.1f} |")
    print("\n| case | part | built | coverage | type accuracy | faces | valid | closed | explained share | fit tol | folded order | gear teeth | why not |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(part_lines))
    print("\n| case | CAD type | area share | coverage | type accuracy |\n|---|---|---|---|---|")
    for r in rows:
        for t, v in (r.get("by_type") or {}).items():
            print(f"| {r['case']} | {t} | {v['area_share']:.3f} | {v['coverage']:.3f} | {v['type_accuracy']:.3f} |")
    return 0


def heldout_report(rows: list[dict], halves: dict, n_samples: int, peers: dict) -> list[str]:
    lines = [f"## reverse: held-out part families ({n_samples} samples per part, seed {HELDOUT_SEED})", "",
             f"{HELDOUT_PARTS} parts from `nodes/cad/part_families.py` (elbows, countersunk plates, blocks with every edge "
             "filleted or chamfered, slotted plates, bossed plates, revolved profiles, thin-walled cups, blocks with "
             "small-hole patterns), dimensions drawn from the seed above. Parts 0–15 are the tuning half, 16–31 the "
             "held-out half (two of each family per half). Pipeline at defaults: cad.tessellate → reverse.mesh_samples → "
             "reverse.primitives; CGAL gets the same points, ε, cluster ε and min points in the same process. Accuracy: "
             "area-weighted type accuracy (evaluate.primitives). Chamfer: Chamfer-L1 between the fitted surfaces "
             "(inliers projected onto their primitive) and an independent sampling of the CAD surface, % of the bbox "
             "diagonal (unexplained area counts through completeness). Radius/axis errors: means over type-matched faces.", ""]
    if "cgal" not in peers:
        lines += ["**CGAL not installed** (`pip install cgal`): its columns are missing.", ""]
    methods = ["splatbridge"] + (["cgal"] if "cgal" in peers else [])
    for half, idx in halves.items():
        hr = [r for r in rows if r["index"] in idx]
        if not hr:
            continue
        lines += [f"### {half} half (parts {min(idx)}–{max(idx)})", "",
                  "| method | mean accuracy | worst accuracy (part) | mean Chamfer % diag | worst Chamfer % | radius err % | axis err ° | time s |",
                  "|---|---|---|---|---|---|---|---|"]
        for mth in methods:
            rs = [r for r in hr if r["method"] == mth]
            if not rs:
                continue
            worst = min(rs, key=lambda r: r["accuracy"])
            lines.append(f"| {mth} | {np.mean([r['accuracy'] for r in rs]):.4f} | {worst['accuracy']:.4f} ({worst['part']}) | "
                         f"{np.mean([r['chamfer_pct'] for r in rs]):.3f} | {max(r['chamfer_pct'] for r in rs):.3f} | "
                         f"{_fmt(float(np.nanmean([r['radius_err_pct'] for r in rs])))} | "
                         f"{_fmt(float(np.nanmean([r['axis_err_deg'] for r in rs])))} | {sum(r['seconds'] for r in rs):.2f} |")
        if len(methods) > 1:
            t = {m: sum(r["seconds"] for r in hr if r["method"] == m) for m in methods}
            lines += ["", f"Time ratio splatbridge / CGAL ({half}): {t['splatbridge'] / max(t['cgal'], 1e-9):.2f}×."]
        for mth in methods:
            rs = [r for r in hr if r["method"] == mth]
            conf: dict = {}
            for r in rs:
                for k, v in r["confusion"].items():
                    conf[k] = conf.get(k, 0.0) + v
            gts = [t for t in TYPE_ORDER if any(k[0] == t for k in conf)]
            lines += ["", f"Confusion ({mth}, {half}): share of each CAD type's area by the type of the primitive that "
                          "holds most of the face's samples", "",
                      "| CAD \\ found | " + " | ".join(PRED_ORDER) + " |", "|---" * (len(PRED_ORDER) + 1) + "|"]
            for g in gts:
                tot = sum(v for k, v in conf.items() if k[0] == g)
                lines.append(f"| {g} | " + " | ".join(f"{conf.get((g, p), 0.0) / tot:.3f}" for p in PRED_ORDER) + " |")
        br = [r for r in hr if "brep_seconds" in r]
        if br:
            ok = [r for r in br if "brep_error" not in r]
            closed = [r for r in ok if r["brep_solid"] and r["brep_valid"] and r["brep_free_edges"] == 0]
            lines += ["", f"B-rep ({half}, reverse.brep at defaults): closed valid solids {len(closed)} / {len(br)} "
                          f"({100 * len(closed) / len(br):.0f} %); mean area coverage "
                          f"{np.mean([r['brep_coverage'] for r in ok]) if ok else float('nan'):.3f} (CAD area within "
                          f"{100 * BREP_COVER_TAU:g} % of the diagonal of the B-rep), worst "
                          f"{min((r['brep_coverage'] for r in ok), default=float('nan')):.3f}; mean B-rep Chamfer "
                          f"{np.mean([r['brep_chamfer_pct'] for r in ok]) if ok else float('nan'):.3f} % of the diagonal, worst "
                          f"{max((r['brep_chamfer_pct'] for r in ok), default=float('nan')):.3f} %; "
                          f"{sum(r['brep_seconds'] for r in br):.1f} s."]
        lines += ["", "| part | method | accuracy | Chamfer % | radius err % | axis err ° | shapes / CAD faces | time s |"
                  + (" B-rep |" if any("brep_seconds" in r for r in hr) else ""),
                  "|---|---|---|---|---|---|---|---|" + ("---|" if any("brep_seconds" in r for r in hr) else "")]
        for r in hr:
            b = ""
            if "brep_seconds" in r:
                b = (f" {r['brep_error']} |" if "brep_error" in r else
                     f" {'solid' if r['brep_solid'] else 'shell'}{', valid' if r['brep_valid'] else ''}, "
                     f"{r['brep_free_edges']} free edges, cover {r['brep_coverage']:.3f}, Chamfer {r['brep_chamfer_pct']:.3f} %"
                     f" ({r['brep_method']}) |")
            lines.append(f"| {r['part']} | {r['method']} | {r['accuracy']:.4f} | {r['chamfer_pct']:.3f} | "
                         f"{_fmt(r['radius_err_pct'])} | {_fmt(r['axis_err_deg'])} | {r['n_shapes']} / {r['n_faces']} | "
                         f"{r['seconds']:.2f} |" + b)
        lines.append("")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tiny", action="store_true", help="small clouds, a few seconds")
    ap.add_argument("--n", type=int, default=62500, help="points per cloud at full size")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "reverse.md"))
    ap.add_argument("--suite", choices=["all", "peers", "heldout"], default="all",
                    help="peers: synthetic clouds + template parts; heldout: the held-out part families")
    ap.add_argument("--split", choices=["both", "tune", "heldout"], default="both",
                    help="which half of the held-out set to run (tune while developing, never heldout)")
    ap.add_argument("--part-samples", type=int, default=20000, help="samples per held-out part (mesh_samples default)")
    ap.add_argument("--parts", default="", help="comma-separated part indices (overrides --split)")
    ap.add_argument("--brep", action="store_true", help="also build reverse.brep per held-out part (solid? coverage, Chamfer)")
    ap.add_argument("--no-cgal", action="store_true", help="skip CGAL (B-rep runs: the detection table is then ours only)")
    ap.add_argument("--gearbox", action="store_true",
                    help="reverse.prisms on the demo's gearbox (CAD tessellation, and the bridge's mesh with "
                         "--bridge-cache) and on the held-out PRISM_HELDOUT templates: coverage, type accuracy, "
                         "validity, per-part table, CPU (issue 17 item 4)")
    ap.add_argument("--bridge-cache", default=None,
                    help="--gearbox: run graphs/bridge.yaml up to its repaired mesh with this cache dir, for the demo's "
                         "gearbox and for the held-out one (PRISM_HELDOUT's planetary_gearbox options; cold: minutes each)")
    ap.add_argument("--gearbox-brep", action="store_true",
                    help="the gearbox's CAD tessellation through primitives + reverse.brep (cells, then the fallback): "
                         "the general path, for comparison")
    args = ap.parse_args(argv)
    if args.gearbox:
        return gearbox_prisms(args.bridge_cache)
    if args.gearbox_brep:
        return gearbox_brep()
    n = 2000 if args.tiny else args.n
    kinds = ["plane", "cylinder"] if args.tiny else KINDS
    parts = ["capped_pin"] if args.tiny else CAD_PARTS
    pyr_iters = 50 if args.tiny else 300
    peers = {}
    try:
        if args.no_cgal:
            raise ImportError("--no-cgal")
        import CGAL.CGAL_Shape_detection  # noqa: F401
        peers["cgal"] = True
    except ImportError:
        print("cgal not installed (pip install cgal): CGAL column skipped", file=sys.stderr)
    try:
        import pyransac3d  # noqa: F401
        peers["pyransac3d"] = True
    except ImportError:
        print("pyransac3d not installed (pip install pyransac3d): column skipped", file=sys.stderr)

    rows = []
    if args.suite == "heldout":
        kinds, parts = [], []
    for kind in kinds:
        s, truth = primitive_cloud(kind, n, noise=0.005, outliers=0.2, seed=7)
        diag = float(np.linalg.norm(s.points.max(0) - s.points.min(0)))
        eps = 0.01 * diag
        runs = {}
        t0 = time.perf_counter()
        runs["splatbridge"] = (ours(s, seed=0), time.perf_counter() - t0)
        if "cgal" in peers:
            runs["cgal"] = run_cgal(s, eps, eps, 0.01 * n)
        if "pyransac3d" in peers:
            runs["pyransac3d"] = run_pyransac3d(s, eps, 0.01 * n, pyr_iters)
        for name, (prim, dt) in runs.items():
            sc = score_synthetic(prim, truth)
            rows.append({"cloud": f"synthetic {kind}", "method": name, "accuracy": sc["type_ok"],
                         "radius_err_pct": sc["radius_err_pct"], "axis_err_deg": sc["axis_err_deg"],
                         "n_shapes": len(prim.items), "seconds": dt})
            print(rows[-1], flush=True)
    from splatbridge.nodes.cad import build_template, tessellate
    from splatbridge.nodes.reverse.prefilter import mesh_samples

    for part in parts:
        mesh = tessellate(build_template(part))
        s = mesh_samples(mesh, n=n, seed=0)
        diag = float(np.linalg.norm(s.points.max(0) - s.points.min(0)))
        eps = 0.01 * diag
        runs = {}
        t0 = time.perf_counter()
        runs["splatbridge"] = (ours(s, seed=0), time.perf_counter() - t0)
        if "cgal" in peers:
            runs["cgal"] = run_cgal(s, eps, eps, 0.01 * n)
        if "pyransac3d" in peers and args.tiny:  # minutes per part at full size (DESIGN §9: 80 s)
            runs["pyransac3d"] = run_pyransac3d(s, eps, 0.01 * n, pyr_iters)
        for name, (prim, dt) in runs.items():
            m = evaluate_primitives(prim, s, mesh)
            rows.append({"cloud": f"CAD {part}", "method": name, "accuracy": m["type_accuracy_area"],
                         "radius_err_pct": m["radius_err_pct_mean"], "axis_err_deg": m["axis_err_deg_mean"],
                         "n_shapes": len(prim.items), "seconds": dt})
            print(rows[-1], flush=True)

    methods = ["splatbridge"] + [p for p in ("cgal", "pyransac3d") if p in peers]
    lines = [] if not rows else [f"## reverse: Efficient RANSAC vs peers ({'tiny' if args.tiny else 'full'}, {n} points per cloud)", "",
             "Synthetic clouds: 0.5 % noise, 20 % outliers; accuracy = largest shape has the right type. CAD parts: "
             "area-weighted type accuracy (evaluate.primitives). Errors are means over the type-matched shapes. "
             "Times are wall seconds of the detection call only, measured on the shared 2-core machine under load "
             "from other engineers (ratios within one run are what counts).", "",
             "| cloud | method | accuracy | radius err % | axis err ° | shapes | time s |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['cloud']} | {r['method']} | {_fmt(r['accuracy'])} | {_fmt(r['radius_err_pct'])} | "
                     f"{_fmt(r['axis_err_deg'])} | {r['n_shapes']} | {r['seconds']:.2f} |")
    lines += ["", "| method | mean accuracy | total time s |", "|---|---|---|"] if rows else []
    for mth in methods if rows else []:
        rs = [r for r in rows if r["method"] == mth]
        lines.append(f"| {mth} | {np.mean([r['accuracy'] for r in rs]):.3f} | {sum(r['seconds'] for r in rs):.2f} |")
    if "cgal" in peers and rows:
        t_ours = sum(r["seconds"] for r in rows if r["method"] == "splatbridge")
        t_cgal = sum(r["seconds"] for r in rows if r["method"] == "cgal")
        lines += ["", f"Time ratio splatbridge / CGAL over all clouds: {t_ours / max(t_cgal, 1e-9):.2f}×."]
    half = HELDOUT_PARTS // 2
    halves = {"tune": list(range(half)), "held-out": list(range(half, HELDOUT_PARTS))}
    if args.tiny:  # CI smoke test: one tuning part (the held-out half is only for the full run)
        halves = {"tune": [1], "held-out": []}
    elif args.parts:
        want = {int(x) for x in args.parts.split(",")}
        halves = {k: [i for i in v if i in want] for k, v in halves.items()}
    elif args.split != "both":
        halves = {k: v for k, v in halves.items() if k == {"tune": "tune", "heldout": "held-out"}[args.split]}
    if args.suite != "peers":
        idx = [i for v in halves.values() for i in v]
        hrows = heldout_parts(idx, 2000 if args.tiny else args.part_samples, peers, brep=args.brep)
        lines = heldout_report(hrows, {k: v for k, v in halves.items() if v}, 2000 if args.tiny else args.part_samples,
                               peers) + ([""] + lines if lines else [])
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.tiny:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
