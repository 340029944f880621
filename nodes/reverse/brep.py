"""reverse.brep: fitted primitives -> analytic B-rep faces, trimmed against each other, sewn to a shell/solid.

First (``cells``, default) the grown faces, faces for the samples no primitive holds and a box cut space into
cells (cells.py); the boundary of the cells the oriented samples vote inside is a closed solid by construction.
When that gives no trusted solid, the General Fuse path below runs.

Each primitive becomes one analytic OCP face (plane, cylinder, cone, sphere, torus or B-spline patch)
covering its inlier region plus a margin. OCP's General Fuse intersects all faces with each other, which
splits every face along its curves of intersection with its neighbours (the B-rep edges). A fragment is
kept when most of its area lies near its own primitive's inliers (the overhangs beyond an edge and the
parts across holes are not); the kept fragments share their edges exactly and are sewn
(``BRepBuilderAPI_Sewing``) into a shell, made a solid when closed, and checked with ``BRepCheck_Analyzer``.

General Fuse can fail on valid input (near-tangent or almost coincident faces of a noisy fit). When it
fails at every fuzzy value tried, the faces it fails on are found by bisection (``fusible_subset``) and
dropped, the rest is fused and sewn, and ``info`` names each dropped primitive and why.
"""

from __future__ import annotations

import threading
from typing import Annotated

import numpy as np
from pydantic import Field
from scipy.spatial import cKDTree

from splatbridge import InputError, NodeError, node, progress
from splatbridge.artifacts import BRep, Primitives, SurfaceSamples

from . import shapes

# a full turn is assumed when the largest angular gap between inliers is below this (rad)
_FULL_TURN_GAP = np.deg2rad(40.0)


def _frame(w: np.ndarray, hint: np.ndarray | None = None):
    w = w / np.linalg.norm(w)
    t = hint if hint is not None and np.linalg.norm(np.cross(w, hint)) > 1e-6 else (
        np.array([1.0, 0, 0]) if abs(w[0]) < 0.9 else np.array([0, 1.0, 0]))
    x = t - (t @ w) * w
    x /= np.linalg.norm(x)
    return x, np.cross(w, x), w


def _ax3(o, w, x):
    from OCP.gp import gp_Ax3, gp_Dir, gp_Pnt

    return gp_Ax3(gp_Pnt(*map(float, o)), gp_Dir(*map(float, w)), gp_Dir(*map(float, x)))


def _angle_range(a: np.ndarray, margin: float):
    """(start, end) covering angles ``a`` (rad) with a margin; (0, 2π) when they go (almost) all round."""
    s = np.sort(np.mod(a, 2 * np.pi))
    gaps = np.diff(np.r_[s, s[0] + 2 * np.pi])
    k = int(np.argmax(gaps))
    if gaps[k] < _FULL_TURN_GAP or gaps[k] < 2 * margin + 1e-3:
        return 0.0, 2 * np.pi
    start = s[(k + 1) % len(s)]
    span = 2 * np.pi - gaps[k]
    return start - margin, start + span + margin


