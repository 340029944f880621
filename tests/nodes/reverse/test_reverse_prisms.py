"""reverse.prisms: prismatic parts from a mesh -> one closed solid each (profile lines / arcs / B-spline runs, extruded)."""

import build123d as bd
import numpy as np
import pytest

from splatbridge import InputError, NodeError
from splatbridge.artifacts import CadModel, Mesh
from splatbridge.nodes.cad import gears, tessellate
from splatbridge.nodes.reverse.prisms import prisms


PIXEL = 1 / 700  # coarser than the default 1/2000: seconds, not tens of seconds


def _mesh(shapes, names):
    return tessellate(CadModel(list(shapes), list(names), [[0.6, 0.6, 0.6]] * len(shapes), name="t"))


def test_small_gear_is_one_closed_solid_with_bspline_flanks():
    # 12 teeth (cad.template planetary_gearbox's minimum); at 8-10 teeth the flanks' best arcs span > 60° and are
    # kept as cylinders (the solid is as valid and as close)
    z, m, w = 12, 2.0, 5.0
    gear = gears.external_gear(z, m, w, bore=3.0)
    b = prisms(_mesh([gear], ["gear"]), pixel=PIXEL)
    p, = b.info["parts"]
    assert p["built"] and p["is_valid"] and p["closed"] and b.info["is_solid"]
    # volume and area against the CAD solid (independent: build123d's exact B-rep)
    assert p["volume"] == pytest.approx(gear.volume, rel=0.01)
    assert p["area"] == pytest.approx(gear.area, rel=0.01)
    st = p["surface_types"]
    assert st.get("bspline", 0) == 2 * z  # every involute flank one B-spline face
    # the caps and every short radial flank below the base circle (1.8 mm, G1 into the involute: v4 left them
    # in the B-spline flank, 2 planes), and no stretch of involute near the tip taken for a plane
    assert st.get("plane", 0) == 2 + 2 * z
    assert st.get("cylinder", 0) == 2 * z + 1  # tips and roots (concentric with the bore) and the bore
    assert "extrusion" not in st and "other" not in st
    # its z teeth are found (the profile folded over them) about the bore's axis
    assert p["pattern"]["order"] == z
    assert np.linalg.norm(p["pattern"]["centre"]) < 0.01
    # ... and its outline is rebuilt as an involute gear's (v7): the CAD's own tip, root and base circles
    g, = p["gears"]
    r = gears.pitch_radius(z, m)
    assert g["teeth"] == z and g["differing_teeth"] == []
    assert g["tip_radius"] == pytest.approx(r + gears.ADDENDUM * m, abs=0.02)
    assert g["root_radius"] == pytest.approx(r - gears.DEDENDUM * m, abs=0.02)
    assert g["base_radius"] == pytest.approx(r * np.cos(gears.PRESSURE_ANGLE), abs=0.1)
    # ... and it is the ISO 53 gear of module 2 (v8), on the CAD's surface (no offset)
    assert "why" not in g["standard"] and g["standard"]["module"] == m, g["standard"]
    assert abs(g["standard"]["offset"]) < 0.01
    assert g["base_radius"] == pytest.approx(r * np.cos(gears.PRESSURE_ANGLE), abs=1e-4)
    assert p["heights"] == pytest.approx([0.0, w], abs=1e-6)
    assert abs(abs(p["axis"][2]) - 1) < 1e-9


def test_plate_with_hole_and_spline_edge():
    pts = [(0, 0), (30, 0), (30, 12), (22, 19), (12, 16), (0, 20)]  # the top edge a spline through 3 points
    edges = [bd.Edge.make_line(bd.Vector(*pts[i], 0), bd.Vector(*pts[i + 1], 0)) for i in range(2)]
    edges.append(bd.Edge.make_spline([bd.Vector(*q, 0) for q in pts[2:]]))
    edges.append(bd.Edge.make_line(bd.Vector(*pts[-1], 0), bd.Vector(*pts[0], 0)))
    hole = bd.Wire([bd.Edge.make_circle(4.0, bd.Plane.XY.offset(0).move(bd.Location((10, 8, 0))))])
    plate = bd.extrude(bd.Face(bd.Wire(edges), [hole]), 6.0).solids()[0]
    b = prisms(_mesh([plate], ["plate"]), pixel=PIXEL)
    p, = b.info["parts"]
    assert p["built"] and p["is_valid"] and p["closed"]
    assert p["volume"] == pytest.approx(plate.volume, rel=0.01)
    st = p["surface_types"]
    assert st.get("plane") == 2 + 3  # caps + the three straight sides
    # the hole (one full circle) and the spline edge: B-spline runs, or arcs spanning over 60° where it bends
    assert st.get("cylinder", 0) >= 1 and st.get("bspline", 0) >= 1
    assert b.info["n_faces"] == sum(st.values())


