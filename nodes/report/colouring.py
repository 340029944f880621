"""Colouring geometry for people to look at: one colour per surface / primitive type, error colour maps,
per-vertex distance to a reference surface, per-face types from fitted primitives, and B-rep tessellation
by face type. Shared by the report figures (rendered with ``render.mesh``) and ``splatbridge view``, so a
type has the same colour in the browser and on the page.
"""

from __future__ import annotations

import numpy as np

from splatbridge.artifacts import Mesh, Primitives, SurfaceSamples

from .._triangles import closest_on_triangles

# surface types (Mesh.cad_faces / B-rep faces) and primitive types, plus "none" (no primitive explains it)
TYPE_ORDER = ("plane", "cylinder", "cone", "sphere", "torus", "bspline", "other", "none")
TYPE_COLOURS = {  # RGB in [0, 1]; Tableau 10 hues, so colour-blind readers still tell the main four apart
    "plane": (0.298, 0.471, 0.659),
    "cylinder": (0.961, 0.522, 0.094),
    "cone": (0.329, 0.635, 0.294),
    "sphere": (0.894, 0.341, 0.337),
    "torus": (0.698, 0.475, 0.635),
    "bspline": (0.933, 0.792, 0.231),
    "other": (0.45, 0.45, 0.45),
    "none": (0.82, 0.82, 0.82),
}
ERROR_CMAP = "viridis"  # perceptually uniform; the colour bar next to every error picture uses it too
ERROR_PERCENTILE = 98.0  # default top of the error scale: a few outliers must not wash out the rest
REFERENCE_SAMPLES = 200_000  # reference surface points for candidate triangles of the distance query
CANDIDATES = 16  # nearest reference samples whose triangles are tested exactly per query point


def type_index(types) -> np.ndarray:
    """(n,) type names -> (n,) int32 index into TYPE_ORDER (unknown names -> 'other')."""
    lut = {t: i for i, t in enumerate(TYPE_ORDER)}
    other = lut["other"]
    return np.array([lut.get(str(t) if t is not None else "none", other) for t in types], np.int32)


def type_colours(types) -> np.ndarray:
    """(n,) type names -> (n, 3) float RGB in [0, 1]."""
    pal = np.array([TYPE_COLOURS[t] for t in TYPE_ORDER])
    return pal[type_index(types)]


def error_colours(err: np.ndarray, vmax: float | None = None) -> tuple[np.ndarray, float]:
    """(n,) non-negative errors -> ((n, 3) float RGB, the scale's top). vmax default: the 98th percentile."""
    import matplotlib

    err = np.asarray(err, np.float64)
    if vmax is None:
        vmax = float(np.percentile(err, ERROR_PERCENTILE)) if err.size else 1.0
    vmax = max(float(vmax), 1e-12)
    rgb = matplotlib.colormaps[ERROR_CMAP](np.clip(err / vmax, 0.0, 1.0))[:, :3]
    return rgb, vmax