def primitive_face(item: dict, X: np.ndarray, margin: float):
    """One OCP face of the primitive's surface covering its inliers X (M, 3) plus ``margin`` (scene units)."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.gp import gp_Cone, gp_Cylinder, gp_Pln, gp_Sphere, gp_Torus

    t, prm = item["type"], item["params"]
    if t == "bspline":
        from .nurbs import bspline_face

        return bspline_face(item)
    p = shapes.from_dict(t, prm)
    if t == "plane":
        n = p[:3]
        o = -p[3] * n
        x, y, w = _frame(n)
        uv = np.c_[(X - o) @ x, (X - o) @ y]
        lo, hi = uv.min(0) - margin, uv.max(0) + margin
        return BRepBuilderAPI_MakeFace(gp_Pln(_ax3(o, w, x)), lo[0], hi[0], lo[1], hi[1]).Face()
    if t == "sphere":
        c, r = p[:3], p[3]
        w = X.mean(0) - c
        w = w / np.linalg.norm(w) if np.linalg.norm(w) > 1e-9 * r else np.array([0, 0, 1.0])
        x, y, w = _frame(w)
        v = np.arcsin(np.clip(((X - c) @ w) / r, -1, 1))
        vmin = max(-np.pi / 2, v.min() - margin / r)
        if vmin < -np.pi / 2 + 0.05:
            vmin = -np.pi / 2
        return BRepBuilderAPI_MakeFace(gp_Sphere(_ax3(c, w, x), r), 0.0, 2 * np.pi, vmin, np.pi / 2).Face()
    a, w = p[:3], p[3:6] / np.linalg.norm(p[3:6])
    x, y, w = _frame(w)
    v = X - a
    h = v @ w
    ang = np.arctan2(v @ y, v @ x)
    if t == "cylinder":
        r = p[6]
        u0, u1 = _angle_range(ang, margin / r)
        return BRepBuilderAPI_MakeFace(gp_Cylinder(_ax3(a, w, x), r), u0, u1, h.min() - margin, h.max() + margin).Face()
    if t == "cone":
        th = p[6]
        h0 = float(np.median(h))
        R0 = h0 * np.tan(th)
        u0, u1 = _angle_range(ang, margin / max(R0, 1e-9))
        vmin = (h.min() - h0) / np.cos(th) - margin
        v_apex = -h0 / np.cos(th)
        if vmin < v_apex + margin:  # reaches the apex: end the face exactly there (degenerate edge)
            vmin = v_apex
        vmax = (h.max() - h0) / np.cos(th) + margin
        return BRepBuilderAPI_MakeFace(gp_Cone(_ax3(a + h0 * w, w, x), th, R0), u0, u1, vmin, vmax).Face()
    if t == "torus":
        R, r = p[6], p[7]
        u0, u1 = _angle_range(ang, margin / R)
        rho = np.linalg.norm(v - np.outer(h, w), axis=1)
        tube = np.arctan2(h, rho - R)
        v0, v1 = _angle_range(tube, margin / r)
        return BRepBuilderAPI_MakeFace(gp_Torus(_ax3(a, w, x), R, r), u0, u1, v0, v1).Face()
    raise InputError(f"reverse.brep: unknown primitive type {t!r}")


def face_triangles(face) -> np.ndarray:
    """(T, 3, 3) triangles of a meshed TopoDS_Face, in world coordinates."""
    from OCP.BRep import BRep_Tool
    from OCP.TopLoc import TopLoc_Location

    loc = TopLoc_Location()
    tri = BRep_Tool.Triangulation_s(face, loc)
    if tri is None or tri.NbTriangles() == 0:
        return np.zeros((0, 3, 3))
    tr = loc.Transformation()
    V = np.array([[q.X(), q.Y(), q.Z()] for q in (tri.Node(i).Transformed(tr) for i in range(1, tri.NbNodes() + 1))])
    F = np.array([[t.Value(1), t.Value(2), t.Value(3)] for t in (tri.Triangle(i) for i in range(1, tri.NbTriangles() + 1))]) - 1
    return V[F]


def _faces_of(shape):
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    out, exp = [], TopExp_Explorer(shape, TopAbs_FACE)
    while exp.More():
        out.append(TopoDS.Face(exp.Current()))
        exp.Next()
    return out


def _surface_type(face) -> str:
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.GeomAbs import GeomAbs_SurfaceType as T

    names = {T.GeomAbs_Plane: "plane", T.GeomAbs_Cylinder: "cylinder", T.GeomAbs_Cone: "cone",
             T.GeomAbs_Sphere: "sphere", T.GeomAbs_Torus: "torus", T.GeomAbs_BSplineSurface: "bspline",
             T.GeomAbs_SurfaceOfExtrusion: "extrusion"}  # extrusion: reverse.prisms before its B-spline conversion
    return names.get(BRepAdaptor_Surface(face, True).GetType(), "other")


def _area(shape) -> float:
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    props = GProp_GProps()
    BRepGProp.SurfaceProperties_s(shape, props)
    return float(props.Mass())


def tangent_cuts(items: list[dict], points: np.ndarray, normals: np.ndarray, reach: float, cos_min: float = 0.97):
    """Separating planes between primitives that meet tangentially (fillets, caps).

    Tangent surfaces touch instead of crossing, so intersecting them gives no usable edge; each such pair
    is cut instead by the plane halfway between their contact points (normal from one contact region to
    the other). Returns [(k, origin (3,), normal (3,) pointing away from primitive k)], one per side.
    """
    from .cells import tangent_pairs  # creases are left out: there the faces cross and General Fuse finds the edge

    idx = [np.asarray(it["inliers"], np.int64) for it in items]
    trees = [cKDTree(points[i]) for i in idx]
    cuts = []
    for a, b, ia, ib in tangent_pairs(items, points, normals, reach, cos_min, contacts=True):
        d2, j2 = trees[a].query(points[idx[b]], distance_upper_bound=reach)
        ib2 = idx[b][np.isfinite(d2)]
        if len(ib2) < 3:
            continue
        C = np.concatenate([points[ia], points[ib2]])
        o = 0.5 * (points[ia].mean(0) + points[ib2].mean(0))  # balanced: each side weighs the same
        _, sv, vt = np.linalg.svd(C - o, full_matrices=False)
        ns = normals[ia] * np.sign(normals[ia] @ normals[ia][0])[:, None]
        ns = ns.mean(0)
        if np.linalg.norm(ns) > 0.5:  # one common normal: a straight contact (fillet on a plane),
            nrm = np.cross(vt[0], ns)  # cut by the plane through the line and that normal
        else:  # the normal turns round: a closed planar contact curve (cap on a cylinder)
            nrm = vt[2]
        if np.linalg.norm(nrm) < 1e-12:
            continue
        nrm /= np.linalg.norm(nrm)
        if (points[ib2].mean(0) - points[ia].mean(0)) @ nrm < 0:
            nrm = -nrm
        # slide the cut to the touching curve: there the distance from one surface to the other is 0 and
        # grows quadratically on both sides; fit that parabola over the contact points of both
        if "bspline" not in (items[a]["type"], items[b]["type"]):  # analytic distances needed
            pa, pb = shapes.from_dict(items[a]["type"], items[a]["params"]), shapes.from_dict(items[b]["type"], items[b]["params"])
            da = shapes.distances(items[b]["type"], pb[None], points[ia], normals[ia])[0][0]
            db = shapes.distances(items[a]["type"], pa[None], points[ib2], normals[ib2])[0][0]
            sc = np.r_[(points[ia] - o) @ nrm, (points[ib2] - o) @ nrm]
            c2, c1, _ = np.polyfit(sc, np.r_[da, db], 2)
            if c2 > 0 and sc.min() < -c1 / (2 * c2) < sc.max():
                o = o - c1 / (2 * c2) * nrm
        cuts += [(a, o, nrm), (b, o, -nrm)]
    return cuts


def _cut_face(face, origin, normal, size):
    """The part of ``face`` on the side of the plane (origin, normal) opposite to ``normal``."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Common
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeHalfSpace
    from OCP.gp import gp_Pln, gp_Pnt

    x, y, w = _frame(normal)
    pl = BRepBuilderAPI_MakeFace(gp_Pln(_ax3(origin, w, x)), -size, size, -size, size).Face()
    ref = origin - normal * size * 0.5
    half = BRepPrimAPI_MakeHalfSpace(pl, gp_Pnt(*map(float, ref))).Solid()
    op = BRepAlgoAPI_Common(face, half)
    if not op.IsDone():
        return face
    fs = _faces_of(op.Shape())
    if len(fs) != 1:
        return face if not fs else fs[max(range(len(fs)), key=lambda i: _area(fs[i]))]
    return fs[0]


