"""Closed B-reps from a cell complex: the primitive faces (grown by a margin) and a box around the samples
cut space into cells (OCP ``BOPAlgo_MakerVolume``); each cell is labelled inside or outside from the
oriented samples, and the boundary of the inside cells is the B-rep.

The boundary of a union of cells is closed by construction, so the result is a solid whenever the cells
could be built. A cell's label is the area-weighted vote of its faces: where a face lies on the samples
(within the support distance, normals agreeing within 60°), the cell's outward normal agrees with the
sample normals for an inside cell and opposes them for an outside cell. Cells with no supported face
(pieces cut off by overhanging margins) take the label of the neighbour they share the most unsupported
area with. Faces no primitive explains are not invented: the grown neighbours close the gap (a missed
chamfer becomes the sharp edge, a missed hole is filled), and what still leaks shows as faces on the box
(``info["box_area"]``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from . import brep as _brep


def _box_faces(lo, hi):
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.gp import gp_Pnt

    return _brep._faces_of(BRepPrimAPI_MakeBox(gp_Pnt(*map(float, lo)), gp_Pnt(*map(float, hi))).Shape())


def _subshapes(shape, kind):
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    cast = {"solid": TopoDS.Solid_s if hasattr(TopoDS, "Solid_s") else TopoDS.Solid,
            "shell": TopoDS.Shell_s if hasattr(TopoDS, "Shell_s") else TopoDS.Shell,
            "face": TopoDS.Face_s if hasattr(TopoDS, "Face_s") else TopoDS.Face}[kind]
    from OCP.TopAbs import TopAbs_FACE, TopAbs_SHELL, TopAbs_SOLID

    out, exp = [], TopExp_Explorer(shape, {"solid": TopAbs_SOLID, "shell": TopAbs_SHELL, "face": TopAbs_FACE}[kind])
    while exp.More():
        out.append(cast(exp.Current()))
        exp.Next()
    return out


def make_cells(faces: list, fuzzy: float):
    """(cells: list of solids, origin: {hash of a cell face: index of the argument face it comes from}) of
    OCP's MakerVolume over ``faces``; raises brep.FuseFailed when it does not finish."""
    from OCP.BOPAlgo import BOPAlgo_MakerVolume
    from OCP.collections import List_TopoDS_Shape as TopTools_ListOfShape

    args = TopTools_ListOfShape()
    for f in faces:
        args.Append(f)
    mv = BOPAlgo_MakerVolume()
    mv.SetArguments(args)
    mv.SetRunParallel(False)
    mv.SetIntersect(True)
    mv.SetAvoidInternalShapes(True)
    mv.SetFuzzyValue(fuzzy)
    try:
        mv.Perform()
    except RuntimeError as exc:
        raise _brep.FuseFailed(f"MakerVolume: {type(exc).__name__}: {exc}") from None
    if mv.HasErrors():
        raise _brep.FuseFailed("MakerVolume reported errors")
    origin = {}
    for k, f in enumerate(faces):
        imgs = list(mv.Modified(f)) or [f]
        for g in imgs:
            origin.setdefault(hash(g), k)
    cells = _subshapes(mv.Shape(), "solid")
    if not cells:
        raise _brep.FuseFailed("MakerVolume built no cell")
    return cells, origin


def _oriented_triangles(face, deflection=None):
    """(centroids, unit normals, areas) of a meshed face in its own orientation (REVERSED flips them). A face
    BRepMesh left without triangles because of dangling (open) wires is meshed again without them."""
    from OCP.TopAbs import TopAbs_REVERSED

    T = _brep.face_triangles(face)
    if not len(T) and deflection is not None:
        clean = drop_open_wires(face)
        if clean is not face:
            from OCP.BRepMesh import BRepMesh_IncrementalMesh

            BRepMesh_IncrementalMesh(clean, deflection, False, 0.3, False)
            T = _brep.face_triangles(clean)
    if not len(T):
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    a = 0.5 * np.linalg.norm(n, axis=1)
    n = n / np.maximum(2 * a, 1e-300)[:, None]
    if face.Orientation() == TopAbs_REVERSED:
        n = -n
    return T.mean(1), n, a