def surface_samples(mesh: Mesh, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted random points on ``mesh``: ((n, 3) float64 points, (n,) int64 face ids)."""
    tri = mesh.vertices[mesh.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    fid = rng.choice(len(area), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[fid]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0]), fid


def _point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance from points p to triangles (a, b, c), all (..., 3)."""
    return np.linalg.norm(p - closest_on_triangles(p, a, b, c), axis=-1)


def distance_to_surface(points: np.ndarray, reference: Mesh, *, n_samples: int = REFERENCE_SAMPLES,
                        seed: int = 0) -> np.ndarray:
    """(n,) float64 distance from each point to the ``reference`` surface, scene units.

    Candidate triangles are those of the ``CANDIDATES`` nearest of ``n_samples`` area-weighted reference
    points; the distance to each candidate is exact, so the result is the true point-to-surface distance
    wherever the closest triangle is among them (an upper bound elsewhere, off by at most the sample spacing).
    """
    from scipy.spatial import cKDTree

    n_samples = min(n_samples, max(20_000, 20 * len(reference.faces)))  # small meshes need few
    pts, fid = surface_samples(reference, n_samples, seed)
    # face centroids too, so a face that random sampling left bare is still a candidate
    pts = np.concatenate([pts, reference.vertices[reference.faces].mean(1)])
    fid = np.concatenate([fid, np.arange(len(reference.faces))])
    q = np.asarray(points, np.float64)
    k = min(CANDIDATES, len(pts))
    _, idx = cKDTree(pts).query(q, k=k)
    idx = idx.reshape(len(q), k)
    tri = reference.vertices[reference.faces[fid[idx]]]  # (n, k, 3, 3)
    d = _point_triangle_distance(q[:, None, :], tri[..., 0, :], tri[..., 1, :], tri[..., 2, :])
    return d.min(1)


def point_types(primitives: Primitives, n_points: int) -> np.ndarray:
    """(n_points,) object array: the type of the primitive each sample is an inlier of ('none' if none)."""
    out = np.full(n_points, "none", dtype=object)
    for it in primitives.items:
        ids = np.asarray(it.get("inliers", []), np.int64)
        ids = ids[(ids >= 0) & (ids < n_points)]
        out[ids] = it["type"]
    return out


def face_types_from_primitives(mesh: Mesh, samples: SurfaceSamples, primitives: Primitives) -> np.ndarray:
    """(F,) object array: per face of ``mesh``, the primitive type of the sample nearest its centroid."""
    from scipy.spatial import cKDTree

    labels = point_types(primitives, len(samples.points))
    centroids = mesh.vertices[mesh.faces].mean(1)
    _, idx = cKDTree(samples.points).query(centroids)
    return labels[idx]


def typed_mesh(mesh: Mesh, face_types) -> Mesh:
    """A copy of ``mesh`` whose parts are the types (face_part = TYPE_ORDER index, part_colors = TYPE_COLOURS),
    so ``render.mesh`` with ``color_source='part'`` paints each face by its type."""
    return Mesh(mesh.vertices, mesh.faces, mesh.vertex_normals, None, type_index(face_types), mesh.face_cad_id,
                list(TYPE_ORDER), [list(TYPE_COLOURS[t]) for t in TYPE_ORDER], mesh.cad_faces, mesh.units,
                mesh.frame)


def coloured_mesh(mesh: Mesh, vertex_rgb: np.ndarray) -> Mesh:
    """A copy of ``mesh`` with (V, 3) float RGB in [0, 1] as its vertex colours (one part, grey)."""
    rgba = np.concatenate([np.clip(vertex_rgb, 0, 1) * 255, np.full((len(vertex_rgb), 1), 255)], 1).round()
    return Mesh(mesh.vertices, mesh.faces, mesh.vertex_normals, rgba.astype(np.uint8), None, mesh.face_cad_id,
                ["mesh"], None, mesh.cad_faces, mesh.units, mesh.frame)


_OCP_TYPES = {"GeomAbs_Plane": "plane", "GeomAbs_Cylinder": "cylinder", "GeomAbs_Cone": "cone",
              "GeomAbs_Sphere": "sphere", "GeomAbs_Torus": "torus", "GeomAbs_BSplineSurface": "bspline",
              "GeomAbs_BezierSurface": "bspline"}


def brep_mesh(shape, *, relative_tolerance: float = 2e-3, units: str = "mm", frame: str = "z_up") -> Mesh:
    """Tessellate a B-rep shape (build123d or TopoDS) for display, one vertex set per B-rep face (not welded):
    face_cad_id = B-rep face index, ``cad_faces[i] = {"type": surface type}``. Chord tolerance =
    ``relative_tolerance`` x the bbox diagonal. OCP only (no build123d import: the viewer starts fast)."""
    from OCP.Bnd import Bnd_Box
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.BRepBndLib import BRepBndLib
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS

    s = getattr(shape, "wrapped", shape)
    box = Bnd_Box()
    BRepBndLib.Add_s(s, box)
    lo, hi = box.CornerMin(), box.CornerMax()
    diag = float(np.linalg.norm([hi.X() - lo.X(), hi.Y() - lo.Y(), hi.Z() - lo.Z()])) or 1.0
    BRepMesh_IncrementalMesh(s, relative_tolerance * diag, False, 0.3, True)
    Vs, Fs, ids, cad_faces, nv = [], [], [], [], 0
    exp = TopExp_Explorer(s, TopAbs_FACE)
    while exp.More():
        face = TopoDS.Face(exp.Current())
        exp.Next()
        kind = _OCP_TYPES.get(BRepAdaptor_Surface(face, True).GetType().name, "other")
        fi = len(cad_faces)
        cad_faces.append({"type": kind})
        loc = TopLoc_Location()
        tri = BRep_Tool.Triangulation_s(face, loc)
        if tri is None or tri.NbTriangles() == 0:
            continue
        tr = loc.Transformation()
        V = np.array([[p.X(), p.Y(), p.Z()] for p in (tri.Node(i).Transformed(tr) for i in range(1, tri.NbNodes() + 1))])
        F = np.array([tri.Triangle(i).Get() for i in range(1, tri.NbTriangles() + 1)], np.int64) - 1
        if face.Orientation() == TopAbs_REVERSED:
            F = F[:, ::-1]
        Vs.append(V)
        Fs.append(F + nv)
        ids.append(np.full(len(F), fi, np.int32))
        nv += len(V)
    if not Fs:
        from splatbridge import InputError

        raise InputError("B-rep tessellation produced no triangles (the shape has no faces)")
    return Mesh(np.concatenate(Vs), np.concatenate(Fs), face_cad_id=np.concatenate(ids), part_names=["brep"],
                cad_faces=cad_faces, units=units, frame=frame)


def confusion(rows: list[dict], *, weight: str = "area") -> tuple[list[str], list[str], np.ndarray]:
    """Type confusion from ``evaluate.primitives``' faces table (rows with 'type', 'pred', 'area'):
    (true types, predicted types incl. 'none', matrix [true, pred] of summed ``weight`` (or counts))."""
    true = [t for t in TYPE_ORDER if any(r.get("type") == t for r in rows)]
    pred = [t for t in TYPE_ORDER if any((r.get("pred") or "none") == t for r in rows)]
    m = np.zeros((len(true), len(pred)))
    for r in rows:
        if r.get("type") not in true:
            continue
        w = float(r.get(weight, 1.0)) if weight else 1.0
        m[true.index(r["type"]), pred.index(r.get("pred") or "none")] += w if np.isfinite(w) else 0.0
    return true, pred, m