class FuseFailed(Exception):
    """OCP's General Fuse did not finish on a set of faces: IsDone false, a Standard_Failure raised, its CPU
    budget spent, or its process crashed."""


# CPU time is the budget (the result must not depend on how busy the machine is); the wall-clock limit only
# catches a child that stopped using CPU: this x the CPU budget + FUSE_WALL_SLACK_S (measured: load 16 on
# 2 cores stretched one General Fuse 16x, 7.8 CPU s in 126 s)
# default budget (fuse_cpu_budget_s = 30): the full-size bridge's General Fuse took 16 s wall at load 20
# (~1-2 CPU s); the tiny bridge's 55 noisy faces (8-470 inliers each) did not finish in 57 CPU s
FUSE_WALL_FACTOR = 40.0
SEARCH_BUDGETS = 2.0  # the bisection fallback may spend this many per-fuse budgets (CPU) in all
FUSE_WALL_SLACK_S = 60.0
CELL_MAX_UNSUPPORTED = 0.25  # a cell solid with more of its area away from the samples falls back to General Fuse
# the cell complex is tried with these MakerVolume fuzzy values (multiples of the tolerance) and tangent growths
# (share of the support distance; None: cells.TANGENT_GROWTH) in turn, until one gives a trusted solid; tuned on
# the tuning half of benchmarks/reverse.py: the faces pinched at near-tangent contacts (BRepCheck: intersecting
# wires) depend on both
CELL_MIN_COVER = 0.9  # ... or when its surface lies near fewer of the samples than this share
# (v4, on the tuning half: 3x and 10x gave no further trusted solid)
# a growth of 0.3: slotted_plate_03 at 12000 samples (the closed-solid test) leaks at both smaller growths
CELL_TRIES = ((1.0, None), (0.1, None), (1.0, 0.3))  # (fuzzy / tolerance, tangent growth)
# a trusted cell solid covering at least this share of the samples ends the tries; one covering less is kept and
# the remaining tries run, the best cover winning (slotted_plate_03: fuzzy 1x dropped a pocket-end cylinder and
# filled the pocket, cover 0.950; fuzzy 0.1x cut it, cover 1.000)
CELL_GOOD_COVER = 0.99
# when no try gives a trusted solid, one more runs without the primitive of the largest RMS, if that is over this
# many times the median RMS (floor: 1e-3 support distances); tuning half at 30000 samples: filleted_block_10's one
# cone (RMS 0.043, the planes 0.000) spans a chamfer strip and a corner triangle and leaks; without it: cover 0.999
CELL_DROP_RMS = 10.0


_FUSE_CPU = threading.local()  # .spent: CPU seconds of this thread's budgeted (forked) fuses so far


def fuse_cpu_spent() -> float:
    """CPU seconds used by this thread's budgeted General Fuse children so far."""
    return float(getattr(_FUSE_CPU, "spent", 0.0))


