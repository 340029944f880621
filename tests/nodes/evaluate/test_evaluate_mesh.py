"""evaluate.mesh against independent computations: brute-force distances, closed-form F-scores, trimesh."""

import numpy as np
import pytest
import trimesh
from scipy.spatial.distance import cdist

from splatbridge import InputError
from splatbridge.artifacts import Mesh
from splatbridge.nodes.evaluate.mesh_metrics import evaluate_mesh, point_to_surface, sample_surface, topology


def _mesh(tm, **kw):
    return Mesh(tm.vertices, tm.faces, **kw)


def test_chamfer_matches_brute_force_distances():
    a = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    b = trimesh.creation.icosphere(subdivisions=3, radius=1.2)
    n, seed = 1500, 7
    m = evaluate_mesh(_mesh(a), _mesh(b), n_samples=n, seed=seed, quality=False)
    rng = np.random.default_rng(seed)  # the same draws, distances by brute force (no KD-tree)
    p, _ = sample_surface(a.vertices, a.faces, n, rng)
    g, _ = sample_surface(b.vertices, b.faces, n, rng)
    D = cdist(p, g)
    acc, comp = D.min(1), D.min(0)
    assert m["accuracy"] == pytest.approx(acc.mean(), rel=1e-12)
    assert m["completeness"] == pytest.approx(comp.mean(), rel=1e-12)
    assert m["chamfer_l1"] == pytest.approx(0.5 * (acc.mean() + comp.mean()), rel=1e-12)
    assert m["chamfer_sq_sum"] == pytest.approx((acc**2).mean() + (comp**2).mean(), rel=1e-12)
    diag = np.linalg.norm(b.bounds[1] - b.bounds[0])
    prec, rec = (acc < 0.01 * diag).mean(), (comp < 0.01 * diag).mean()
    assert m["fscore_1pct"] == pytest.approx(2 * prec * rec / (prec + rec) if prec + rec else 0.0)
    # same seed, same numbers
    assert evaluate_mesh(_mesh(a), _mesh(b), n_samples=n, seed=seed, quality=False).values == m.values


def test_samples_are_area_uniform_on_a_sphere():
    s = trimesh.creation.icosphere(subdivisions=4)
    p, _ = sample_surface(s.vertices, s.faces, 40000, np.random.default_rng(0))
    # on a sphere z is uniform in [-1, 1] (Archimedes)
    hist, _ = np.histogram(p[:, 2], bins=10, range=(-1, 1))
    assert np.abs(hist / 4000 - 1).max() < 0.06


def test_fscore_two_spheres_closed_form():
    ref = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    diag = np.linalg.norm(ref.bounds[1] - ref.bounds[0])  # 2 sqrt(3)
    # concentric radii 1 and 1.012: every distance is 0.012 (0.35 % of the diagonal)
    outer = trimesh.creation.icosphere(subdivisions=5, radius=1.012)
    m = evaluate_mesh(_mesh(outer), _mesh(ref), n_samples=60000, seed=0, tau_fractions=[0.01, 0.0025], quality=False)
    assert m["fscore_1pct"] == 1.0
    assert m["fscore_0p25pct"] == 0.0
    # point-to-point: >= the 0.012 gap, plus at most ~the sample spacing (mean NN 0.5/sqrt(density) = 0.007)
    assert 0.012 <= m["chamfer_l1"] <= np.hypot(0.012, 0.0072) * 1.1
    # same radius, centres 0.05 apart: distance from a point at polar cos u to the other sphere is
    # |sqrt(1 + d^2 - 2 d u) - 1|, u uniform in [-1, 1] => P(dist < tau) in closed form
    d, tau = 0.05, 0.01 * diag
    lo = (1 + d * d - (1 + tau) ** 2) / (2 * d)
    hi = (1 + d * d - (1 - tau) ** 2) / (2 * d)
    frac = (np.clip(hi, -1, 1) - np.clip(lo, -1, 1)) / 2
    shifted = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    shifted.apply_translation([0, 0, d])
    m = evaluate_mesh(_mesh(shifted), _mesh(ref), n_samples=100000, seed=1, tau_fractions=[0.01], quality=False)
    # nearest-sample distances slightly exceed point-to-surface ones (spacing 0.006 vs tau 0.035)
    assert m["precision_1pct"] == pytest.approx(frac, abs=0.02)
    assert m["recall_1pct"] == pytest.approx(frac, abs=0.02)
    assert m["fscore_1pct"] == pytest.approx(frac, abs=0.02)
    assert m["normal_consistency"] > 0.99
    # point-to-surface: exact distances, so the closed form holds to the faceting error (sagitta ~1e-4)
    assert m["precision_1pct_p2s"] == pytest.approx(frac, abs=0.005)
    assert m["recall_1pct_p2s"] == pytest.approx(frac, abs=0.005)


