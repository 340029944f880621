"""Tessellation: CadModel (B-rep) -> Mesh with per-face CAD provenance (part, face id, surface type, params).

Each part is meshed by OCP's BRepMesh in its *local* frame (its location stripped) after clearing any old
triangulation, then moved by its location. So the same part geometry at another pose (robot arm joints)
gives identical triangles and connectivity, and a given model always gives the same mesh.
Vertices are welded per part through the shared edge polygons (``PolygonOnTriangulation``), so each
closed solid tessellates to a watertight mesh; parts never share vertices.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from splatbridge import InputError, NodeError, node, progress
from splatbridge.artifacts import CadModel, Mesh

DEFAULT_TOLERANCE_MM = 0.02  # chord deflection; with the angular limit keeps area/volume errors < 0.5 %
DEFAULT_ANGULAR_TOLERANCE = 0.1  # rad between neighbouring facet normals: volume error ~ θ²/6 ≈ 0.17 %
_WELD_EPS = 1e-9  # relative to the part's bbox diagonal: only merges copies of one point (cone apex, poles)


def _ocp_surface_info(face) -> dict:
    """{"type": SURFACE_TYPES entry, "params": {...}} of a TopoDS_Face, in the face's world frame."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.GeomAbs import GeomAbs_SurfaceType as T
    from OCP.TopAbs import TopAbs_REVERSED

    s = BRepAdaptor_Surface(face, True)
    t = s.GetType()
    rev = face.Orientation() == TopAbs_REVERSED

    def pt(p):
        return [p.X(), p.Y(), p.Z()]

    def ax(a):
        return {"origin": pt(a.Location()), "axis": pt(a.Direction())}

    if t == T.GeomAbs_Plane:
        pl = s.Plane()
        pos = pl.Position()
        n = np.cross(pt(pos.XDirection()), pt(pos.YDirection()))  # surface normal (also for indirect frames)
        if rev:
            n = -n
        return {"type": "plane", "params": {"origin": pt(pl.Location()), "normal": n.tolist()}}
    if t == T.GeomAbs_Cylinder:
        c = s.Cylinder()
        return {"type": "cylinder", "params": {**ax(c.Axis()), "radius": c.Radius()}}
    if t == T.GeomAbs_Cone:
        c = s.Cone()
        axis, semi = np.array(pt(c.Axis().Direction())), c.SemiAngle()
        if semi < 0:  # canonical form: axis points from the apex towards the opening, semi_angle > 0
            axis, semi = -axis, -semi
        return {"type": "cone", "params": {"origin": pt(c.Location()), "axis": axis.tolist(), "apex": pt(c.Apex()),
                                           "semi_angle": semi, "ref_radius": c.RefRadius()}}
    if t == T.GeomAbs_Sphere:
        c = s.Sphere()
        return {"type": "sphere", "params": {"center": pt(c.Location()), "radius": c.Radius()}}
    if t == T.GeomAbs_Torus:
        c = s.Torus()
        return {"type": "torus", "params": {"center": pt(c.Location()), "axis": pt(c.Axis().Direction()),
                                            "major_radius": c.MajorRadius(), "minor_radius": c.MinorRadius()}}
    if t in (T.GeomAbs_BSplineSurface, T.GeomAbs_BezierSurface):
        return {"type": "bspline", "params": {"u_degree": s.UDegree(), "v_degree": s.VDegree(),
                                              "n_poles_u": s.NbUPoles(), "n_poles_v": s.NbVPoles(),
                                              "rational": bool(s.IsURational() or s.IsVRational()),
                                              "kind": "bezier" if t == T.GeomAbs_BezierSurface else "bspline"}}
    return {"type": "other", "params": {"occ_type": str(t).split(".")[-1].removeprefix("GeomAbs_")}}


def _indexed(shape, kind):
    """TopTools_IndexedMapOfShape of sub-shapes of ``kind`` (deterministic order, 1-based)."""
    from OCP.TopExp import TopExp
    from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher

    m = IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher()
    TopExp.MapShapes_s(shape, kind, m)
    return m


def _trsf_matrix(loc) -> np.ndarray:
    t = loc.Transformation()
    return np.array([[t.Value(i, j) for j in range(1, 5)] for i in range(1, 4)])