def test_non_prism_is_reported_and_prism_beside_it_built():
    cone = bd.Solid.make_cone(8, 3, 10)  # no two caps with a straight side between them
    block = bd.Pos(40, 0, 0) * bd.Box(10, 8, 4)
    b = prisms(_mesh([cone, block], ["cone", "block"]), pixel=PIXEL)
    by = {p["name"]: p for p in b.info["parts"]}
    assert by["block"]["built"] and by["block"]["closed"]
    assert by["block"]["volume"] == pytest.approx(320.0, rel=0.01)
    assert not by["cone"].get("built") and "normals along or across one axis" in by["cone"]["why"]
    assert b.info["is_solid"] is False and "cone" in b.info["why_not_solid"]
    with pytest.raises(NodeError, match="no part is a prism"):
        prisms(_mesh([cone], ["cone"]), pixel=PIXEL)


def test_touching_prisms_split_by_part_ids():
    """Two 10 x 10 x 5 blocks side by side as ONE closed surface (as an extracted mesh merges touching parts):
    the part ids alone separate them."""
    import trimesh

    tm = trimesh.creation.box((20, 10, 5))
    for _ in range(4):
        tm = tm.subdivide()
    C = tm.triangles_center
    mesh = Mesh(tm.vertices, tm.faces, face_part=(C[:, 0] > 0).astype(np.int32), part_names=["left", "right"])
    b = prisms(mesh, pixel=PIXEL)
    parts = b.info["parts"]
    assert [p["name"] for p in parts] == ["left", "right"]
    for p in parts:
        assert p["built"] and p["is_valid"] and p["closed"]
        assert p["volume"] == pytest.approx(500.0, rel=0.04)
    assert b.info["n_solids"] == 2


def test_bad_input():
    with pytest.raises(InputError, match="no triangles"):
        prisms(Mesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64)))
    V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], float)  # collinear: no area
    with pytest.raises(InputError, match="zero area"):
        prisms(Mesh(V, np.array([[0, 1, 2], [1, 2, 3]])))


def test_gmsh_reads_the_prisms_step(tmp_path):
    """A second kernel reads the compound of solids: one volume per part, our face count, the CAD's bbox."""
    from sbtest import gmsh_read

    pytest.importorskip("gmsh", reason="gmsh is in the test lock (requirements/lock.txt)")
    gear = gears.external_gear(12, 2.0, 5.0, bore=3.0)
    block = bd.Pos(40, 0, 0) * bd.Box(10, 8, 4)
    b = prisms(_mesh([gear, block], ["gear", "block"]), pixel=PIXEL)
    step = tmp_path / next(f for f in b.save(tmp_path) if f.endswith(".step"))
    g = gmsh_read(step)
    assert g["volumes"] == 2 and g["surfaces"] == b.info["n_faces"], (g, b.info["n_faces"])
    r_tip = gears.pitch_radius(12, 2.0) + 2.0
    np.testing.assert_allclose(g["bbox"], [-r_tip, -r_tip, -2, 45, r_tip, 5], atol=0.05)  # the box is centred


def test_profile_is_the_median_over_heights():
    """A 20 x 10 x 5 box whose side has a 0.8 mm dent in a thin band at mid-height only (an extraction defect
    that the mid-height slice alone would put through the whole extrusion): the profile is the median over
    slices at 11 heights, so the solid is the box again, six planes, within 0.3 % of its volume."""
    import trimesh

    tm = trimesh.creation.box((20, 10, 5))
    for _ in range(4):
        tm = tm.subdivide()
    V = np.array(tm.vertices)
    dent = (V[:, 0] > 9.99) & (np.abs(V[:, 2]) < 0.2) & (np.abs(V[:, 1]) < 3)
    assert dent.sum() >= 5
    V[dent, 0] -= 0.8
    b = prisms(Mesh(V, tm.faces), pixel=PIXEL)
    p, = b.info["parts"]
    assert p["built"] and p["is_valid"] and p["closed"]
    assert p["surface_types"] == {"plane": 6}, p["surface_types"]
    assert p["volume"] == pytest.approx(1000.0, rel=0.003)



def test_a_run_that_is_neither_line_nor_arc_within_the_noise_is_free_form():
    """A 4 mm run with a reproducible S-shaped wiggle (0.1 mm amplitude) plus 0.01 mm noise: within a 0.3 mm fit
    tolerance (one TSDF slice's scatter) it passes as a line; against the denoised profile's noise (line_rms
    0.03) it is neither a line nor an arc (None: free-form), while a straight run with that noise is a line."""
    from splatbridge.nodes.reverse.prisms import _fit_run

    rng = np.random.default_rng(5)
    x = np.linspace(0, 4, 80)
    wiggle = np.c_[x, 0.1 * np.sin(2 * np.pi * x / 4) + rng.normal(0, 0.01, len(x))]
    straight = np.c_[x, rng.normal(0, 0.01, len(x))]
    assert _fit_run(wiggle, 0.3, 1e3)[0] == "line"  # the tolerance alone
    assert _fit_run(wiggle, 0.3, 1e3, line_rms=0.03) is None
    assert _fit_run(straight, 0.3, 1e3, line_rms=0.03)[0] == "line"