def test_point_to_surface_matches_trimesh_and_has_no_floor():
    a = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    a.apply_translation([500.0, -200.0, 30.0])  # far from the origin: float32 BVH, float64 distances
    rng = np.random.default_rng(3)
    pts = a.bounds[0] - 0.5 + rng.random((3000, 3)) * (np.ptp(a.bounds, 0) + 1.0)
    d = point_to_surface(pts, a.vertices, a.faces)
    _, ref, _ = trimesh.proximity.closest_point(a, pts)
    assert np.abs(d - ref).max() < 1e-4
    # a mesh against itself: the sample-to-sample Chamfer sits at its sampling floor, point-to-surface at ~0
    s = trimesh.creation.icosphere(subdivisions=3)
    m = evaluate_mesh(_mesh(s), _mesh(s), n_samples=20000, quality=False)
    assert m["chamfer_l1_rel"] > 1e-3
    assert m["chamfer_l1_rel_p2s"] < 1e-6 and m["fscore_0p5pct_p2s"] == 1.0
    # concentric radii 1 and 1.012 with the same tessellation: every p2s distance lies near 0.012
    outer = trimesh.creation.icosphere(subdivisions=3, radius=1.012)
    m = evaluate_mesh(_mesh(outer), _mesh(s), n_samples=20000, quality=False)
    assert m["accuracy_p2s"] == pytest.approx(0.012, rel=0.05) and m["completeness_p2s"] == pytest.approx(0.012, rel=0.05)
    assert m["chamfer_l1_p2s"] < m["chamfer_l1"]


@pytest.mark.parametrize("case", ["closed", "hole", "fin", "flipped", "torus"])
def test_topology_agrees_with_trimesh(case):
    tm = trimesh.creation.icosphere(subdivisions=2)
    if case == "hole":
        tm = trimesh.Trimesh(tm.vertices, tm.faces[1:], process=False)
    elif case == "fin":  # a third face on an existing edge
        a, b = tm.faces[0, :2]
        V = np.vstack([tm.vertices, [[2.0, 0, 0]]])
        tm = trimesh.Trimesh(V, np.vstack([tm.faces, [[a, b, len(V) - 1]]]), process=False)
    elif case == "flipped":
        F = tm.faces.copy()
        F[0] = F[0, ::-1]
        tm = trimesh.Trimesh(tm.vertices, F, process=False)
    elif case == "torus":
        tm = trimesh.creation.torus(1.0, 0.3)
    t = topology(tm.vertices, tm.faces)
    assert t["watertight"] == tm.is_watertight
    if case != "fin":  # trimesh only judges winding on manifold edges
        assert t["winding_consistent"] == tm.is_winding_consistent
    assert t["euler"] == tm.euler_number
    if case == "closed":
        assert t["genus"] == 0 and t["components"] == 1 and t["manifold"]
    if case == "torus":
        assert t["genus"] == 1 and t["watertight"]
    if case == "fin":
        assert not t["manifold"] and t["non_manifold_edges"] >= 1
    if case == "hole":
        assert t["holes"] == 1 and t["boundary_edges"] == 3


def test_quality_stats_equilateral_vs_sliver():
    tm = trimesh.creation.icosphere(subdivisions=3)
    m = evaluate_mesh(_mesh(tm), _mesh(tm), n_samples=20000)
    assert m["aspect_ratio_mean"] > 0.95 and m["edge_ratio_mean"] < 1.3
    assert m["fscore_1pct"] > 0.99
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0.01, 0], [0.5, -0.5, 0.5]], float)
    sliver = Mesh(V, [[0, 1, 2], [0, 3, 1]])
    s = evaluate_mesh(sliver, _mesh(tm), n_samples=500)
    assert s["aspect_ratio_min"] < 0.05 and s["frac_slivers"] == 0.5  # a flat cap: r/R ~ 0
    assert s["edge_ratio_max"] == pytest.approx(1 / np.hypot(0.5, 0.01))  # but its edges are 1, 0.5001, 0.5001


def test_bad_inputs_are_input_errors():
    tm = trimesh.creation.icosphere(subdivisions=1)
    with pytest.raises(InputError, match="'pred' mesh has no faces"):
        evaluate_mesh(Mesh(np.zeros((0, 3)), np.zeros((0, 3))), _mesh(tm))
    with pytest.raises(InputError, match="units differ"):
        evaluate_mesh(_mesh(tm, units="m"), _mesh(tm, units="mm"))