def label_cells(cells, points, normals, support_distance, deflection):
    """Inside/outside per cell and the face table {hash: dict(face, occ=[(cell, face as in the cell)],
    support=supported share of its area)}; returns (inside bool array, faces, votes)."""
    from OCP.BRepMesh import BRepMesh_IncrementalMesh

    tree = cKDTree(points)
    table: dict = {}
    votes = np.zeros(len(cells))
    area = np.zeros(len(cells))
    for ci, cell in enumerate(cells):
        BRepMesh_IncrementalMesh(cell, deflection, False, 0.3, False)
        vol = 0.0
        for f in _subshapes(cell, "face"):
            c, n, a = _oriented_triangles(f, deflection)
            vol += float((c * n).sum(1) @ a) / 3
            key = hash(f)
            ent = table.setdefault(key, {"face": f, "occ": [], "support": None, "area": float(a.sum())})
            ent["occ"].append((ci, f))
            if not len(a):
                continue
            d, j = tree.query(c, k=8, distance_upper_bound=support_distance)
            ok = np.isfinite(d)
            jj = np.where(ok, j, 0)
            off = np.abs(((points[jj] - c[:, None, :]) * n[:, None, :]).sum(2))  # distance along the normal
            off[~ok] = np.inf
            best = jj[np.arange(len(c)), np.argmin(off, 1)]
            has = ok.any(1)
            dot = (normals[best] * n).sum(1)
            sup = has & (np.abs(dot) > 0.5)
            votes[ci] += float((a * np.sign(dot) * sup).sum())
            area[ci] += float((a * sup).sum())  # supported area
            if ent["support"] is None:
                ent["support"] = float((a * sup).sum() / max(a.sum(), 1e-300))
        if vol < 0:  # triangles wound against the cell's orientation: flip this cell's vote
            votes[ci] = -votes[ci]
    for ent in table.values():
        ent["support"] = ent["support"] or 0.0
    # a cell is voted when its votes agree on at least 60/40 of its supported area
    label = np.where((area > 0) & (np.abs(votes) > 0.2 * area), np.sign(votes), 0.0)
    # unvoted cells: the label of the neighbour sharing the most unsupported area
    for _ in range(len(cells)):
        changed = False
        for ci in np.flatnonzero(label == 0):
            best, best_a = 0.0, 0.0
            for ent in table.values():
                cs = [o[0] for o in ent["occ"]]
                if ci in cs and len(cs) == 2 and ent["support"] < 0.5:
                    other = cs[1] if cs[0] == ci else cs[0]
                    if label[other] != 0 and ent["area"] > best_a:
                        best, best_a = label[other], ent["area"]
            if best:
                label[ci] = best
                changed = True
        if not changed:
            break
    return label > 0, table, votes


TANGENT_GROWTH = 0.1  # tangent curved faces are grown this share of the support distance past the contact
SPECK_VOLUME = 0.02  # a closed component under this share of the largest one's volume is dropped


def _edge_keys(face):
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer

    out, exp = [], TopExp_Explorer(face, TopAbs_EDGE)
    while exp.More():
        out.append(hash(exp.Current()))
        exp.Next()
    return out


def drop_open_wires(face):
    """``face`` without its open wires: a face grown past the part (a slot wall's margin inside the plate)
    lies inside one cell, and MakerVolume drops it but leaves its edges on the faces it crossed as open,
    dangling wires; BRepMesh then gives those faces no triangles (measured: slotted_plate_03, the top and
    bottom planes, so the trust check saw 43 % of the samples covered by a solid covering them all). The
    closed wires are kept as they are (same TShapes, so the edges stay shared with the neighbours)."""
    from OCP.BRep import BRep_Builder, BRep_Tool
    from OCP.TopoDS import TopoDS, TopoDS_Iterator

    it, wires, open_ = TopoDS_Iterator(face), [], 0  # orientation and location composed: Builder.Add undoes both
    while it.More():
        w = it.Value()
        if BRep_Tool.IsClosed_s(w):
            wires.append(w)
        else:
            open_ += 1
        it.Next()
    if not open_ or not wires:
        return face
    new, b = TopoDS.Face(face.EmptyCopied()), BRep_Builder()
    for w in wires:
        b.Add(new, w)
    return new


