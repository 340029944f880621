"""reverse.primitives / reverse.prefilter on synthetic clouds with known truth (0.5 % noise, 20 % outliers)."""

import numpy as np
import pytest

from splatbridge import InputError
from splatbridge.artifacts import Primitives, SurfaceSamples
from splatbridge.nodes.reverse import shapes
from splatbridge.nodes.reverse.prefilter import prefilter
from splatbridge.nodes.reverse.primitives import primitives
from splatbridge.nodes.reverse.synthetic import primitive_cloud

KINDS = ["plane", "sphere", "cylinder", "cone", "torus"]


def _angle_deg(a, b):
    a, b = np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b)
    return float(np.degrees(np.arccos(np.clip(abs(a @ b), 0, 1))))


@pytest.fixture(scope="module", params=KINDS)
def fitted(request):
    samples, truth = primitive_cloud(request.param, 3000, noise=0.005, outliers=0.2, seed=3)
    return samples, truth, primitives(samples, seed=0)


def test_right_type_radius_axis(fitted):
    samples, truth, prim = fitted
    best = max(prim.items, key=lambda it: it["n_inliers"])
    on_surface = int((samples.face_id == 0).sum())
    assert best["type"] == truth["type"]
    assert best["n_inliers"] >= 0.85 * on_surface
    # the inliers are surface points, not outliers
    assert (samples.face_id[best["inliers"]] == 0).mean() > 0.98
    p = best["params"]
    axis = p.get("normal", p.get("axis"))
    if truth["type"] != "sphere":
        assert _angle_deg(axis, truth["axis"]) < 1.0
    key = {"sphere": "radius", "cylinder": "radius", "torus": "minor_radius"}.get(truth["type"])
    if key:
        assert abs(p[key] - truth[key if key != "minor_radius" else "minor_radius"]) / truth[key] < 0.01
    if truth["type"] == "torus":
        assert abs(p["major_radius"] - truth["major_radius"]) / truth["major_radius"] < 0.01
    if truth["type"] == "cone":
        assert abs(p["half_angle_deg"] - truth["half_angle_deg"]) < 1.0
        # apex on the true apex (the cloud's local origin), within 1 % of the diagonal
        assert np.linalg.norm(np.asarray(p["apex"]) - truth["center"]) < 0.01 * truth["diag"]
    if truth["type"] in ("sphere", "torus"):
        assert np.linalg.norm(np.asarray(p["center"]) - truth["center"]) < 0.01 * truth["diag"]
    # RMS is the noise level (σ = 0.5 % of the diagonal), not the ε bound
    assert best["rms"] < 0.008 * truth["diag"]


def test_no_spurious_primitives_from_outliers(fitted):
    samples, truth, prim = fitted
    extra = sum(it["n_inliers"] for it in prim.items) - max(it["n_inliers"] for it in prim.items)
    assert extra < 0.03 * len(samples)


def test_deterministic_and_serialisable(tmp_path):
    samples, _ = primitive_cloud("torus", 3000, seed=5)
    a, b = primitives(samples, seed=1), primitives(samples, seed=1)
    assert a.digest() == b.digest()
    a.save(tmp_path)
    back = Primitives.load(tmp_path)
    assert back.items[0]["type"] == "torus" and back.n_points == 3000
    assert sorted(back.leftover + [i for it in back.items for i in it["inliers"]]) == list(range(3000))


def test_noisy_torus_stable_across_seeds():
    """DESIGN §9: CGAL flips between 1.0 and 0.0 on a noisy torus; ours must not."""
    samples, truth = primitive_cloud("torus", 3000, noise=0.008, outliers=0.2, seed=11)
    for seed in range(2):
        best = max(primitives(samples, seed=seed).items, key=lambda it: it["n_inliers"])
        assert best["type"] == "torus"
        # σ is 7 % of the tube radius here: the radius stays within 6 %, the type never flips
        assert abs(best["params"]["minor_radius"] - truth["minor_radius"]) / truth["minor_radius"] < 0.06


def test_types_restriction_and_param_errors():
    samples, _ = primitive_cloud("cylinder", 2000, seed=2)
    only_planes = primitives(samples, types=["plane"])
    assert all(it["type"] == "plane" for it in only_planes.items)
    spec = primitives.__splatbridge__
    with pytest.raises(Exception, match="normal_threshold"):
        spec.validate_params({"normal_threshold": 1.5})
    with pytest.raises(Exception, match="types"):
        spec.validate_params({"types": ["ellipsoid"]})


def test_bad_samples_raise_input_error():
    with pytest.raises(InputError, match="at least"):
        primitives(SurfaceSamples(np.zeros((3, 3)), np.tile([0, 0, 1.0], (3, 1))))
    pts = np.random.default_rng(0).random((100, 3))
    with pytest.raises(InputError, match="unit length"):
        primitives(SurfaceSamples(pts, np.tile([0, 0, 2.0], (100, 1))))
    with pytest.raises(InputError, match="empty"):
        primitives(SurfaceSamples(np.zeros((0, 3)), np.zeros((0, 3))))


def test_distances_match_finite_geometry():
    """Analytic distances of each shape model against points built at a known offset along the normal."""
    rng = np.random.default_rng(0)
    for kind in KINDS:
        s, truth = primitive_cloud(kind, 400, noise=0.0, outliers=0.0, normal_noise_deg=0.0, seed=4)
        prim = primitives(s)
        it = prim.items[0]
        p = shapes.from_dict(it["type"], it["params"])
        off = rng.uniform(-0.02, 0.02, len(s.points)) * truth["diag"]
        n = shapes.surface_normals(it["type"], p, s.points)
        d, c = shapes.distances(it["type"], p[None], s.points + off[:, None] * n, s.normals)
        np.testing.assert_allclose(d[0], np.abs(off), atol=2e-3 * truth["diag"])
        assert c[0].min() > 0.999


def test_prefilter_removes_outliers_and_downsamples():
    samples, _ = primitive_cloud("sphere", 4000, noise=0.002, outliers=0.05, seed=1)
    out = prefilter(samples, k=12, std_ratio=1.0)
    kept_out = (out.face_id == -1).sum()
    assert kept_out < 0.3 * (samples.face_id == -1).sum()
    assert (out.face_id == 0).sum() > 0.9 * (samples.face_id == 0).sum()
    vox = 0.1
    ds = prefilter(samples, k=12, std_ratio=1.0, voxel=vox)
    q = out.points
    assert len(ds) == len(np.unique(np.floor((q - q.min(0)) / vox).astype(int), axis=0))
    with pytest.raises(InputError, match="more than k"):
        prefilter(SurfaceSamples(samples.points[:5], samples.normals[:5]), k=16)
