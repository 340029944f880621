"""CAD test parts: primitive types against the OCP ground truth, B-rep rebuilt, STEP re-imported by build123d."""

import numpy as np
import pytest

from splatbridge.artifacts import BRep
from splatbridge.nodes.cad import build_template, tessellate
from splatbridge.nodes.evaluate.primitive_metrics import brep as evaluate_brep
from splatbridge.nodes.evaluate.primitive_metrics import primitives as evaluate_primitives
from splatbridge.nodes.reverse.brep import brep
from splatbridge.nodes.reverse.prefilter import mesh_samples
from splatbridge.nodes.reverse.primitives import primitives

PARTS = ["block_with_hole", "flanged_shaft", "capped_pin", "torus_ring", "cone"]
# CGAL's 1 % min_points would skip the flanged shaft's pin end (0.56 % of the area) and leave a hole
MIN_POINTS = 0.004


@pytest.fixture(scope="module", params=PARTS)
def part(request):
    mesh = tessellate(build_template(request.param))
    samples = mesh_samples(mesh, n=12000, seed=0)
    prim = primitives(samples, seed=0, min_points=MIN_POINTS)
    return request.param, mesh, samples, prim


def test_face_types_by_area(part):
    name, mesh, samples, prim = part
    m = evaluate_primitives(prim, samples, mesh)
    assert m["type_accuracy_area"] >= 0.95, (name, m.values)
    # radii and axes of the type-matched faces against the exact OCP values
    assert m["radius_err_pct_max"] < 1.0 or np.isnan(m["radius_err_pct_max"])
    assert m["axis_err_deg_max"] < 1.0


def test_brep_step_roundtrip(part, tmp_path):
    import build123d as bd

    name, mesh, samples, prim = part
    b = brep(prim, samples)
    assert b.info["is_valid"], b.info
    assert set(b.info["surface_types"]) <= {"plane", "cylinder", "cone", "sphere", "torus"}  # analytic faces
    assert b.info["n_faces"] <= 3 * len(prim.items)  # never one face per triangle
    b.save(tmp_path)
    back = BRep.load(tmp_path)
    shape = bd.import_step(str(tmp_path / "brep.step"))
    assert shape.is_valid
    true_area = sum(f["area"] for f in mesh.cad_faces)
    assert abs(shape.area - true_area) / true_area < 0.02, (name, shape.area, true_area, b.info["why_not_solid"])
    assert abs(back.shape.area - shape.area) < 1e-6 * true_area
    if b.info["is_solid"]:
        solids = shape.solids()
        assert len(solids) == 1
        vol = build_template(name).parts[0].volume
        assert abs(solids[0].volume - vol) / vol < 0.02
    m = evaluate_brep(b, mesh, n=4000)
    assert m["area_rel_err"] < 0.02
    # two independent samplings of one surface already differ by about the sample spacing
    spacing = np.sqrt(m["reference_area"] / 4000)
    assert m["chamfer_l1"] < 1.0 * spacing


def test_brep_reports_why_not_solid():
    """A part with one face missing cannot close: the sewn shell comes back with the reason."""
    mesh = tessellate(build_template("cone"))
    samples = mesh_samples(mesh, n=6000, seed=1)
    prim = primitives(samples, seed=0)
    prim.items = [max(prim.items, key=lambda it: it["n_inliers"])]  # drop the base disk
    b = brep(prim, samples, cells=False)  # General Fuse + fragment selection alone
    assert not b.info["is_solid"]
    assert "open" in b.info["why_not_solid"] and b.info["free_edges"] >= 1
    # the cell complex turns the samples no primitive holds (the base disk) into a face and closes it
    c = brep(prim, samples)
    assert c.info["is_solid"] and c.info["is_valid"] and c.info["free_edges"] == 0, c.info
    assert c.info["method"] == "cells" and c.info["n_leftover_faces"] >= 1
