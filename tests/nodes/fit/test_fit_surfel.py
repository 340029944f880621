"""fit.gaussians mode: surfel (2DGS training, issue 19): the distortion loss acts, the fit is deterministic
and improves the render, and the mode options are validated."""

import numpy as np
import pytest
from fitkit import surface_gaussians

from splatbridge import InputError
from splatbridge.nodes.fit import FitConfig, fit_gaussians
from splatbridge.nodes.fit.nodes import fit_to_renders


def test_surfel_fit_is_deterministic_and_learns(sphere_box):
    mesh, cams, target = sphere_box
    g0 = surface_gaussians(mesh, 200, seed=3)
    kw = dict(iterations=30, densify=False, mode="surfel", distortion=100.0, distortion_from=5, depth_normal=0.05,
              depth_normal_from=10, seed=2)
    a = fit_gaussians(g0, cams, target, mesh, FitConfig(**kw))
    b = fit_to_renders(g0, cams, target, mesh, **kw)
    np.testing.assert_array_equal(a.gaussians.means, b.means)
    np.testing.assert_array_equal(a.gaussians.log_scales, b.log_scales)
    h = a.history
    assert h["config"]["mode"] == "surfel"
    assert np.all(np.isfinite(h["loss"]))
    assert np.mean(h["psnr"][-5:]) > np.mean(h["psnr"][:5]) + 1.0  # it fits


def test_distortion_weight_changes_the_surfel_fit(sphere_box):
    mesh, cams, target = sphere_box
    g0 = surface_gaussians(mesh, 150, seed=4)
    kw = dict(iterations=12, densify=False, mode="surfel", seed=1)
    plain = fit_gaussians(g0, cams, target, mesh, FitConfig(**kw)).gaussians
    dist = fit_gaussians(g0, cams, target, mesh, FitConfig(**kw, distortion=1e4)).gaussians
    assert not np.array_equal(plain.means, dist.means)  # the term reaches the parameters


def test_surfel_options_are_checked(sphere_box):
    mesh, cams, target = sphere_box
    g0 = surface_gaussians(mesh, 50, seed=5)
    with pytest.raises(InputError, match="needs mode='surfel'"):
        fit_gaussians(g0, cams, target, mesh, FitConfig(iterations=2, distortion=1.0))
    with pytest.raises(InputError, match="mode must be"):
        fit_gaussians(g0, cams, target, mesh, FitConfig(iterations=2, mode="2dgs"))
