"""Checks shared by the rasteriser tests (a named module: several conftest.py files exist)."""

import pytest
import torch

import splatbridge.nodes.render.autograd as A
import splatbridge.nodes.render.reference as R

GRAD_RTOL = 1e-3            # relative error per parameter group (issue 5)
GRAD_ATOL_OF_SCALE = 1e-3   # elementwise slack as a fraction of the group's largest gradient


def assert_grad_close(got, want, name, rtol=GRAD_RTOL):
    """Relative L2, cosine and elementwise (slack: a fraction of the group's largest gradient), so a bias
    or a dropped term cannot pass on one criterion alone."""
    rel = float((got - want).norm() / want.norm())
    cos = float((got * want).sum() / (got.norm() * want.norm()))
    assert rel < rtol, f"{name}: relative L2 error {rel:.2e}"
    assert cos > 1 - 1e-5, f"{name}: cosine {cos}"
    torch.testing.assert_close(got, want, rtol=rtol, atol=GRAD_ATOL_OF_SCALE * float(want.abs().max()), msg=name)


FD_STEP = 1e-2  # float32 kernels: noise ~3e-6 / (2·step) ≈ 2e-4, truncation O(step²) ≈ 1e-4 relative
FD_RTOL, FD_ATOL = 5e-3, 1e-3


def fd_scene(n: int, scale_range: tuple[float, float]):
    """(scene, w2c, K, w, h, generator) for a float32 central-difference check: n wide Gaussians with
    moderate opacities in front of a 24×20 camera, so no cut-off lies inside the image for a step of
    FD_STEP (a float32 step would flip pairs of small splats)."""
    s = R.random_scene(n, sh_degree=1, seed=4, z_range=(2.0, 3.0), scale_range=scale_range)
    s["logit_opacities"].clamp_(-1.0, 1.0)
    w, h = 24, 20
    w2c = R.look_at_w2c((0.1, -0.2, -0.3), (0.0, 0.0, 2.5), up=(0, -1, 0))
    return s, w2c, R.intrinsics_from_fov(w, h, 60.0), w, h, torch.Generator().manual_seed(0)


def assert_directional_fd(loss, params, names, generator, step=FD_STEP):
    """Analytic gradients (``params[i].grad``, from the caller's backward) against float64-summed central
    differences of ``loss(params)`` along one random direction per parameter group."""
    for i, name in enumerate(names):
        v = torch.randn(params[i].shape, generator=generator)
        plus = [p.detach().clone() for p in params]
        minus = [p.detach().clone() for p in params]
        plus[i] += step * v
        minus[i] -= step * v
        fd = (float(loss(plus)) - float(loss(minus))) / (2 * step)
        an = float((params[i].grad * v).sum())
        assert an == pytest.approx(fd, rel=FD_RTOL, abs=FD_ATOL), name


@pytest.fixture(autouse=True)
def always_split(monkeypatch):
    """Small test scenes take the concurrent (2-range) path too (import this fixture into a test module)."""
    monkeypatch.setattr(A, "_MIN_PARALLEL_PAIRS", 0)
