"""Tangent contacts for reverse.brep (issue 17): one pair search (cells.tangent_pairs) serves both the cell
complex and brep.tangent_cuts; the two sides of a thin wall (parallel, close, normals opposed) are no
tangent contact; a cylinder stopping short of a plane is not grown to it; the cell boundary drops dangling
wires and is made manifold. Synthetic samples and shapes with exact geometry as the reference."""

import numpy as np
import pytest

from splatbridge.nodes.reverse import brep as B
from splatbridge.nodes.reverse import cells as C


def _plane_item(X, n, idx):
    n = np.asarray(n, float)
    return {"type": "plane", "params": {"normal": n.tolist(), "d": float(-(n @ X[idx[0]]))}, "inliers": idx.tolist()}


def _fillet_on_floor(r=5.0, step=0.25):
    """The floor z = 0 (x < 0) and a quarter cylinder of radius r (axis along y at x = 0, z = r) tangent to
    it along the line x = 0, z = 0; outward normals; returns points, normals, items."""
    g = np.arange(-20, 0, step)
    y = np.arange(0, 10, step)
    F = np.array([(x, yy, 0.0) for x in g for yy in y])
    Fn = np.tile([0, 0, -1.0], (len(F), 1))
    t = np.arange(0, np.pi / 2, step / r)
    Cp = np.array([(r * np.sin(a), yy, r - r * np.cos(a)) for a in t for yy in y])
    Cn = np.array([(np.sin(a), 0.0, -np.cos(a)) for a in t for yy in y])
    P, N = np.r_[F, Cp], np.r_[Fn, Cn]
    fi, ci = np.arange(len(F)), np.arange(len(F), len(P))
    cyl = {"type": "cylinder", "params": {"point": [0.0, 0.0, r], "axis": [0.0, 1.0, 0.0], "radius": r},
           "inliers": ci.tolist()}
    return P, N, [_plane_item(P, [0, 0, -1.0], fi), cyl]


def test_fillet_is_a_tangent_pair_and_its_cut_passes_through_the_contact_line():
    P, N, items = _fillet_on_floor()
    pairs = C.tangent_pairs(items, P, N, 1.0)
    assert pairs == [(0, 1)]
    (a, b, ia, ib), = C.tangent_pairs(items, P, N, 1.0, contacts=True)
    assert (a, b) == (0, 1) and len(ia) == len(ib) > 3
    assert np.all(np.linalg.norm(P[ia] - P[ib], axis=1) <= 1.0)  # contacts within the reach
    cuts = B.tangent_cuts(items, P, N, 1.0)
    assert [c[0] for c in cuts] == [0, 1]  # one cut per side of the one pair
    (_, o, n), (_, o2, n2) = cuts
    assert np.allclose(o, o2) and np.allclose(n, -n2)
    assert abs(o[0]) < 0.5 and abs(o[2]) < 0.5  # at the contact line x = 0, z = 0 (sample step 0.25)
    assert abs(n[0]) > 0.95  # the cut plane separates floor (x < 0) from fillet (x > 0)
    assert n[0] > 0  # pointing away from primitive 0, the floor


def test_the_two_sides_of_a_thin_wall_are_no_tangent_pair():
    g = np.arange(0, 10, 0.25)
    top = np.array([(x, y, 1.0) for x in g for y in g])
    bot = top - [0, 0, 1.0]  # 1 unit below: within the reach, normals antiparallel (outward on both sides)
    P = np.r_[top, bot]
    N = np.r_[np.tile([0, 0, 1.0], (len(top), 1)), np.tile([0, 0, -1.0], (len(bot), 1))]
    items = [_plane_item(P, [0, 0, 1.0], np.arange(len(top))),
             _plane_item(P, [0, 0, -1.0], np.arange(len(top), len(P)))]
    assert C.tangent_pairs(items, P, N, 1.5) == []
    assert B.tangent_cuts(items, P, N, 1.5) == []
    N[len(top):] *= -1  # same orientation: two parallel sheets touching within reach count as tangent
    assert C.tangent_pairs(items, P, N, 1.5) == [(0, 1)]