def _fuse_in_process(faces: list, fuzzy: float):
    from OCP.BRepAlgoAPI import BRepAlgoAPI_BuilderAlgo
    from OCP.collections import List_TopoDS_Shape
    from OCP.TopoDS import TopoDS

    args = List_TopoDS_Shape()
    for f in faces:
        args.Append(f)
    gf = BRepAlgoAPI_BuilderAlgo()
    gf.SetArguments(args)
    gf.SetFuzzyValue(fuzzy)  # bridges the fit-error gaps between edge ends
    gf.SetRunParallel(False)
    try:
        gf.Build()
    except RuntimeError as exc:  # OCP raises Standard_Failure subclasses of RuntimeError
        raise FuseFailed(f"{type(exc).__name__}: {exc}") from None
    if not gf.IsDone():
        raise FuseFailed("IsDone() is false")
    frags = [[TopoDS.Face(x) for x in (gf.Modified(f) if gf.HasModified() else [])] or [f] for f in faces]
    return frags, gf.Shape()


def run_forked(fn, cpu_budget_s: float):
    """``fn() -> (shape, info: JSON-able dict)`` in a forked child limited to ``cpu_budget_s`` CPU seconds
    (RLIMIT_CPU); the shape comes back through a BRep file (shared sub-shapes stay shared), the info through
    JSON. A FuseFailed in the child, a crash or an overrun is a FuseFailed here."""
    import json
    import math
    import os
    import resource
    import signal
    import tempfile
    import time

    from OCP.BRep import BRep_Builder
    from OCP.BRepTools import BRepTools
    from OCP.TopoDS import TopoDS_Shape

    with tempfile.TemporaryDirectory(prefix="splatbridge-fuse-") as tmp:
        shape_path, status_path = os.path.join(tmp, "result.brep"), os.path.join(tmp, "status.json")
        pid = os.fork()
        if pid == 0:  # child: no Python cleanup, no progress events; only the work and two files
            code = 1
            try:
                import faulthandler

                faulthandler.disable()  # a crash is reported by the parent, not as a dump of every module
                try:  # die with the parent (Ctrl-C, a killed worker): PR_SET_PDEATHSIG = 1
                    import ctypes

                    ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))
                except (OSError, AttributeError):
                    pass
                lim = max(1, int(math.ceil(cpu_budget_s)))
                resource.setrlimit(resource.RLIMIT_CPU, (lim, lim + 5))
                try:
                    shape, status = fn()
                    BRepTools.Write_s(shape, shape_path)
                except FuseFailed as exc:
                    status = {"failed": str(exc)}
                with open(status_path, "w") as fh:
                    json.dump(status, fh)
                code = 0
            finally:
                os._exit(code)
        wall = FUSE_WALL_FACTOR * cpu_budget_s + FUSE_WALL_SLACK_S
        deadline = time.monotonic() + wall
        while True:
            done, st, usage = os.wait4(pid, os.WNOHANG)
            if done:
                break
            if time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
                _, st, usage = os.wait4(pid, 0)
                _FUSE_CPU.spent = getattr(_FUSE_CPU, "spent", 0.0) + usage.ru_utime + usage.ru_stime
                raise FuseFailed(f"did not finish within {wall:.0f} s wall clock")
            time.sleep(0.05)
        _FUSE_CPU.spent = getattr(_FUSE_CPU, "spent", 0.0) + usage.ru_utime + usage.ru_stime
        if os.WIFSIGNALED(st):
            sig = os.WTERMSIG(st)
            if sig in (signal.SIGXCPU, signal.SIGKILL):
                raise FuseFailed(f"did not finish within its budget of {cpu_budget_s:g} CPU s")
            raise FuseFailed(f"crashed ({signal.Signals(sig).name})")
        if not os.path.exists(status_path):
            raise FuseFailed(f"its process exited with status {os.WEXITSTATUS(st)} and no result")
        with open(status_path) as fh:
            status = json.load(fh)
        if "failed" in status:
            raise FuseFailed(status["failed"])
        shape = TopoDS_Shape()
        BRepTools.Read_s(shape, shape_path, BRep_Builder())
    return shape, status


def _fuse_forked(faces: list, fuzzy: float, cpu_budget_s: float):
    """_fuse_in_process in a forked child limited to ``cpu_budget_s`` CPU seconds (run_forked); the
    fragments come back in input order. A crash or an overrun is a FuseFailed."""
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Compound

    def work():
        frags, _ = _fuse_in_process(faces, fuzzy)
        comp, b = TopoDS_Compound(), BRep_Builder()
        b.MakeCompound(comp)
        for fl in frags:
            for fr in fl:
                b.Add(comp, fr)
        return comp, {"counts": [len(fl) for fl in frags]}

    shape, status = run_forked(work, cpu_budget_s)
    flat = _faces_of(shape)
    counts = status["counts"]
    if len(flat) != sum(counts):
        raise FuseFailed(f"its result read back with {len(flat)} faces, {sum(counts)} written")
    starts = np.cumsum([0] + counts)
    return [flat[a:b] for a, b in zip(starts[:-1], starts[1:])], shape


def general_fuse(faces: list, fuzzy: float, cpu_budget_s: float | None = None):
    """(fragments of each input face, in order; the fused shape) of OCP's General Fuse of ``faces`` at
    ``fuzzy``. With ``cpu_budget_s`` it runs in a forked process limited to that much CPU time (General
    Fuse cannot be interrupted in-process, and near-coincident noisy faces can keep it busy for many
    minutes). Raises FuseFailed when it does not finish."""
    if len(faces) == 1:
        return [[faces[0]]], faces[0]
    if cpu_budget_s is None:
        return _fuse_in_process(faces, fuzzy)
    return _fuse_forked(faces, fuzzy, cpu_budget_s)