def _weld(P: np.ndarray, N: np.ndarray, T: np.ndarray, TF: np.ndarray, link_keys: list, link_nodes: list):
    """Weld the per-face triangulations of one part: returns (V, VN, F, TF) with degenerate faces dropped."""
    # weld: nodes at the same place of the same edge polygon are one vertex; so are exact copies of a
    # point (degenerate edges: cone apex, sphere poles)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    ia, ib = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    if link_keys:
        keys, nodes = np.concatenate(link_keys), np.concatenate(link_nodes)
        _, first, inv = np.unique(keys, return_index=True, return_inverse=True)
        ia.append(nodes)
        ib.append(nodes[first][inv.reshape(-1)])
    diag = float(np.linalg.norm(P.max(0) - P.min(0))) or 1.0
    pairs = cKDTree(P).query_pairs(_WELD_EPS * diag, output_type="ndarray")
    if len(pairs):
        ia.append(pairs[:, 0].astype(np.int64))
        ib.append(pairs[:, 1].astype(np.int64))
    ia, ib = np.concatenate(ia), np.concatenate(ib)
    graph = coo_matrix((np.ones(len(ia)), (ia, ib)), shape=(len(P), len(P)))
    _, labels = connected_components(graph, directed=False)
    # number welded vertices in order of first appearance (deterministic)
    _, first_idx, inv = np.unique(labels, return_index=True, return_inverse=True)
    order = np.argsort(first_idx, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    inv = rank[inv.reshape(-1)]
    V = P[first_idx[order]]
    VN = np.zeros_like(V)
    np.add.at(VN, inv, N)
    VN /= np.maximum(np.linalg.norm(VN, axis=1, keepdims=True), 1e-300)
    F = inv[T]
    keep = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
    F, TF = F[keep], TF[keep]
    return V, VN, F, TF


def _mesh_part(shape, tolerance: float, angular_tolerance: float, where: str, memo: list | None = None):
    """Mesh one part. Returns (vertices (V,3), faces (F,3), normals (V,3), face_local_id (F,), local faces,
    their exact areas, location). ``memo`` reuses the local-frame mesh of an equal B-rep (planets, fingers)."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepLib import BRepLib_ToolTriangulatedShape
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.BRepTools import BRepTools
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_REVERSED
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS

    placement = _trsf_matrix(shape.Location())
    local = shape.Located(TopLoc_Location())
    for other, result in memo or ():
        if other.IsEqual(local):
            V, F, VN, TF, face_list, areas = result
            return (V @ placement[:, :3].T + placement[:, 3], F, VN @ placement[:, :3].T, TF, face_list,
                    areas, shape.Location())
    BRepTools.Clean_s(local)
    BRepMesh_IncrementalMesh(local, tolerance, False, angular_tolerance, False)
    fmap, emap = _indexed(local, TopAbs_FACE), _indexed(local, TopAbs_EDGE)

    pts, nrm, tris, tri_face = [], [], [], []
    link_keys, link_nodes = [], []  # (edge index, position along the edge polygon) -> global node id
    offset = 0
    face_list = []
    for fi in range(1, fmap.Extent() + 1):
        face = TopoDS.Face(fmap.FindKey(fi))
        face_list.append(face)
        loc = TopLoc_Location()
        tri = BRep_Tool.Triangulation_s(face, loc)
        if tri is None or tri.NbTriangles() == 0:
            raise NodeError(f"{where}: OCP produced no triangles for face {fi - 1} (tolerance {tolerance} mm)")
        BRepLib_ToolTriangulatedShape.ComputeNormals_s(face, tri)
        m = _trsf_matrix(loc)
        n = tri.NbNodes()
        p = np.array([tri.Node(i).Coord() for i in range(1, n + 1)])
        nn = np.array([tri.Normal(i).Coord() for i in range(1, n + 1)])
        p = p @ m[:, :3].T + m[:, 3]
        nn = nn @ m[:, :3].T
        t = np.array([tri.Triangle(i).Get() for i in range(1, tri.NbTriangles() + 1)], np.int64) - 1
        if face.Orientation() == TopAbs_REVERSED:
            t = t[:, ::-1]
            nn = -nn
        pts.append(p)
        nrm.append(nn)
        tris.append(t + offset)
        tri_face.append(np.full(len(t), fi - 1, np.int32))
        ex = TopExp_Explorer(face, TopAbs_EDGE)
        while ex.More():
            edge = TopoDS.Edge(ex.Current())
            ex.Next()
            poly = BRep_Tool.PolygonOnTriangulation_s(edge, tri, loc)
            if poly is None:
                continue
            k = poly.NbNodes()
            ids = np.array([poly.Node(j) for j in range(1, k + 1)], np.int64) - 1
            if poly.HasParameters():  # order along the edge, the same from both faces
                ids = ids[np.argsort([poly.Parameter(j) for j in range(1, k + 1)], kind="stable")]
            link_keys.append(emap.FindIndex(edge) * (1 << 32) + np.arange(k, dtype=np.int64))
            link_nodes.append(ids + offset)
        offset += n

    P = np.concatenate(pts)
    N = np.concatenate(nrm)
    T = np.concatenate(tris)
    TF = np.concatenate(tri_face)
    V, VN, F, TF = _weld(P, N, T, TF, link_keys, link_nodes)
    areas = [_face_area(f) for f in face_list]  # placement-invariant: computed once per B-rep
    if memo is not None:
        memo.append((local, (V, F, VN, TF, face_list, areas)))
    # move the part to its placement (rigid: normals rotate)
    V = V @ placement[:, :3].T + placement[:, 3]
    VN = VN @ placement[:, :3].T
    return V, F, VN, TF, face_list, areas, shape.Location()


def _face_area(face) -> float:
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    props = GProp_GProps()
    BRepGProp.SurfaceProperties_s(face, props)
    return float(props.Mass())


def tessellate(model: CadModel, tolerance: float = DEFAULT_TOLERANCE_MM,
               angular_tolerance: float = DEFAULT_ANGULAR_TOLERANCE) -> Mesh:
    """Tessellate every part of ``model``; see :func:`tessellate_node` for the output conventions."""
    if not model.parts:
        raise InputError(f"cad.tessellate: model '{model.name}' has no parts")
    if not (tolerance > 0 and angular_tolerance > 0):
        raise InputError(f"cad.tessellate: tolerance and angular_tolerance must be > 0, got {tolerance}, {angular_tolerance}")
    from OCP.TopoDS import TopoDS

    Vs, Fs, Ns, Cs, FP, FC, cad_faces = [], [], [], [], [], [], []
    nv = 0
    memo: list = []
    for pi, (part, label, color) in enumerate(zip(model.parts, model.labels, model.colors)):
        progress(pi, len(model.parts), f"tessellating {label}")
        shape = getattr(part, "wrapped", part)
        if shape is None or shape.IsNull():
            raise InputError(f"cad.tessellate: part {pi} '{label}' of '{model.name}' is an empty shape")
        V, F, VN, TF, faces, areas, loc = _mesh_part(shape, tolerance, angular_tolerance, f"cad.tessellate part '{label}'", memo)
        base = len(cad_faces)
        for f, area in zip(faces, areas):
            info = _ocp_surface_info(TopoDS.Face(f.Moved(loc)))
            cad_faces.append({"type": info["type"], "part": pi, "area": area, "params": info["params"]})
        Vs.append(V)
        Fs.append(F + nv)
        Ns.append(VN)
        rgba = np.array([*(np.clip(np.asarray(color[:3], float), 0, 1) * 255).round(), 255], np.uint8)
        Cs.append(np.tile(rgba, (len(V), 1)))
        FP.append(np.full(len(F), pi, np.int32))
        FC.append(TF + base)
        nv += len(V)
    progress(len(model.parts), len(model.parts), "tessellated")
    return Mesh(np.concatenate(Vs), np.concatenate(Fs), np.concatenate(Ns), np.concatenate(Cs),
                np.concatenate(FP), np.concatenate(FC), list(model.labels),
                [list(map(float, c[:3])) for c in model.colors], cad_faces, units=model.units, frame=model.frame)


@node("cad.tessellate", version="1")
def tessellate_node(
    cad: CadModel,
    *,
    tolerance: Annotated[float, Field(gt=0, le=100, description="linear chord deflection, mm")] = DEFAULT_TOLERANCE_MM,
    angular_tolerance: Annotated[float, Field(gt=0, le=1.5, description="max angle between neighbouring facet normals, rad")] = DEFAULT_ANGULAR_TOLERANCE,
) -> Mesh:
    """Triangulate a CAD assembly into a Mesh carrying the CAD ground truth for every triangle.

    face_part : (F,) int32 part index (order of ``cad.labels``); face_cad_id : (F,) int32 index into
    ``cad_faces``, whose entries are {"type": plane|cylinder|cone|sphere|torus|bspline|other, "part": int,
    "area": exact OCP face area mm², "params": surface parameters from OCP (origin/axis/radius/apex/
    semi_angle/center/major_radius/minor_radius..., world frame, mm, rad)}. Vertices welded per part
    (each closed part is watertight), vertex normals from the exact surface normals, colours per part.
    Deterministic: a part meshes the same wherever it is placed.
    """
    return tessellate(cad, tolerance=tolerance, angular_tolerance=angular_tolerance)