def test_straight_stretch_joined_tangent_to_a_curve_is_a_plane():
    """A profile whose right side rises straight for 5 mm, then, tangent to it (G1), bends along a 50° arc of
    radius 6 (under the 60° span rule: free-form): region growing fits the stretch and the arc as one gently
    curved run, which the span rule leaves free-form (v4: 5 planes, the stretch lost to the B-spline). The
    stretch is its own plane (5 x 5 mm, normal +x) and the arc one B-spline face."""
    import math

    def v(x, y):
        return bd.Vector(x, y, 0)

    a = math.radians(50)
    end = v(14 + 6 * math.cos(a), 5 + 6 * math.sin(a))
    edges = [bd.Edge.make_line(v(0, 0), v(20, 0)), bd.Edge.make_line(v(20, 0), v(20, 5)),
             bd.Edge.make_three_point_arc(v(20, 5), v(14 + 6 * math.cos(a / 2), 5 + 6 * math.sin(a / 2)), end),
             bd.Edge.make_line(end, v(0, 13)), bd.Edge.make_line(v(0, 13), v(0, 0))]
    solid = bd.extrude(bd.Face(bd.Wire(edges)), 5.0).solids()[0]
    b = prisms(_mesh([solid], ["p"]), pixel=PIXEL)
    p, = b.info["parts"]
    assert p["built"] and p["is_valid"] and p["closed"]
    assert p["surface_types"] == {"bspline": 1, "plane": 6}, p["surface_types"]
    assert p["volume"] == pytest.approx(solid.volume, rel=0.005)
    right = [f for f in b.shape.faces() if f.geom_type == bd.GeomType.PLANE and f.normal_at().X > 0.99]
    assert len(right) == 1 and right[0].area == pytest.approx(25.0, rel=0.05), [f.area for f in right]
    assert right[0].bounding_box().max.Y == pytest.approx(5.0, abs=0.25)  # it ends where the arc starts
    assert "pattern" not in p  # no rotational symmetry: not folded (a 2-fold fold had averaged it with its turn)


def test_a_gear_outline_that_builds_no_solid_gives_way_to_the_segmentation(monkeypatch):
    """When the rebuilt gear outline cannot be extruded (here: it crosses itself), the part is still built from the
    segmentation of its measured loop, and says why its loop is not a gear."""
    import splatbridge.nodes.reverse.prisms as prisms_module
    from splatbridge.nodes.reverse import gear_teeth

    def crossing(t, P=None):
        Q, runs = gear_teeth.outline_runs(t, P)
        Q = Q.copy()
        i0, i1 = runs[3]["idx"]
        Q[i0 + 1:i1] *= -1  # a flank's inner points through the centre: the wire crosses the whole gear
        return Q, runs

    monkeypatch.setattr(prisms_module, "outline_runs", crossing)
    z = 12
    gear = gears.external_gear(z, 2.0, 5.0, bore=3.0)
    b = prisms(_mesh([gear], ["gear"]), pixel=PIXEL)
    p, = b.info["parts"]
    assert p["built"] and p["is_valid"] and p["closed"]
    assert "gears" not in p and p["not_gears"] == [{"loop": 0, "why": "its solid failed"}]
    assert any("(gear outlines)" in r for r in p["retries"])
    assert p["volume"] == pytest.approx(gear.volume, rel=0.01)


def test_a_fold_that_moves_the_profile_off_the_side_is_rejected(monkeypatch):
    """A fold that moves the profile off the part's side is not taken (the held-out bridge gearbox's ring, folded
    about a centre 0.84 mm off, kept 0.50 of its area on the side against 0.75 unfolded): here the folded field comes
    back shifted by 2 mm; the fold is rejected and the gear built from its unfolded profile."""
    import splatbridge.nodes.reverse.prisms as prisms_module

    real = prisms_module.fold_profile

    def shifted(f, lo, px, *args, **kwargs):
        g, info = real(f, lo, px, *args, **kwargs)
        return np.roll(g, int(round(2.0 / px)), axis=1), info

    monkeypatch.setattr(prisms_module, "fold_profile", shifted)
    z, m, w = 12, 2.0, 5.0
    gear = gears.external_gear(z, m, w, bore=3.0)
    b = prisms(_mesh([gear], ["gear"]), pixel=PIXEL)
    p, = b.info["parts"]
    assert p["pattern"]["order"] == z and "rejected" in p["pattern"], p["pattern"]
    share_unfolded, share_folded = p["pattern"]["side_share"]
    assert share_folded < 0.85 * share_unfolded
    assert "gears" not in p  # no gear fit on a rejected fold
    assert p["built"] and p["is_valid"] and p["closed"]
    assert p["volume"] == pytest.approx(gear.volume, rel=0.01)
