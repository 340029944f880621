"""fit.gaussians as a node: determinism, held-out views never trained on, checkpoints, SH schedule, errors."""

import json

import numpy as np
import pytest
from fitkit import surface_gaussians

from splatbridge import InputError
from splatbridge.artifacts import Cameras, RenderSet, read_gaussians_ply
from splatbridge.nodes.fit import FitConfig, fit_gaussians, held_out_mask
from splatbridge.nodes.fit.nodes import fit_to_renders


def test_held_out_rule():
    assert held_out_mask(8, 4).tolist() == [True, False, False, False, True, False, False, False]
    assert not held_out_mask(5, 0).any()


def test_same_seed_same_result_and_held_out_views_unused(sphere_box):
    mesh, cams, target = sphere_box
    g0 = surface_gaussians(mesh, 200, seed=1)
    kw = dict(iterations=24, test_every=4, densify_from=10, densify_every=10, seed=7)
    a = fit_to_renders(g0, cams, target, mesh, **kw)
    b = fit_to_renders(g0, cams, target, mesh, **kw)
    np.testing.assert_array_equal(a.means, b.means)
    np.testing.assert_array_equal(a.sh, b.sh)
    # scribbling over the held-out targets (views 0 and 4) changes nothing
    rgb = target.rgb.copy()
    rgb[[0, 4]] = np.random.default_rng(0).random(rgb[[0, 4]].shape)
    c = fit_to_renders(g0, cams, RenderSet(rgb, target.alpha, cameras=cams), mesh, **kw)
    np.testing.assert_array_equal(a.means, c.means)
    # another seed gives another view order, hence another result
    d = fit_to_renders(g0, cams, target, mesh, **{**kw, "seed": 8})
    assert not np.array_equal(a.means, d.means)


def test_checkpoints_history_and_sh_schedule(sphere_box, tmp_path):
    mesh, cams, target = sphere_box
    g0 = surface_gaussians(mesh, 150, seed=2)
    res = fit_gaussians(g0, cams, target, mesh, FitConfig(iterations=12, sh_degree=2, sh_increase_every=4,
                                                          checkpoint_every=5, checkpoint_dir=str(tmp_path),
                                                          test_every=4, densify=False))
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["final.ply", "history.json", "step_000005.ply", "step_000010.ply"]
    ck = read_gaussians_ply(tmp_path / "final.ply")
    np.testing.assert_allclose(ck.means, res.gaussians.means)
    assert ck.sh.shape[1] == 9 and res.gaussians.sh_degree == 2
    h = json.loads((tmp_path / "history.json").read_text())
    assert h["step"] == list(range(1, 13)) and len(h["test"]) == 1 and h["test_views"] == [0, 4]
    # degree schedule 0,0,0,0,1,1,1,1,2,...: the higher bands stay untouched while inactive
    assert np.any(res.gaussians.sh[:, 4:] != 0) and np.any(res.gaussians.sh[:, 1:4] != 0)


def test_bad_inputs_name_the_problem(sphere_box):
    mesh, cams, target = sphere_box
    g0 = surface_gaussians(mesh, 20)
    with pytest.raises(InputError, match="'cameras' has 3 views but 'target' has 8"):
        fit_to_renders(g0, cams.subset([0, 1, 2]), target, iterations=1)
    small = Cameras(cams.w2c, cams.fx, cams.fy, cams.cx, cams.cy, 32, 32)
    with pytest.raises(InputError, match="32x32 but target images are 64x64"):
        fit_to_renders(g0, small, target, iterations=1)
    with pytest.raises(InputError, match="holds out all"):
        fit_to_renders(g0, cams.subset([0]), RenderSet(target.rgb[:1], target.alpha[:1]), iterations=1, test_every=1)


def test_antialiased_fit_trains_through_the_compensated_rasteriser(sphere_box):
    # fit.gaussians(antialiased=true): a short fit differs from the default one and is deterministic; the
    # default leaves every call as before (the rasteriser is called without the option); surfels refuse it
    mesh, cams, target = sphere_box
    g0 = surface_gaussians(mesh, 120, seed=3)
    kw = dict(iterations=6, densify=False, seed=2)
    a = fit_to_renders(g0, cams, target, mesh, antialiased=True, **kw)
    b = fit_to_renders(g0, cams, target, mesh, antialiased=True, **kw)
    c = fit_to_renders(g0, cams, target, mesh, **kw)
    np.testing.assert_array_equal(a.means, b.means)
    assert not np.array_equal(a.means, c.means)
    with pytest.raises(InputError, match="antialiased=true applies"):
        fit_to_renders(g0, cams, target, mesh, antialiased=True, mode="surfel", iterations=1)


def test_node_signature():
    spec = fit_to_renders.__splatbridge__
    assert spec.op == "fit.gaussians" and [i.name for i in spec.inputs] == ["gaussians", "cameras", "target", "mesh"]
    assert spec.inputs[3].optional
    with pytest.raises(Exception, match="iterations"):
        spec.validate_params({"iterations": 0})