def fusible_subset(faces: list, order: list[int], fuzzy: float, fuse=None, max_calls: int | None = None,
                   cpu_budget_s: float | None = None, return_result: bool = False):
    """(kept, {dropped face: why}, fuse calls[, fuse result of ``kept`` in that order when return_result]):
    the faces, taken in ``order``, that General Fuse accepts together.

    Faces are added in bisected chunks: a chunk that fuses with those kept so far is kept whole; one that
    does not is split in halves and each half tried again, down to single faces, which are dropped. With k
    offending faces among n this costs O(k log n) extra fuses; a face that conflicts with an earlier
    (larger) one is the one dropped. After ``max_calls`` fuses, or once the budgeted fuses of this search
    have used ``cpu_budget_s`` CPU seconds, the faces not yet tried are dropped too."""
    fuse = fuse or general_fuse
    kept: list[int] = []
    dropped: dict[int, str] = {}
    calls = 0
    cpu0 = fuse_cpu_spent()
    last: dict = {}  # the fuse result of the faces in ``kept``, in that order (fused last, successfully)

    def spent() -> str | None:
        if max_calls is not None and calls >= max_calls:
            return f"not tried: the {max_calls} General Fuse tries allowed for the search were spent"
        if cpu_budget_s is not None and fuse_cpu_spent() - cpu0 >= cpu_budget_s:
            return f"not tried: the search's budget of {cpu_budget_s:g} CPU s was spent"
        return None

    def fuses(idx: list[int]) -> str | None:
        nonlocal calls
        calls += 1
        try:
            last["result"] = fuse([faces[i] for i in idx], fuzzy)  # for exactly kept + this chunk, in order
            return None
        except FuseFailed as exc:
            return str(exc)

    def add(chunk: list[int], why: str | None = None) -> None:
        if not chunk:
            return
        out = spent()
        if out:
            for k in chunk:
                dropped[k] = out
            return
        if why is None:
            why = fuses(kept + chunk)
            if why is None:
                kept.extend(chunk)
                return
        if len(chunk) == 1:
            dropped[chunk[0]] = f"OCP General Fuse fails when this face joins the {len(kept)} kept face(s): {why}"
            return
        h = len(chunk) // 2
        add(chunk[:h])
        add(chunk[h:])

    add(list(order), why="the whole set failed")  # called only once the whole set has failed
    if return_result:
        return kept, dropped, calls, last.get("result")
    return kept, dropped, calls


