"""reverse.primitives defaults follow the points (scale, spacing, noise); small faces survive; bad input."""

import warnings

import build123d as bd
import numpy as np
import pytest

from splatbridge import InputError
from splatbridge.artifacts import CadModel, Primitives, SurfaceSamples
from splatbridge.nodes.cad import tessellate
from splatbridge.nodes.cad.part_families import generate_part
from splatbridge.nodes.evaluate.primitive_metrics import primitives as evaluate_primitives
from splatbridge.nodes.reverse.prefilter import mesh_samples
from splatbridge.nodes.reverse.primitives import primitives, resolve_parameters

DEV_SEED = 99  # the benchmark's held-out seed is never used in tests


def _mesh(solid, name="part"):
    return tessellate(CadModel([solid], [name], [[0.6, 0.6, 0.6]], name=name))


@pytest.fixture(scope="module")
def countersunk():
    _, solid, _ = generate_part(DEV_SEED, 1)  # countersunk plate: planes, cylinders, cones
    mesh = _mesh(solid)
    return mesh, mesh_samples(mesh, n=8000, seed=0)


def _scaled(s: SurfaceSamples, k: float) -> SurfaceSamples:
    return SurfaceSamples(s.points * k, s.normals, s.part_id, s.face_id, s.spacing * k, None, s.part_names, s.units)


def test_same_primitives_in_mm_m_and_inch(countersunk):
    """Every default is a ratio of the points' own lengths: metres and inches give the millimetre result."""
    mesh, s = countersunk
    ref = primitives(s, seed=0)
    acc = evaluate_primitives(ref, s, mesh)["type_accuracy_area"]
    assert acc > 0.95
    for k in (1e-3, 1 / 25.4):
        e0, c0, m0, n0 = resolve_parameters(s.points, None, None, None, s.normals)
        e1, c1, m1, n1 = resolve_parameters(s.points * k, None, None, None, s.normals)
        np.testing.assert_allclose([e1, c1], [e0 * k, c0 * k], rtol=1e-9)
        assert (m1, n1) == (m0, n0)
        out = primitives(_scaled(s, k), seed=0)
        assert sorted(it["type"] for it in out.items) == sorted(it["type"] for it in ref.items)
        assert evaluate_primitives(out, _scaled(s, k), mesh)["type_accuracy_area"] == pytest.approx(acc, abs=0.01)


def test_small_holes_on_a_200mm_block_are_found():
    """Ø 4 mm holes on a 200 mm block hold ~0.1 % of the area each: min points must not drop them, and the
    curvature-adaptive sampling gives them more samples per area than the flat faces."""
    with bd.BuildPart() as bp:
        bd.Box(200, 120, 40)
        with bd.Locations(bp.faces().sort_by(bd.Axis.Z)[-1]):
            with bd.GridLocations(40, 40, 4, 2):
                bd.Hole(2.0, 10)
    mesh = _mesh(bp.part, "holes")
    s = mesh_samples(mesh, n=15000, seed=0)
    cad = mesh.face_cad_id[s.face_id]
    holes = [i for i, f in enumerate(mesh.cad_faces) if f["type"] == "cylinder"]
    assert len(holes) == 8
    area = np.array([f["area"] for f in mesh.cad_faces])
    density = np.bincount(cad, minlength=len(area)) / area
    flat = max(range(len(area)), key=lambda i: area[i])
    assert min(density[h] for h in holes) > 3 * density[flat]
    uniform = mesh_samples(mesh, n=15000, seed=0, samples_per_radian=0)
    du = np.bincount(mesh.face_cad_id[uniform.face_id], minlength=len(area)) / area
    assert max(du[h] for h in holes) < 2 * du[flat]
    prim = primitives(s, seed=0)
    rows = {r["face"]: r for r in evaluate_primitives(prim, s, mesh).tables["faces"]}
    assert [rows[h]["pred"] for h in holes] == ["cylinder"] * 8
    for h in holes:
        assert abs(prim.items[rows[h]["primitive"]]["params"]["radius"] - 2.0) < 0.05


def test_points_without_normals_are_estimated_and_said(countersunk):
    mesh, s = countersunk
    bare = SurfaceSamples(s.points, np.zeros_like(s.points), s.part_id, s.face_id)
    with pytest.warns(UserWarning, match="no normals.*estimated"):
        prim = primitives(bare, seed=0)
    assert evaluate_primitives(prim, bare, mesh)["type_accuracy_area"] > 0.9


def test_twenty_percent_outliers(countersunk):
    mesh, s = countersunk
    rng = np.random.default_rng(0)
    n_out = len(s.points) // 4  # 20 % of the result
    lo, hi = s.points.min(0), s.points.max(0)
    q = rng.uniform(lo, hi, (n_out, 3))
    qn = rng.normal(size=(n_out, 3))
    qn /= np.linalg.norm(qn, axis=1, keepdims=True)
    noisy = SurfaceSamples(np.r_[s.points, q], np.r_[s.normals, qn], np.r_[s.part_id, np.zeros(n_out, np.int32)],
                           np.r_[s.face_id, np.full(n_out, -1, np.int32)])
    prim = primitives(noisy, seed=0)
    inl = np.concatenate([it["inliers"] for it in prim.items])
    assert (inl >= len(s.points)).mean() < 0.02  # outliers stay out of the primitives
    n = len(s.points)  # score the surface samples (face ids of the mesh) with what the primitives hold of them
    kept = Primitives([{**it, "inliers": [i for i in it["inliers"] if i < n]} for it in prim.items], n_points=n)
    assert evaluate_primitives(kept, s, mesh)["type_accuracy_area"] > 0.9


def test_one_plane_gives_one_primitive():
    rng = np.random.default_rng(1)
    p = np.c_[rng.uniform(-50, 50, (3000, 2)), np.zeros(3000)]
    prim = primitives(SurfaceSamples(p, np.tile([0, 0, 1.0], (3000, 1))), seed=0)
    assert [it["type"] for it in prim.items] == ["plane"]
    assert prim.items[0]["n_inliers"] == 3000


def test_empty_and_degenerate_input_raise_clear_errors():
    with pytest.raises(InputError, match="empty"):
        primitives(SurfaceSamples(np.zeros((0, 3)), np.zeros((0, 3))))
    with pytest.raises(InputError, match="coincide"):
        primitives(SurfaceSamples(np.ones((50, 3)), np.tile([0, 0, 1.0], (50, 1))))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # oriented input: no estimation warning
        primitives(SurfaceSamples(np.c_[np.arange(40.0), np.arange(40.0) % 7, np.zeros(40)], np.tile([0, 0, 1.0], (40, 1))))