def _shells_of(faces: list):
    """Faces that share their edges exactly, grouped into connected shells (BRep_Builder, no sewing);
    returns (shells, free edge count)."""
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Shell

    parent = list(range(len(faces)))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    owner: dict = {}
    count: dict = {}
    for i, f in enumerate(faces):
        for e in _edge_keys(f):
            count[e] = count.get(e, 0) + 1
            if e in owner:
                parent[root(i)] = root(owner[e])
            else:
                owner[e] = i
    n_free = sum(1 for c in count.values() if c == 1)
    groups: dict = {}
    for i in range(len(faces)):
        groups.setdefault(root(i), []).append(faces[i])
    shells, b = [], BRep_Builder()
    for fs in sorted(groups.values(), key=len, reverse=True):
        sh = TopoDS_Shell()
        b.MakeShell(sh)
        for f in fs:
            b.Add(sh, f)
        sh.Closed(True)
        shells.append(sh)
    return shells, n_free


MANIFOLD_FLIPS = 12  # at most this many small cells are relabelled to make the boundary manifold
MANIFOLD_MAX_VOLUME = 0.02  # ... each under this share of the volume of all inside cells


def _boundary_faces(inside, table):
    used = {}
    for key, ent in table.items():
        ins = [f for ci, f in ent["occ"] if inside[ci]]
        if len(ins) == 1 and sum(inside[ci] for ci, _ in ent["occ"]) == 1:
            used[key] = ins[0]
    return used


def make_manifold(cells, inside, table):
    """Relabel small cells until no edge of the boundary is shared by more than two of its faces: where
    two inside cells touch only along an edge (a lens-shaped sliver at a tangent contact voted one way, its
    neighbours across the edge the other), the boundary is non-manifold there and BRepCheck rejects the
    solid (BRepCheck_InvalidMultiConnexity; measured: filleted_block_02, all faces valid, the solid not).
    Each step flips the smallest cell on a non-manifold edge, if it is under MANIFOLD_MAX_VOLUME of the
    inside volume. Returns (inside, number of flips)."""
    inside = inside.copy()
    vols = np.array([abs(_volume(c)) for c in cells])
    flips = 0
    for _ in range(MANIFOLD_FLIPS):
        used = _boundary_faces(inside, table)
        count, faces_of_edge = {}, {}
        for key in used:
            for e in set(_edge_keys(table[key]["face"])):
                count[e] = count.get(e, 0) + 1
                faces_of_edge.setdefault(e, []).append(key)
        bad = [e for e, c in count.items() if c > 2]
        if not bad:
            break
        cand = sorted({ci for e in bad for key in faces_of_edge[e] for ci, _ in table[key]["occ"]}, key=lambda c: vols[c])
        limit = MANIFOLD_MAX_VOLUME * max(float(vols[inside].sum()), 1e-300)
        cand = [c for c in cand if vols[c] < limit]
        if not cand:
            break
        inside[cand[0]] = not inside[cand[0]]
        flips += 1
    return inside, flips