def _fuse_and_sew(faces, trees, items, *, margin, support_distance, min_support, tolerance, fuzzy, cpu_budget_s=None,
                  fused=None):
    """General Fuse at one fuzzy value, keep supported fragments, sew; returns (shape, info)."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeSolid, BRepBuilderAPI_Sewing
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.BRepLib import BRepLib
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.TopAbs import TopAbs_FACE, TopAbs_SHELL
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    progress(1, 4, "intersecting faces")
    frags_of, result = fused if fused is not None else general_fuse(faces, fuzzy, cpu_budget_s)
    BRepMesh_IncrementalMesh(result, max(margin / 8, 1e-6), False, 0.3, False)
    progress(2, 4, "selecting fragments")
    kept, kept_types, dropped = [], [], 0
    for k, frags in enumerate(frags_of):
        for fr in frags:
            fr = TopoDS.Face(fr)
            T = face_triangles(fr)
            if not len(T):
                dropped += 1
                continue
            a = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
            d = trees[k].query(T.mean(1))[0]
            support = float((a * (d < support_distance)).sum() / max(a.sum(), 1e-300))
            if support >= min_support:
                kept.append(fr)
                kept_types.append(items[k]["type"])
            else:
                dropped += 1
    if not kept:
        raise NodeError("reverse.brep: no face fragment is supported by the inliers; "
                        "check that the Primitives were fitted on these samples")
    progress(3, 4, "sewing")
    sew = BRepBuilderAPI_Sewing(max(tolerance, support_distance / 3))
    for fr in kept:
        sew.Add(fr)
    sew.Perform()
    sewn = sew.SewedShape()
    n_free = sew.NbFreeEdges()
    n_multi = sew.NbMultipleEdges()
    if sewn.ShapeType() == TopAbs_FACE:  # one closed face (torus, sphere): wrap it in a shell
        from OCP.BRep import BRep_Builder
        from OCP.TopoDS import TopoDS_Shell

        sh, bb = TopoDS_Shell(), BRep_Builder()
        bb.MakeShell(sh)
        bb.Add(sh, sewn)
        sewn = sh
    shells = []
    exp = TopExp_Explorer(sewn, TopAbs_SHELL)
    while exp.More():
        shells.append(TopoDS.Shell(exp.Current()))
        exp.Next()
    shape, is_solid, why = sewn, False, ""
    if n_free == 0 and n_multi == 0 and len(shells) == 1:
        ms = BRepBuilderAPI_MakeSolid(shells[0])
        if ms.IsDone():
            solid = ms.Solid()
            BRepLib.OrientClosedSolid_s(solid)
            if BRepCheck_Analyzer(solid).IsValid():
                shape, is_solid = solid, True
            else:
                why = "the closed shell does not bound a valid solid (BRepCheck_Analyzer)"
        else:
            why = "BRepBuilderAPI_MakeSolid failed on the closed shell"
    else:
        why = (f"sewn shell is open: {n_free} free edge(s), {n_multi} non-manifold edge(s), "
               f"{len(shells)} shell(s); a region between primitives is missing or a face was not trimmed")
    info = {
        "is_solid": is_solid, "is_valid": bool(BRepCheck_Analyzer(shape).IsValid()),
        "n_faces": len(_faces_of(shape)), "n_primitives": len(items), "n_fragments_dropped": dropped,
        "face_types": {t: kept_types.count(t) for t in sorted(set(kept_types))},
        "surface_types": sorted({_surface_type(f) for f in _faces_of(shape)}),
        "fuzzy": fuzzy, "free_edges": int(n_free), "multiple_edges": int(n_multi), "n_shells": len(shells),
        "area": _area(shape), "why_not_solid": why,
    }
    return shape, info


def assemble(items: list[dict], points: np.ndarray, normals: np.ndarray, *, margin: float, support_distance: float,
             min_support: float, tolerance: float, cpu_budget_s: float | None = None, use_cells: bool = True):
    """Faces with margins; first the cell complex (cells.cell_brep: closed by construction); when that gives no
    valid solid, tangent cuts, then General Fuse + fragment selection + sewing, trying a few fuzzy
    values (the first that gives a solid wins); returns (TopoDS shape, info dict)."""
    faces, trees = [], []
    for k, it in enumerate(items):
        X = points[np.asarray(it["inliers"], np.int64)]
        try:
            faces.append(primitive_face(it, X, margin))
        except (RuntimeError, ValueError) as exc:  # OCP raises Standard_Failure subclasses of RuntimeError
            raise NodeError(f"reverse.brep: could not build the face of primitive {k} ({it['type']}): {exc}") from None
        trees.append(cKDTree(X))
    cell_failure, cell_result = "", None
    if use_cells:  # the cell complex closes by construction; General Fuse + fragment selection is the fallback
        from . import cells as _cells

        tried, why_cells, trusted = [], [], None
        for factor, growth in CELL_TRIES:  # near-tangent contacts come out as pinched (invalid) faces at one
            fuzzy = factor * tolerance  # fuzzy value and clean at another
            progress(1, 4, f"building cells (fuzzy {fuzzy:.3g})")
            tried.append(fuzzy)
            try:
                shape, info = _cells.cell_brep_forked(cpu_budget_s, faces, items, points, normals,
                                                      support_distance=support_distance, tolerance=tolerance,
                                                      fuzzy=fuzzy, margin=margin, tangent_growth=growth)
            except FuseFailed as exc:
                why_cells.append(f"fuzzy {fuzzy:.3g}: {exc}")
                continue
            info.update(tangent_cuts=0, fuzzy_tried=list(tried), fuse_failures=list(why_cells), dropped_primitives=[],
                        cell_tries=len(tried), tangent_growth=_cells.TANGENT_GROWTH if growth is None else growth)
            off = info["unsupported_area"] / max(info["area"], 1e-300)
            cover = info["sample_cover"]
            if info["is_solid"] and off <= CELL_MAX_UNSUPPORTED and cover >= CELL_MIN_COVER:
                if trusted is None or cover > trusted[1]["sample_cover"]:
                    trusted = (shape, info)
                if cover >= CELL_GOOD_COVER:
                    break
                why_cells.append(f"fuzzy {fuzzy:.3g}: trusted, covers {100 * cover:.1f} % of the samples")
                continue
            if info["is_solid"]:
                info["why_not_trusted"] = (
                    f"{100 * off:.0f} % of the cell solid's area lies away from the samples (at most "
                    f"{100 * CELL_MAX_UNSUPPORTED:.0f} % trusted), its surface is near {100 * cover:.0f} % of the "
                    f"samples (at least {100 * CELL_MIN_COVER:.0f} % trusted)")
                if off <= 2 * CELL_MAX_UNSUPPORTED and cover >= CELL_MIN_COVER and cell_result is None:
                    cell_result = (shape, info)
            why_cells.append(f"fuzzy {fuzzy:.3g}: " + (info["why_not_solid"] or info["why_not_trusted"]))
        rms = [float(it.get("rms") or 0.0) for it in items]
        worst = int(np.argmax(rms))
        if trusted is None and len(items) > 3 and rms[worst] > CELL_DROP_RMS * max(float(np.median(rms)), 1e-3 * support_distance):
            # one more try without the worst-fitting primitive (its samples become leftover faces): a curved
            # primitive stretched over flat faces (a cone over a chamfer strip and a corner) does not close them
            sub = [k for k in range(len(items)) if k != worst]
            progress(1, 4, f"building cells without primitive {worst} ({items[worst]['type']}, RMS {rms[worst]:.3g})")
            tried.append(tolerance)
            try:
                shape, info = _cells.cell_brep_forked(cpu_budget_s, [faces[k] for k in sub], [items[k] for k in sub],
                                                      points, normals, support_distance=support_distance,
                                                      tolerance=tolerance, fuzzy=tolerance, margin=margin)
                off = info["unsupported_area"] / max(info["area"], 1e-300)
                if info["is_solid"] and off <= CELL_MAX_UNSUPPORTED and info["sample_cover"] >= CELL_MIN_COVER:
                    info.update(tangent_cuts=0, cell_tries=len(tried), tangent_growth=_cells.TANGENT_GROWTH,
                                dropped_primitives=[{"primitive": worst, "type": items[worst]["type"],
                                                     "n_inliers": len(items[worst]["inliers"]),
                                                     "why": f"cell complex without it (RMS {rms[worst]:.3g}, "
                                                            f"{CELL_DROP_RMS:g}x over the median or the floor)"}])
                    trusted = (shape, info)
                else:
                    why_cells.append(f"without primitive {worst}: " + (info["why_not_solid"] or "not trusted"))
            except FuseFailed as exc:
                why_cells.append(f"without primitive {worst}: {exc}")
        if trusted is not None:
            trusted[1].update(fuzzy_tried=list(tried), fuse_failures=list(why_cells))
            progress(4, 4, "done")
            return trusted
        cell_failure = "cell complex: " + "; ".join(why_cells)
    size = 4 * float(np.linalg.norm(points.max(0) - points.min(0))) + 4 * margin
    cuts = tangent_cuts(items, points, normals, 2 * support_distance)
    for k, o, nrm in cuts:
        faces[k] = _cut_face(faces[k], o, nrm, size)
    fuzzies = list(dict.fromkeys([tolerance, max(tolerance, support_distance / 30), max(tolerance, support_distance / 10)]))
    kw = dict(margin=margin, support_distance=support_distance, min_support=min_support, tolerance=tolerance)
    attempts, failures = [], []

    def attempt(sub: list[int], fuzzy: float, fused=None) -> str | None:
        """None when it gave a shape (appended to attempts), else General Fuse's failure."""
        try:
            shape, info = _fuse_and_sew([faces[i] for i in sub], [trees[i] for i in sub], [items[i] for i in sub],
                                        fuzzy=fuzzy, cpu_budget_s=cpu_budget_s, fused=fused, **kw)
        except FuseFailed as exc:
            failures.append(f"fuzzy {fuzzy:.3g}, {len(sub)} faces: {exc}")
            return str(exc)
        info["tangent_cuts"] = len(cuts) // 2
        attempts.append((shape, info, sub))
        return None

    everything = list(range(len(faces)))
    for fuzzy in fuzzies:
        why = attempt(everything, fuzzy)
        if why is None and attempts[-1][1]["is_solid"]:
            break
        if why is not None and "budget" in why:  # a larger fuzzy value makes it no faster
            fuzzies = fuzzies[: fuzzies.index(fuzzy) + 1]
            break
    dropped: list[dict] = []
    if not attempts:  # General Fuse failed at every fuzzy value: find the faces it fails on, keep the rest
        order = sorted(everything, key=lambda k: -len(items[k]["inliers"]))  # large regions first: kept first
        max_calls = 4 * int(np.ceil(np.log2(len(faces) + 1))) + 8
        for fuzzy in fuzzies:
            progress(1, 4, f"General Fuse failed on all {len(faces)} faces; bisecting at fuzzy {fuzzy:.3g}")
            kept, bad, calls, fused = fusible_subset(
                faces, order, fuzzy, max_calls=max_calls, fuse=lambda fs, z: general_fuse(fs, z, cpu_budget_s),
                cpu_budget_s=None if cpu_budget_s is None else SEARCH_BUDGETS * cpu_budget_s, return_result=True)
            if kept:  # the search's last successful fuse is exactly the kept faces: sew from it
                attempt(kept, fuzzy, fused if fused is not None else (general_fuse([faces[kept[0]]], fuzzy) if len(kept) == 1 else None))
            if attempts:
                dropped = [{"primitive": k, "type": items[k]["type"], "n_inliers": len(items[k]["inliers"]),
                            "why": f"{bad[k]} (fuzzy {fuzzy:.3g}, search of {calls} fuse tries)"} for k in sorted(bad)]
                break
    if not attempts and cell_result is not None:
        progress(4, 4, "done")
        return cell_result
    if not attempts:
        raise NodeError("reverse.brep: OCP General Fuse of the primitive faces failed at every fuzzy value, and "
                        "on every subset tried: " + "; ".join(failures[:6]))
    # a valid solid if any try gave one, else the valid shell with the fewest free edges
    shape, info, sub = min(attempts, key=lambda a: (not a[1]["is_solid"], not a[1]["is_valid"],
                                                    a[1]["free_edges"] + a[1]["multiple_edges"]))
    if cell_result is not None and not info["is_solid"]:  # a closed solid, if partly off the samples, beats a shell
        progress(4, 4, "done")
        return cell_result
    info["fuzzy_tried"] = [a[1]["fuzzy"] for a in attempts]
    info["fuse_failures"] = ([cell_failure] if cell_failure else []) + failures
    info["method"] = "fuse"
    info["dropped_primitives"] = dropped
    if dropped:
        info["n_primitives"] = len(items)
        info["why_not_solid"] = (info["why_not_solid"] + "; " if info["why_not_solid"] else "") + (
            f"{len(dropped)} primitive face(s) dropped because OCP General Fuse fails with them or ran out of budget: "
            + ", ".join(f"#{d['primitive']} {d['type']}" for d in dropped))
    progress(4, 4, "done")
    return shape, info