def test_a_cylinder_is_grown_across_a_plane_it_touches_but_not_to_a_plane_at_a_step():
    """make_tangents_cross grows a fillet cylinder by delta past the floor it touches (D = r), but not one whose
    surface stops short of the plane (a slot end below a pocket's far wall, D - r = 0.6 within the reach of
    1.0): growing that one to the plane cut the slot off (slotted_plate_03)."""
    P, N, items = _fillet_on_floor(r=5.0)
    out, n = C.make_tangents_cross(items, P, N, 1.0, 0.05)
    assert n == 1 and out[1]["params"]["radius"] == pytest.approx(5.05)
    fi = np.asarray(items[0]["inliers"])
    P2 = P.copy()
    P2[fi, 2] -= 0.6  # the floor 0.6 below the cylinder's lowest line
    items2 = [_plane_item(P2, [0, 0, -1.0], fi), items[1]]
    assert C.tangent_pairs(items2, P2, N, 1.0) == [(0, 1)]  # near, normals agreeing: still a pair
    out, n = C.make_tangents_cross(items2, P2, N, 1.0, 0.05)
    assert n == 0 and out[1]["params"]["radius"] == 5.0


def test_open_wires_are_dropped_and_the_closed_ones_kept_shared():
    """A face carrying a dangling edge (what MakerVolume leaves where it drops a face lying inside a cell)
    comes back with its closed wires only, the same wire objects, its area unchanged and meshable."""
    from OCP.BRep import BRep_Builder
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakeWire
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.gp import gp_Dir, gp_Pln, gp_Pnt
    from OCP.TopoDS import TopoDS, TopoDS_Iterator

    face = BRepBuilderAPI_MakeFace(gp_Pln(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)), 0, 10, 0, 6).Face()
    face.Reverse()  # orientation must survive (BRep_Builder.Add composes it)
    dangling = BRepBuilderAPI_MakeWire(BRepBuilderAPI_MakeEdge(gp_Pnt(2, 3, 0), gp_Pnt(5, 3, 0)).Edge()).Wire()
    withd = face.EmptyCopied()
    b = BRep_Builder()
    it = TopoDS_Iterator(face)
    kept = []
    while it.More():
        b.Add(withd, it.Value())
        kept.append(it.Value())
        it.Next()
    b.Add(withd, dangling)
    withd = TopoDS.Face(withd)
    clean = C.drop_open_wires(withd)
    it, wires = TopoDS_Iterator(clean), []
    while it.More():
        wires.append(it.Value())
        it.Next()
    assert len(wires) == 1 and wires[0].IsSame(kept[0])
    assert clean.Orientation() == withd.Orientation()
    assert B._area(clean) == pytest.approx(60.0)
    BRepMesh_IncrementalMesh(clean, 0.5, False, 0.3, False)
    assert len(B.face_triangles(clean)) > 0
    assert C.drop_open_wires(face) is face  # nothing to drop: the same face


def test_a_small_cell_touching_the_solid_along_an_edge_is_relabelled():
    """Four cells round one edge (a box cut by x = 0 and y = 0), the 400 and the 4 unit³ ones inside,
    diagonal to each other: the boundary is non-manifold there (BRepCheck rejects it); make_manifold
    flips the small cell and the solid is the 10 x 10 x 4 box."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.gp import gp_Dir, gp_Pln, gp_Pnt

    h = 4.0
    cut = [BRepBuilderAPI_MakeFace(gp_Pln(gp_Pnt(0, 0, 0), gp_Dir(*d)), -20, 20, -20, 20).Face()
           for d in ((1, 0, 0), (0, 1, 0))]
    cells, _ = C.make_cells(C._box_faces((-1, -1, 0), (10, 10, h)) + cut, 1e-6)
    _, table, _ = C.label_cells(cells, np.array([[5.0, 5.0, h]]), np.array([[0, 0, 1.0]]), 0.1, 0.1)
    vols = np.array([C._volume(c) for c in cells])
    assert sorted(np.round(vols)) == [4, 40, 40, 400]
    inside = np.isin(np.round(vols), [400, 4])
    shape = C.boundary_solid(cells, inside, table, 1e-6)[0]
    assert not BRepCheck_Analyzer(shape).IsValid()  # two solids touching along an edge: one invalid shell
    fixed, flips = C.make_manifold(cells, inside, table)
    assert flips == 1 and fixed.sum() == 1 and fixed[np.argmax(vols)]
    shape = C.boundary_solid(cells, fixed, table, 1e-6)[0]
    assert BRepCheck_Analyzer(shape).IsValid() and C._volume(shape) == pytest.approx(10 * 10 * h)