def boundary_solid(cells, inside, table, tolerance):
    """The faces between inside and outside cells (as oriented in their inside cell; they share their edges
    exactly) as shells and solids; sewn at ``tolerance`` only when some edge is free. Returns (shape, free
    edges, n shells, faces used as {hash: face})."""
    from OCP.BRep import BRep_Builder
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeSolid, BRepBuilderAPI_Sewing
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.BRepLib import BRepLib
    from OCP.TopoDS import TopoDS_Compound

    used = _boundary_faces(inside, table)
    if not used:
        raise _brep.FuseFailed("no cell was labelled inside")
    used = {k: drop_open_wires(f) for k, f in used.items()}
    shells, n_free = _shells_of(list(used.values()))
    if n_free:
        sew = BRepBuilderAPI_Sewing(tolerance)
        for f in used.values():
            sew.Add(f)
        sew.Perform()
        n_free = sew.NbFreeEdges()
        shells = _subshapes(sew.SewedShape(), "shell")
    solids = []
    for sh in shells:
        ms = BRepBuilderAPI_MakeSolid(sh)
        if ms.IsDone():
            s = ms.Solid()
            BRepLib.OrientClosedSolid_s(s)
            if not BRepCheck_Analyzer(s).IsValid():
                from OCP.ShapeFix import ShapeFix_Shape

                fix = ShapeFix_Shape(s)
                fix.Perform()
                fixed = _subshapes(fix.Shape(), "solid")
                if len(fixed) == 1 and BRepCheck_Analyzer(fixed[0]).IsValid():
                    s = fixed[0]
            solids.append(s)
    # specks: components far smaller than the largest (slivers between near-coincident faces) are dropped
    vols = [abs(_volume(s)) for s in solids]
    keep = [k for k, v in enumerate(vols) if v >= SPECK_VOLUME * max(vols, default=0.0)]
    if solids and len(keep) < len(solids):
        drop = {hash(f) for k in range(len(solids)) if k not in keep for f in _subshapes(solids[k], "face")}
        used = {k: f for k, f in used.items() if k not in drop}
        solids, shells = [solids[k] for k in keep], [shells[k] for k in keep]
    if len(solids) == 1:
        return solids[0], n_free, len(shells), used
    comp, b = TopoDS_Compound(), BRep_Builder()
    b.MakeCompound(comp)
    for s in solids or shells:
        b.Add(comp, s)
    return comp, n_free, len(shells), used


def sample_cover(shape, points, reach, deflection, seed: int = 0, max_points: int = 400000) -> float:
    """Share of ``points`` within ``reach`` of the surface of ``shape`` (meshed at ``deflection``, then sampled
    area-uniformly at a spacing of reach / 3 with a fixed seed): a closed solid that lost part of the part
    (cells voted wrong, a wall closed over) covers few samples."""
    from OCP.BRepMesh import BRepMesh_IncrementalMesh

    BRepMesh_IncrementalMesh(shape, deflection, False, 0.3, False)
    T = [t for t in (_brep.face_triangles(f) for f in _subshapes(shape, "face")) if len(t)]
    if not T or not len(points):
        return 0.0
    T = np.concatenate(T)
    a = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    n = int(min(max_points, max(1000, a.sum() / (reach / 3) ** 2)))
    rng = np.random.default_rng(seed)
    k = rng.choice(len(T), n, p=a / a.sum())
    r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
    X = (1 - r1)[:, None] * T[k, 0] + (r1 * (1 - r2))[:, None] * T[k, 1] + (r1 * r2)[:, None] * T[k, 2]
    X = np.concatenate([X, T.reshape(-1, 3)])
    return float((cKDTree(X).query(points, distance_upper_bound=reach)[0] < reach).mean())


def _volume(shape) -> float:
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, props)
    return float(props.Mass())