@node("reverse.brep", version="5", requires=("build123d",))
def brep(
    primitives: Primitives,
    samples: SurfaceSamples,
    *,
    margin: Annotated[float | None, Field(gt=0, description="how far each face is grown beyond its inliers before trimming, scene units; None: 4 % of the bbox diagonal")] = None,
    support_distance: Annotated[float | None, Field(gt=0, description="a fragment point is supported within this distance of an inlier, scene units; None: 3× the median sample spacing")] = None,
    min_support: Annotated[float, Field(gt=0, lt=1, description="share of a fragment's area that must be supported to keep it")] = 0.5,
    tolerance: Annotated[float | None, Field(gt=0, description="fuse and sewing tolerance, scene units; None: 1e-4 of the bbox diagonal")] = None,
    fuse_cpu_budget_s: Annotated[float | None, Field(gt=0, description="CPU seconds one OCP General Fuse may take (it runs in a forked process); over it counts as a failure, and the bisection fallback then has twice this in all, dropping the faces it could not fuse in time; None: unlimited, in-process")] = 30.0,
    cells: Annotated[bool, Field(description="first build the B-rep as the boundary of the inside cells of the faces' cell complex (closed by construction; nodes/reverse/cells.py), falling back to General Fuse + fragment selection when that gives no valid solid")] = True,
) -> BRep:
    """Build an analytic B-rep (one face per primitive region, edges from face/face intersections).

    info: is_solid, is_valid, n_faces, face_types (per fitted type), surface_types (OCP surface types of
    the result: analytic, never one face per triangle), free_edges, area (scene units²), why_not_solid
    (empty for a solid; else why only the sewn shell could be made), fuse_failures (each General Fuse that
    failed: fuzzy value, face count, OCP's answer), dropped_primitives ([{primitive, type, n_inliers, why}]:
    when General Fuse fails at every fuzzy value, the faces it fails on are found by bisection and left out,
    and the rest is fused and sewn). Empty primitives or NaN samples/params are an InputError.
    """
    if not primitives.items:
        raise InputError("reverse.brep: input 'primitives' is empty (no primitives); nothing to build a B-rep from")
    P = samples.points
    problems = []
    for name, arr in (("points", P), ("normals", samples.normals)):
        bad = int((~np.isfinite(np.asarray(arr, float))).any(1).sum()) if len(arr) else 0
        if bad:
            problems.append(f"input 'samples': {bad} of {len(arr)} {name} are NaN or infinite")
    for k, it in enumerate(primitives.items):
        vals = [(key, v) for key, v in (it.get("params") or {}).items() if isinstance(v, (int, float, list))]
        bad = [key for key, v in vals if not np.all(np.isfinite(np.asarray(v, float)))]
        if bad:
            problems.append(f"input 'primitives': primitive {k} ({it.get('type')}) has non-finite {', '.join(bad)}")
    if problems:
        raise InputError("reverse.brep: " + "; ".join(problems))
    if primitives.n_points and primitives.n_points != len(P):
        raise InputError(f"reverse.brep: Primitives were fitted on {primitives.n_points} samples, got {len(P)}")
    for k, it in enumerate(primitives.items):
        idx = np.asarray(it["inliers"], np.int64)
        if len(idx) < 3 or idx.min() < 0 or idx.max() >= len(P):
            raise InputError(f"reverse.brep: primitive {k} needs >= 3 inlier indices inside [0, {len(P)})")
    diag = float(np.linalg.norm(P.max(0) - P.min(0)))
    if support_distance is None:
        spacing = float(np.median(cKDTree(P).query(P, 2)[0][:, 1]))
        support_distance = 3 * spacing
    margin = margin if margin is not None else max(0.04 * diag, 3 * support_distance)
    tol = tolerance if tolerance is not None else 1e-4 * diag
    from OCP.TopoDS import TopoDS_Shape  # noqa: F401  (fail early with an ImportError if OCP is missing)
    import build123d as bd

    shape, info = assemble(primitives.items, P, samples.normals, margin=margin, support_distance=support_distance,
                           min_support=min_support, tolerance=tol, cpu_budget_s=fuse_cpu_budget_s, use_cells=cells)
    info.update(margin=margin, support_distance=support_distance, tolerance=tol)
    return BRep(bd.Shape.cast(shape), info)
