"""MaGS-style deformation (graphs/robot_arm_deform.yaml at a small size): Gaussians bound to the robot arm at
pose A and moved to pose B with gaussians.follow_mesh score like Gaussians freshly initialised at pose B."""

import numpy as np
import pytest
import trimesh

from splatbridge.graph import load_graph, shipped_graphs
from splatbridge.nodes.cad.tessellate import tessellate_node
from splatbridge.nodes.cad.templates import template
from splatbridge.nodes.evaluate.image_metrics import images
from splatbridge.nodes.fit.nodes import fit_to_renders
from splatbridge.nodes.gaussians.binding import bind_to_mesh, follow_mesh
from splatbridge.nodes.gaussians.initialize import from_samples
from splatbridge.nodes.cameras.orbit import orbit
from splatbridge.nodes.render.mesh_render import render_mesh
from splatbridge.nodes.render.nodes import render_gaussians
from splatbridge.nodes.sample.poisson import poisson_disk
from splatbridge.registry import get_registry

POSE_A = {"j1_deg": 0, "j2_deg": 20, "j3_deg": 45, "j5_deg": 30}
POSE_B = {"j1_deg": 40, "j2_deg": -10, "j3_deg": 70, "j5_deg": -20}
PSNR_GAP_DB = 1.5  # the bound


@pytest.fixture(scope="module")
def arm():
    mA = tessellate_node(template(template="robot_arm", options=POSE_A), tolerance=0.5)
    mB = tessellate_node(template(template="robot_arm", options=POSE_B), tolerance=0.5)
    assert np.array_equal(mA.faces, mB.faces) and not np.allclose(mA.vertices, mB.vertices)
    camsB = orbit(mB, n_views=4, width=64, height=64)
    return mA, mB, camsB, render_mesh(mB, camsB)


def _psnr(g, cams, gt):
    return images(render_gaussians(g, cams), gt).values["psnr"]


def test_followed_gaussians_match_fresh_ones_at_pose_b(arm):
    mA, mB, camsB, gtB = arm
    gA = from_samples(poisson_disk(mA, n=4000), sh_degree=0)
    followed = follow_mesh(bind_to_mesh(gA, mA), mB)
    fresh = from_samples(poisson_disk(mB, n=4000), sh_degree=0)
    p_fol, p_fresh = _psnr(followed, camsB, gtB), _psnr(fresh, camsB, gtB)
    assert p_fresh > 15.0
    assert abs(p_fol - p_fresh) < PSNR_GAP_DB, (p_fol, p_fresh)
    # not trivial: the unmoved pose-A Gaussians score clearly worse at pose B, and the followed means lie on
    # mesh B (they were initialised on mesh A) while the unmoved ones do not
    assert _psnr(gA, camsB, gtB) < p_fresh - 1.0
    tm = trimesh.Trimesh(mB.vertices, mB.faces, process=False)
    pick = np.random.default_rng(0).choice(len(followed.means), 400, replace=False)
    d_fol = trimesh.proximity.closest_point(tm, followed.means[pick])[1]
    d_unmoved = trimesh.proximity.closest_point(tm, gA.means[pick])[1]
    extent = float(np.ptp(mB.vertices, axis=0).max())
    assert np.percentile(d_fol, 99) < 1e-3 * extent and np.median(d_unmoved) > 1e-2 * extent


def test_fitted_at_pose_a_then_followed_stays_within_the_gap(arm):
    mA, mB, camsB, gtB = arm
    camsA = orbit(mA, n_views=4, width=64, height=64)
    gA = from_samples(poisson_disk(mA, n=3000), sh_degree=0)
    fitted = fit_to_renders(gA, camsA, render_mesh(mA, camsA), mA, iterations=40, densify=False,
                            mesh_attraction=2.0, sh_increase_every=0)
    followed = follow_mesh(bind_to_mesh(fitted, mA), mB)
    fresh = from_samples(poisson_disk(mB, n=3000), sh_degree=0)
    p_fol, p_fresh = _psnr(followed, camsB, gtB), _psnr(fresh, camsB, gtB)
    assert p_fol > p_fresh - PSNR_GAP_DB, (p_fol, p_fresh)


def test_the_graph_validates():
    g = load_graph(shipped_graphs()["robot_arm_deform"], registry=get_registry())
    assert {"followed", "score_followed", "score_fresh"} <= set(g.outputs)