def cell_brep(faces: list, items: list[dict], points, normals, *, support_distance, tolerance, fuzzy, margin,
              unify: bool = True, seal: bool = False, leftovers: bool = True,
              cross_tangents: bool = True, tangent_growth: float = None, seal_overlap: float | None = None):
    """The closed B-rep of ``faces`` (one per primitive in ``items``) by the cell complex; (shape, info)."""
    from OCP.BRepCheck import BRepCheck_Analyzer

    lo, hi = points.min(0) - 2 * margin, points.max(0) + 2 * margin
    n_grown = 0
    if cross_tangents:
        grown_items, n_grown = make_tangents_cross(items, points, normals, 2 * support_distance,
                                                   (TANGENT_GROWTH if tangent_growth is None else tangent_growth)
                                                   * support_distance)
        if n_grown:
            faces = list(faces)
            for k, it in enumerate(grown_items):
                if it["params"] != items[k]["params"]:
                    faces[k] = _brep.primitive_face(it, points[np.asarray(it["inliers"], np.int64)], margin)
            items = grown_items
    if leftovers:
        lf, li = leftover_faces(items, points, normals, support_distance)
        faces, items = list(faces) + lf, list(items) + li
    faces = list(faces)
    seals = seal_faces(items, points, normals, 2 * support_distance, margin, overlap=seal_overlap,
                       faces=faces) if seal else []
    box = _box_faces(lo, hi)
    cells, origin = make_cells(list(faces) + seals + box, fuzzy)
    inside, table, votes = label_cells(cells, points, normals, support_distance, max(margin / 8, 1e-6))
    inside, n_flips = make_manifold(cells, inside, table)
    shape, n_free, n_shells, used = boundary_solid(cells, inside, table, tolerance)
    n_box = len(faces) + len(seals)
    box_area = sum(_brep._area(f) for k, f in used.items() if origin.get(k, -1) >= n_box)
    seal_area = sum(_brep._area(f) for k, f in used.items() if len(faces) <= origin.get(k, -1) < n_box)
    unsupported = sum(_brep._area(f) for k, f in used.items() if table[k]["support"] < 0.5)
    solids = _subshapes(shape, "solid")
    if unify and solids:
        try:
            from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy
            from OCP.ShapeUpgrade import ShapeUpgrade_UnifySameDomain

            # on a copy: UnifySameDomain changes shared sub-shapes in place, so a result rejected as invalid
            # would leave the original invalid too (measured: thin_cup_06, a valid cell solid made invalid)
            u = ShapeUpgrade_UnifySameDomain(BRepBuilderAPI_Copy(shape).Shape(), True, True, False)
            u.Build()
            if BRepCheck_Analyzer(u.Shape()).IsValid():
                shape = u.Shape()
        except RuntimeError:
            pass
    from OCP.BRepTools import BRepTools

    cover = sample_cover(shape, points, support_distance, max(margin / 8, 1e-6))
    BRepTools.Clean_s(shape)  # drop the coarse labelling mesh: whoever meshes the result picks its own deflection
    valid = bool(BRepCheck_Analyzer(shape).IsValid())
    solids = _subshapes(shape, "solid")
    is_solid = valid and n_free == 0 and len(solids) >= 1 and len(solids) == n_shells
    types = [_brep._surface_type(f) for f in _brep._faces_of(shape)]
    areas = [_brep._area(f) for f in _brep._faces_of(shape)]
    per_type = {}
    for t, a in zip(types, areas):
        c, s = per_type.get(t, (0, 0.0))
        per_type[t] = (c + 1, s + a)
    prim_used = sorted({origin[k] for k in used if k in origin and origin[k] < n_box})
    info = {
        "method": "cells", "is_solid": bool(is_solid), "is_valid": valid, "n_faces": len(types),
        "n_solids": len(solids), "n_cells": len(cells), "n_inside_cells": int(inside.sum()),
        "n_primitives": len(items), "primitives_used": len(prim_used),
        "n_tangent_grown": n_grown, "n_manifold_flips": n_flips, "n_leftover_faces": sum(1 for it in items if it.get("leftover")),
        "face_types": {t: int(c) for t, (c, _) in sorted(per_type.items())},
        "face_type_areas": {t: float(a) for t, (_, a) in sorted(per_type.items())},
        "surface_types": sorted(per_type), "fuzzy": fuzzy, "free_edges": int(n_free), "multiple_edges": 0,
        "n_shells": n_shells, "area": float(sum(areas)), "volume": _volume(shape) if solids else 0.0,
        "sample_cover": cover, "box_area": float(box_area), "n_seals": len(seals), "seal_area": float(seal_area), "unsupported_area": float(unsupported),
        "why_not_solid": "" if is_solid else (
            f"cell boundary: {n_free} free edge(s), {n_shells} shell(s), {len(solids)} solid(s), "
            f"BRepCheck {'valid' if valid else 'invalid'}"),
        "n_fragments_dropped": 0,
    }
    return shape, info


def cell_brep_forked(cpu_budget_s, *args, **kw):
    """cell_brep in a forked child limited to ``cpu_budget_s`` CPU seconds (None: in process)."""
    if cpu_budget_s is None:
        return cell_brep(*args, **kw)
    return _brep.run_forked(lambda: cell_brep(*args, **kw), cpu_budget_s)


