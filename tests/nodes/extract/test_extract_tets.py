"""Marching tetrahedra, extract.delaunay and extract.dmtet against exact level sets (sphere, torus, cube):
vertices on the level set to 1e-3 of the diagonal, closed consistently oriented meshes of the right genus."""

import numpy as np
import pytest

from splatbridge.nodes.evaluate.mesh_metrics import topology
from splatbridge.nodes.extract.components import keep_largest
from splatbridge.nodes.extract.delaunay import level_surface
from splatbridge.nodes.extract.dmtet import optimise
from splatbridge.nodes.extract.marching_tets import marching_tets, regular_tet_grid

LEVEL_TOL = 1e-3  # of the box diagonal (issue 18)
BOX = 1.3  # the fields live in [-BOX, BOX]^3
DIAG = 2 * BOX * np.sqrt(3)

SHAPES = {  # (signed distance, genus, volume)
    "sphere": (lambda x: np.linalg.norm(x, axis=1) - 1.0, 0, 4 / 3 * np.pi),
    "torus": (lambda x: np.hypot(np.hypot(x[:, 0], x[:, 1]) - 0.8, x[:, 2]) - 0.3, 1, 2 * np.pi**2 * 0.8 * 0.09),
    "cube": (lambda x: np.abs(x).max(1) - 0.9, 0, 1.8**3),
}


def _check(V, F, sdf, genus, volume, vol_rel):
    assert np.abs(sdf(V)).max() < LEVEL_TOL * DIAG
    t = topology(V, F)
    assert t["watertight"] and t["winding_consistent"] and t["manifold"], t
    assert t["components"] == 1 and t["genus"] == genus, t
    vol = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6
    assert vol == pytest.approx(volume, rel=vol_rel)  # > 0: faces wound outward


@pytest.mark.parametrize("name", list(SHAPES))
def test_marching_tets_regular_grid_bisected(name):
    sdf, genus, volume = SHAPES[name]
    P, T, _ = regular_tet_grid(np.full(3, -BOX), np.full(3, BOX), 24)
    V, F = marching_tets(P, T, sdf(P), field=sdf, n_bisect=16)
    _check(V, F, sdf, genus, volume, 0.03)


@pytest.mark.parametrize("name", list(SHAPES))
def test_delaunay_level_surface(name):
    sdf, genus, volume = SHAPES[name]
    rng = np.random.default_rng(0)
    pts = rng.uniform(-BOX, BOX, (6000, 3))
    V, F = level_surface(pts, sdf, n_bisect=16)
    _check(V, F, sdf, genus, volume, 0.12)


@pytest.mark.parametrize("name", list(SHAPES))
def test_dmtet_initial_sdf_is_on_the_level_set(name):
    sdf, genus, volume = SHAPES[name]
    P, T, h = regular_tet_grid(np.full(3, -BOX), np.full(3, BOX), 48)
    res = optimise(P, T, sdf(P), np.zeros((10, 3)), cell=h, iterations=0)
    # linear crossings of the exact SDF: on the level set up to its curvature over one cell (h²/8r: the
    # torus tube, r = 0.3, needs h <= 0.06 for 1e-3 of the diagonal)
    _check(res.V, res.F, sdf, genus, volume, 0.03)


def test_dmtet_optimisation_recovers_a_sphere():
    sdf, genus, volume = SHAPES["sphere"]
    rng = np.random.default_rng(1)
    t = rng.normal(size=(30000, 3))
    targets = t / np.linalg.norm(t, axis=1, keepdims=True)
    P, T, h = regular_tet_grid(np.full(3, -BOX), np.full(3, BOX), 24)
    start = np.linalg.norm(P, axis=1) - 0.93  # 0.07 = 0.7 cells too small
    before = optimise(P, T, start, targets, cell=h, iterations=0)
    res = optimise(P, T, start, targets, cell=h, iterations=40, n_samples=8000)
    err0, err = np.abs(sdf(before.V)).mean(), np.abs(sdf(res.V)).mean()
    assert err0 > 0.06 and err < 0.2 * err0, (err0, err)
    assert np.percentile(np.abs(sdf(res.V)), 90) < 2 * LEVEL_TOL * DIAG
    V, F = keep_largest(res.V, res.F, 1)  # what the node does (keep_components); a floater may remain beside it
    t = topology(V, F)
    assert t["watertight"] and t["winding_consistent"] and t["genus"] == 0 and len(F) == len(res.F)
