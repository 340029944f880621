"""reverse.brep closes (issue 17 item 3): the cell complex of the grown primitive faces gives a valid solid
with no free edges whose surface covers the CAD surface; ground truth from the CAD solid (volume) and an
independent sampling of its tessellation (coverage). Parts are from the tuning half of the held-out
families (benchmarks/reverse.py, parts 0-15), never the held-out half."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from splatbridge.artifacts import CadModel
from splatbridge.nodes.cad import tessellate
from splatbridge.nodes.cad.part_families import generate_part
from splatbridge.nodes.evaluate.primitive_metrics import _shape_points, _tri_points
from splatbridge.nodes.reverse.brep import brep
from splatbridge.nodes.reverse.prefilter import mesh_samples
from splatbridge.nodes.reverse.primitives import primitives

SEED = 20261217  # benchmarks/reverse.py HELDOUT_SEED; only tuning-half indices below


@pytest.fixture(scope="module", params=[1, 3, 5])  # countersunk plate (cones, holes), slotted plate (tangent
# slot ends, a pocket crossing the slots: reverse.brep v4 gave no solid), revolved profile (torus, cones)
def part(request):
    name, solid, _ = generate_part(SEED, request.param)
    mesh = tessellate(CadModel([solid], [name], [[0.6, 0.6, 0.6]], name=name))
    samples = mesh_samples(mesh, n=12000, seed=0)
    return name, solid, mesh, samples, primitives(samples, seed=0)


def test_brep_is_a_closed_valid_solid_covering_the_cad_surface(part):
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps
    from OCP.ShapeAnalysis import ShapeAnalysis_FreeBounds
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_SOLID
    from OCP.TopExp import TopExp_Explorer

    name, solid, mesh, samples, prim = part
    b = brep(prim, samples)
    shape = b.shape.wrapped
    assert b.info["is_solid"] and b.info["free_edges"] == 0 and b.info["method"] == "cells", b.info
    # independent checks of the same claims: OCP's analyzer, a solid inside, no free boundary wires
    assert BRepCheck_Analyzer(shape).IsValid()
    exp = TopExp_Explorer(shape, TopAbs_SOLID)
    assert exp.More()
    fb = ShapeAnalysis_FreeBounds(shape)  # free boundaries, closed or open: none on a closed solid
    assert not TopExp_Explorer(fb.GetClosedWires(), TopAbs_EDGE).More() and not TopExp_Explorer(fb.GetOpenWires(), TopAbs_EDGE).More()
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, props)
    assert props.Mass() == pytest.approx(solid.volume, rel=0.03), name
    # coverage: CAD surface points within 0.5 % of the diagonal of the B-rep surface
    diag = float(np.linalg.norm(mesh.vertices.max(0) - mesh.vertices.min(0)))
    P, area = _shape_points(b.shape, 100000, 3)
    Q = _tri_points(mesh.vertices[mesh.faces], 10000, 4)
    d = cKDTree(P).query(Q)[0]
    assert (d < 0.005 * diag).mean() > 0.97, name
    assert area == pytest.approx(solid.area, rel=0.03), name
    assert set(b.info["face_types"]) <= {"plane", "cylinder", "cone", "sphere", "torus", "bspline"}


def test_cell_vote_labels_a_box_from_its_samples():
    """Six fitted planes of a box: one inside cell, the box itself (volume and area exact to the fit)."""
    import build123d as bd

    box = bd.Box(40, 30, 20)
    mesh = tessellate(CadModel([box], ["box"], [[0.6, 0.6, 0.6]], name="box"))
    samples = mesh_samples(mesh, n=4000, seed=0)
    prim = primitives(samples, seed=0)
    b = brep(prim, samples)
    assert b.info["is_solid"] and b.info["n_inside_cells"] == 1 and b.info["n_faces"] == 6, b.info
    assert b.info["volume"] == pytest.approx(40 * 30 * 20, rel=1e-3)
    assert b.info["area"] == pytest.approx(2 * (40 * 30 + 40 * 20 + 30 * 20), rel=1e-3)


def test_no_trusted_cell_try_retries_without_the_worst_fitting_primitive(monkeypatch):
    """When every cell try is untrusted (here: made so for the tries holding a bogus 7th primitive, a copy of a
    box plane with 1000x the others' RMS), one more try runs without the primitive of the largest RMS; its
    solid is the box, and info names the primitive dropped."""
    import build123d as bd

    from splatbridge.artifacts import Primitives
    from splatbridge.nodes.reverse import brep as brep_mod
    from splatbridge.nodes.reverse import cells as cells_mod

    box = bd.Box(40, 30, 20)
    mesh = tessellate(CadModel([box], ["box"], [[0.6, 0.6, 0.6]], name="box"))
    samples = mesh_samples(mesh, n=4000, seed=0)
    prim = primitives(samples, seed=0)
    assert len(prim.items) == 6
    bogus = dict(prim.items[0], rms=1000 * max(it["rms"] for it in prim.items) + 1.0)
    items = list(prim.items) + [bogus]
    real, seen = cells_mod.cell_brep_forked, []

    def forked(budget, faces, its, *a, **kw):
        shape, info = real(budget, faces, its, *a, **kw)
        seen.append(len(its))
        if len(its) == 7:
            info = dict(info, sample_cover=0.0)  # untrusted
        return shape, info

    monkeypatch.setattr(cells_mod, "cell_brep_forked", forked)
    b = brep(Primitives(items, n_points=prim.n_points, leftover=prim.leftover), samples)
    assert seen == [7] * len(brep_mod.CELL_TRIES) + [6]
    assert b.info["method"] == "cells" and b.info["is_solid"], b.info
    (d,) = b.info["dropped_primitives"]
    assert d["primitive"] == 6 and d["type"] == "plane"
    assert b.info["volume"] == pytest.approx(40 * 30 * 20, rel=1e-3)