def seal_faces(items, points, normals, reach, margin, curved_only: bool = True, overlap: float | None = None,
               faces: list | None = None):
    """Planar faces that seal tangent contacts: where two primitives touch instead of crossing (fillets,
    caps), their grown faces leave a slit or cross at random; a wall in the separating plane of
    ``brep.tangent_cuts`` (through the contact, across both surfaces) closes it. It spans the contact
    region of the two primitives plus ``margin``."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.gp import gp_Pln

    out = []
    cuts = _brep.tangent_cuts(items, points, normals, reach)
    for (a, o, nrm), (b, _, _) in zip(cuts[0::2], cuts[1::2]):
        if curved_only and "plane" in (items[a]["type"], items[b]["type"]):
            continue  # a curved face on a plane is grown to cross it instead (make_tangents_cross)
        X = points[np.r_[np.asarray(items[a]["inliers"], np.int64), np.asarray(items[b]["inliers"], np.int64)]]
        near = X[np.abs((X - o) @ nrm) < 2 * reach]
        if len(near) < 3:
            continue
        x, y, w = _brep._frame(nrm)
        uv = np.c_[(near - o) @ x, (near - o) @ y]
        lo, hi = uv.min(0) - margin, uv.max(0) + margin
        out.append(BRepBuilderAPI_MakeFace(gp_Pln(_brep._ax3(o, w, x)), lo[0], hi[0], lo[1], hi[1]).Face())
        if overlap is not None and faces is not None:  # the two faces end just past the seal instead of running
            size = 4 * float(np.linalg.norm(np.ptp(points, 0))) + 4 * margin  # on side by side (near-coincident)
            faces[a] = _brep._cut_face(faces[a], o + overlap * nrm, nrm, size)
            faces[b] = _brep._cut_face(faces[b], o - overlap * nrm, -nrm, size)
    return out


def leftover_faces(items, points, normals, support_distance, min_cluster: int = 12):
    """Faces for the samples no primitive holds (flat bottoms of small blind holes, missed bands): each
    connected cluster becomes a plane when it is flat within a third of the support distance, else a
    cubic B-spline patch (nurbs.fit_patch) when that fits within the support distance; grown by a pad so
    that the walls around it cross it. Returns (faces, items) with the items in reverse.nurbs' format."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.gp import gp_Pln

    from . import nurbs

    held = np.zeros(len(points), bool)
    for it in items:
        held[np.asarray(it["inliers"], np.int64)] = True
    left = np.flatnonzero(~held)
    faces, extra = [], []
    for cl in nurbs._clusters(points, left, 2 * support_distance):
        if len(cl) < 3:
            break
        X = points[cl]
        o = X.mean(0)
        _, sv, vt = np.linalg.svd(X - o, full_matrices=False)
        if len(cl) < min_cluster:  # too few for a fit: a plane of their mean normal when the normals agree
            m = normals[cl].mean(0)
            if np.linalg.norm(m) < 0.95:
                continue
            vt = np.array(_brep._frame(m / np.linalg.norm(m))).reshape(3, 3)[[0, 1, 2]]
        h = (X - o) @ vt[2]
        uv = np.c_[(X - o) @ vt[0], (X - o) @ vt[1]]
        ext = float(np.ptp(uv, 0).max())
        pad = max(2 * support_distance, 0.25 * ext)
        if np.sqrt((h ** 2).mean()) < support_distance / 3:
            x, y, w = _brep._frame(vt[2], vt[0])
            uv = np.c_[(X - o) @ x, (X - o) @ y]
            lo, hi = uv.min(0) - pad, uv.max(0) + pad
            faces.append(BRepBuilderAPI_MakeFace(gp_Pln(_brep._ax3(o, w, x)), lo[0], hi[0], lo[1], hi[1]).Face())
            d = float(-(w @ o))
            extra.append({"type": "plane", "params": {"normal": w.tolist(), "d": d}, "inliers": np.sort(cl).tolist(),
                          "n_inliers": int(len(cl)), "rms": float(np.sqrt((h ** 2).mean())), "leftover": True})
            continue
        n_ctrl = 4 if len(cl) < 100 else 6
        fit = nurbs.fit_patch(X, n_ctrl, 1e-3)
        if fit["rms"] > support_distance:
            continue
        it = {"type": "bspline", "params": fit["params"], "inliers": np.sort(cl).tolist(), "n_inliers": int(len(cl)),
              "rms": fit["rms"], "max_err": fit["max_err"], "leftover": True}
        try:
            faces.append(nurbs.bspline_face(it))
        except (RuntimeError, ValueError):
            continue
        extra.append(it)
    return faces, extra


