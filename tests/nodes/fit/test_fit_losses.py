"""Training losses against independent truth: SSIM vs skimage, depth-normal consistency on an analytic
plane, opacity entropy and flatness by hand."""

import numpy as np
import pytest
import torch
from skimage.metrics import structural_similarity

from splatbridge.nodes.fit import losses


def test_torch_ssim_valid_matches_skimage_and_has_gradients():
    rng = np.random.default_rng(0)
    a = rng.random((30, 34, 3))
    b = np.clip(a + 0.1 * rng.standard_normal(a.shape), 0, 1)
    ref = structural_similarity(a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1,
                                channel_axis=-1)
    ta = torch.tensor(a, requires_grad=True)
    s = losses.ssim(ta, torch.tensor(b), padding="valid")
    assert float(s.detach()) == pytest.approx(ref, abs=1e-12)
    s.backward()
    # central difference on one pixel
    h = 1e-6
    e = np.zeros_like(a)
    e[10, 12, 1] = h
    fd = (structural_similarity(a + e, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
                                data_range=1, channel_axis=-1)
          - structural_similarity(a - e, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
                                  data_range=1, channel_axis=-1)) / (2 * h)
    assert float(ta.grad[10, 12, 1]) == pytest.approx(fd, rel=1e-4)


def test_photometric_loss_zero_for_identical_images():
    img = torch.rand(16, 16, 3)
    assert float(losses.photometric_loss(img, img, 0.2)) == pytest.approx(0.0, abs=1e-6)


def test_closed_form_photometric_gradient_matches_autograd_and_differences():
    # issue 19: the trainer's L1 + D-SSIM takes _PhotometricFn (banded-matrix blurs, gradient in closed form);
    # value and gradient against plain autograd through the conv2d blurs (float64, non-square, with exact
    # zeros in a − b), a central difference on one pixel, and float32 within rounding
    rng = np.random.default_rng(1)
    a = rng.random((21, 26, 3))
    b = np.clip(a + 0.1 * rng.standard_normal(a.shape), 0, 1)
    b[3:6, 4:9] = a[3:6, 4:9]
    grads, vals = [], []
    for fn in (losses.photometric_loss, losses._photometric_autograd):
        ta = torch.tensor(a, requires_grad=True)
        v = fn(ta, torch.tensor(b), 0.2)
        v.backward()
        vals.append(float(v.detach()))
        grads.append(ta.grad)
    assert vals[0] == pytest.approx(vals[1], abs=1e-14)
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-9, atol=1e-14)
    h = 1e-6
    e = np.zeros_like(a)
    e[10, 12, 1] = h
    f = lambda x: float(losses._photometric_autograd(torch.tensor(x), torch.tensor(b), 0.2))  # noqa: E731
    assert float(grads[0][10, 12, 1]) == pytest.approx((f(a + e) - f(a - e)) / (2 * h), rel=1e-5)
    t32 = torch.tensor(a, dtype=torch.float32, requires_grad=True)
    losses.photometric_loss(t32, torch.tensor(b, dtype=torch.float32), 0.2).backward()
    torch.testing.assert_close(t32.grad.double(), grads[1], rtol=1e-4, atol=1e-4 * float(grads[1].abs().max()))


def test_blocked_band_blur_matches_the_convolution_with_a_third_of_the_work(monkeypatch):
    """issue 19: _blur_band multiplies each block of BLUR_BLOCK outputs by the band rows it reaches only. Against
    the zero-padded conv2d blur (float64, sizes that are not multiples of the block, one smaller than the
    window), with float32 within rounding; at the fit's 128² the GEMMs do <= 40 % of the whole-matrix work."""
    rng = np.random.default_rng(8)
    taps = losses._gaussian_taps(dtype=torch.float64)
    for H, K, W in ((70, 4, 45), (128, 15, 128), (9, 2, 33)):
        x = torch.tensor(rng.standard_normal((H, K, W)))
        ref = losses._blur(x.permute(1, 0, 2)[None], taps, "zeros")[0].permute(1, 0, 2)
        torch.testing.assert_close(losses._blur_band(x), ref, rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(losses._blur_band(x.float()).double(), ref, rtol=0, atol=2e-6)
    macs = []
    mm = torch.mm
    monkeypatch.setattr(torch, "mm", lambda a, b, **k: (macs.append(a.shape[0] * a.shape[1] * b.shape[1]),
                                                        mm(a, b, **k))[1])
    losses._blur_band(torch.zeros(128, 15, 128))
    assert sum(macs) <= 0.4 * 2 * (128 * 15) * 128 * 128, sum(macs)


def _plane_depth(n_world, d0, w2c, K, H, W):
    """Camera-z depth of the plane n.x = d0 seen by the camera (analytic ray-plane intersection)."""
    fx, fy, cx, cy = K
    v, u = np.mgrid[0:H, 0:W] + 0.5
    rays_cam = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], -1)  # z = 1
    R, t = w2c[:3, :3], w2c[:3, 3]
    c = -R.T @ t
    rays_w = rays_cam @ R  # R^T r
    s = (d0 - n_world @ c) / (rays_w @ n_world)
    return s  # camera z of the hit, since rays_cam has z = 1


def test_depth_normal_consistency_on_an_analytic_plane():
    H = W = 24
    K = np.array([30.0, 30.0, 12.0, 12.0])
    w2c = np.eye(4)
    w2c[:3, 3] = [0.1, -0.2, 3.0]
    n = np.array([0.2, -0.3, -1.0])
    n /= np.linalg.norm(n)  # faces the camera (camera looks along +z)
    depth = torch.tensor(_plane_depth(n, -0.2, w2c, K, H, W))
    alpha = torch.ones(H, W, dtype=torch.float64)
    good = torch.tensor(np.broadcast_to(n, (H, W, 3)).copy())
    bad = torch.tensor(np.broadcast_to(np.array([1.0, 0, 0]), (H, W, 3)).copy())
    args = (torch.tensor(w2c), torch.tensor(K))
    assert float(losses.depth_normal_consistency(depth, good, alpha, *args)) == pytest.approx(0.0, abs=1e-9)
    assert float(losses.depth_normal_consistency(depth, bad, alpha, *args)) == pytest.approx(1.0 - abs(n[0]), abs=1e-6)
    # uncovered pixels do not count
    alpha[:, :12] = 0
    bad2 = good.clone()
    bad2[:, :12] = torch.tensor([1.0, 0, 0], dtype=torch.float64)
    assert float(losses.depth_normal_consistency(depth, bad2, alpha, *args)) == pytest.approx(0.0, abs=1e-9)


def test_opacity_entropy_and_flatness_by_hand():
    logits = torch.tensor([0.0, 20.0, -20.0])
    assert float(losses.opacity_entropy(logits)) == pytest.approx(np.log(2) / 3, rel=1e-4)
    ls = torch.log(torch.tensor([[1.0, 2.0, 0.1], [0.3, 0.2, 0.5]]))
    assert float(losses.flatness(ls, extent=2.0)) == pytest.approx((0.1 + 0.2) / 2 / 2.0)
