"""evaluate.samples against independent computations on a sphere."""

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from splatbridge.artifacts import SurfaceSamples
from splatbridge.nodes.evaluate.sample_metrics import samples as evaluate_samples
from splatbridge.nodes.mesh.primitives import primitive


def test_sample_metrics_on_a_sphere():
    mesh = primitive(shape="sphere", size=10.0)
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces)
    pts, fi = trimesh.sample.sample_surface_even(tm, 3000, seed=1)
    s = SurfaceSamples(pts, tm.face_normals[fi], face_id=fi)
    m = evaluate_samples(s, mesh, n_probe=20000)
    assert m["n"] == len(pts)
    assert m["surface_distance_max"] < 1e-9
    d = cKDTree(pts).query(pts, k=2)[0][:, 1]
    assert np.isclose(m["nn_mean"], d.mean()) and np.isclose(m["min_distance"], d.min())
    # coverage: the biggest hole is a few spacings at most for even samples, and grows when a cap is removed
    assert 0.5 < m["coverage_over_nn"] < 3
    keep = pts[:, 2] < 7.0  # drop the cap above z = 7 (cap height 3 → hole radius ≈ sqrt(10² - 7²) ≈ 7.1)
    s2 = SurfaceSamples(pts[keep], tm.face_normals[fi][keep])
    m2 = evaluate_samples(s2, mesh, n_probe=20000)
    assert m2["coverage"] > 7.0  # the pole is sqrt(51 + 9) ≈ 7.75 from the nearest sample left (z = 7)
    off = SurfaceSamples(pts * 1.01, tm.face_normals[fi])
    assert np.isclose(evaluate_samples(off, mesh, n_probe=2000)["surface_distance_max"], 0.1, rtol=0.05)