def tangent_pairs(items, points, normals, reach, cos_min: float = 0.97, contacts: bool = False):
    """Pairs (a, b) of primitives whose inliers come within ``reach`` with agreeing normals (they touch
    tangentially: fillets, slot ends, caps). With ``contacts``: (a, b, ia, ib), ia the indices of a's
    inliers within ``reach`` of b's and ib their nearest inliers of b."""
    idx = [np.asarray(it["inliers"], np.int64) for it in items]
    trees = [cKDTree(points[i]) for i in idx]
    out = []
    for a in range(len(items)):
        for b in range(a + 1, len(items)):
            d, j = trees[b].query(points[idx[a]], distance_upper_bound=reach)
            near = np.isfinite(d)
            if near.sum() < 3:
                continue
            ia, ib = idx[a][near], idx[b][j[near]]
            if (normals[ia] * normals[ib]).sum(1).mean() >= cos_min:  # signed: the two sides of a thin wall face
                # each other with opposite normals; they are no tangent contact
                out.append((a, b, ia, ib) if contacts else (a, b))
    return out


def make_tangents_cross(items, points, normals, reach, delta):
    """Copies of ``items`` where each curved primitive that touches a plane (or a coaxial cylinder)
    tangentially is grown by ``delta`` past the contact (radius of a cylinder or sphere parallel to the
    plane, minor radius of a torus), so the two faces cross along two close curves instead of missing each
    other by the fit error: the cells then close there. Only a surface that reaches the plane within ``reach``
    is grown: samples near each other at a step (a slot end below a pocket's far wall) are no contact, and
    growing the cylinder to that wall cut the slot off (slotted_plate_03). Returns (items, number grown)."""
    from . import shapes

    out = [dict(it, params=dict(it["params"])) for it in items]
    grown = 0
    for a, b in tangent_pairs(items, points, normals, reach):
        for p, c in ((a, b), (b, a)):
            tp, tc = out[p]["type"], out[c]["type"]
            if tp != "plane" or tc not in ("cylinder", "sphere", "torus"):
                continue
            pl = shapes.from_dict("plane", out[p]["params"])
            n, d = pl[:3] / np.linalg.norm(pl[:3]), pl[3] / np.linalg.norm(pl[:3])
            q = out[c]["params"]
            if tc == "cylinder":
                ax = np.asarray(q["axis"], float) / np.linalg.norm(q["axis"])
                if abs(ax @ n) > 0.05:
                    continue
                D = abs(n @ np.asarray(q["point"], float) + d)
                if D > 0.5 * q["radius"] and D - reach / 4 < q["radius"] < D + delta:
                    q["radius"] = float(D + delta)
                    grown += 1
            elif tc == "sphere":
                D = abs(n @ np.asarray(q["center"], float) + d)
                if D > 0.5 * q["radius"] and D - reach / 4 < q["radius"] < D + delta:
                    q["radius"] = float(D + delta)
                    grown += 1
            else:
                ax = np.asarray(q["axis"], float) / np.linalg.norm(q["axis"])
                if abs(abs(ax @ n) - 1) > 0.003:
                    continue
                D = abs(n @ np.asarray(q["center"], float) + d)
                if D > 0.5 * q["minor_radius"] and D - reach / 4 < q["minor_radius"] < D + delta:
                    q["minor_radius"] = float(D + delta)
                    grown += 1
    return out, grown
