"""The dense torch reference rasteriser against analytic truth and finite differences."""

import math

import pytest
import torch

from splatbridge import InputError
from splatbridge.nodes.render.reference import (
    SH_C0, intrinsics_from_fov, look_at_w2c, quat_to_rotmat, random_scene, rasterize_dense, rasterize_tiled_torch,
)

ARGS = ("means", "log_scales", "quats", "logit_opacities", "sh")


def _one(mean, scale, logit=2.0, color=(0.8, 0.4, 0.2), dtype=torch.float32):
    sh = torch.tensor(color, dtype=dtype).sub(0.5).div(SH_C0).reshape(1, 1, 3)
    return (torch.tensor([mean], dtype=dtype), torch.full((1, 3), math.log(scale), dtype=dtype),
            torch.tensor([[1.0, 0, 0, 0]], dtype=dtype), torch.tensor([logit], dtype=dtype), sh)


def test_isotropic_gaussian_on_axis_matches_closed_form():
    # on the optical axis J = diag(f/z), so Σ' = (f s / z)² I + 0.3 exactly
    W = H = 32
    K = intrinsics_from_fov(W, H, 60.0)
    f, z, s, logit = float(K[0]), 3.0, 0.05, 1.0
    out = rasterize_dense(*_one((0.0, 0.0, z), s, logit), torch.eye(4), K, W, H)
    var = (f * s / z) ** 2 + 0.3
    ys, xs = torch.meshgrid(torch.arange(H) + 0.5, torch.arange(W) + 0.5, indexing="ij")
    d2 = (xs - W / 2) ** 2 + (ys - H / 2) ** 2
    a = torch.sigmoid(torch.tensor(logit)) * torch.exp(-0.5 * d2 / var)
    a = torch.where(a >= 1 / 255, a.clamp_max(0.99), torch.zeros_like(a))  # the 1/255 rule alone
    torch.testing.assert_close(out["alpha"], a, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(out["rgb"], a[..., None] * torch.tensor([0.8, 0.4, 0.2]), atol=1e-6, rtol=1e-5)
    cut = 2 * math.log(255 * float(torch.sigmoid(torch.tensor(logit))))   # opacity-aware extent (≈ 2.92σ here)
    assert out["radii"].item() == math.ceil(math.sqrt(cut * var))
    assert torch.allclose(out["depth"][out["alpha"] >= 1e-4], torch.tensor(z))


def test_world_point_lands_on_predicted_pixel():
    W, H = 48, 40
    K = torch.tensor([50.0, 55.0, 21.3, 18.7])
    w2c = look_at_w2c((3.0, 1.0, 2.0), (0.2, -0.1, 0.3))
    P = torch.tensor([0.5, 0.1, 0.4])
    cam = w2c[:3, :3] @ P + w2c[:3, 3]
    u, v = K[0] * cam[0] / cam[2] + K[2], K[1] * cam[1] / cam[2] + K[3]
    out = rasterize_dense(*_one(P.tolist(), 0.004), w2c, K, W, H)
    iy, ix = divmod(int(torch.argmax(out["alpha"])), W)
    assert (ix, iy) == (int(u), int(v))
    assert out["depth"][iy, ix] == pytest.approx(float(cam[2]), rel=1e-5)
    # the camera-facing normal of a flat Gaussian points back towards the camera
    g = list(_one(P.tolist(), 0.05))
    g[1] = torch.tensor([[math.log(0.05), math.log(0.05), math.log(0.001)]])
    n = rasterize_dense(*g, w2c, K, W, H)["normal"][iy, ix]
    assert n[2] != 0 and (n @ (torch.linalg.inv(w2c)[:3, 3] - P)) > 0


def test_empty_and_culled_inputs_give_background():
    W = H = 16
    bg = torch.tensor([0.1, 0.2, 0.3])
    z = torch.zeros
    out = rasterize_dense(z(0, 3), z(0, 3), z(0, 4), z(0), z(0, 1, 3), torch.eye(4), intrinsics_from_fov(W, H), W, H,
                          background=bg)
    assert torch.allclose(out["rgb"], bg.expand(H, W, 3)) and out["alpha"].abs().max() == 0
    assert out["radii"].shape == (0,) and (out["part_id"] == -1).all() and (out["depth"] == 0).all()
    behind = rasterize_dense(*_one((0.0, 0.0, -2.0), 0.1), torch.eye(4), intrinsics_from_fov(W, H), W, H)
    assert behind["radii"].item() == 0 and behind["alpha"].abs().max() == 0


def test_opaque_stack_stops_early_and_medians():
    # 30 wide Gaussians (σ ≈ 20 px, opacity 0.95) on the axis: at the central pixels T falls to ≈ 1.3e-4
    # after three of them; the fourth would bring it below 1e-4, so it and all behind it are dropped
    W = H = 8
    n = 30
    K = intrinsics_from_fov(W, H)
    zs = torch.linspace(2, 5, n)
    scales = 20.0 * zs / K[0]
    means = torch.stack([torch.zeros(n), torch.zeros(n), zs], -1)
    logit = math.log(0.95 / 0.05)
    args = (means, torch.log(scales)[:, None].repeat(1, 3), torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1),
            torch.full((n,), logit), torch.zeros(n, 1, 3))
    out = rasterize_dense(*args, torch.eye(4), K, W, H, part_id=torch.arange(n, dtype=torch.int32))
    for iy, ix in ((3, 3), (3, 4), (4, 4)):
        d2 = (ix + 0.5 - W / 2) ** 2 + (iy + 0.5 - H / 2) ** 2
        a = [0.95 * math.exp(-0.5 * d2 / (400.0 + 0.3)) for _ in range(4)]
        T = [1.0]
        for ak in a:
            T.append(T[-1] * (1 - ak))
        assert T[3] > 1e-4 > T[4]
        assert out["alpha"][iy, ix].item() == pytest.approx(1 - T[3], abs=2e-6)
        depth = sum(a[k] * T[k] * float(zs[k]) for k in range(3)) / (1 - T[3])
        assert out["depth"][iy, ix].item() == pytest.approx(depth, rel=1e-5)
        assert out["median_depth"][iy, ix].item() == pytest.approx(float(zs[0]))
        assert out["part_id"][iy, ix].item() == 0


def test_tiled_torch_equals_dense():
    s = random_scene(300, sh_degree=1, seed=3, scale_range=(-4.0, -2.0))
    w2c, K = torch.eye(4), intrinsics_from_fov(40, 40)
    a = rasterize_dense(*(s[k] for k in ARGS), w2c, K, 40, 40)
    b = rasterize_tiled_torch(*(s[k] for k in ARGS), w2c, K, 40, 40, tile=16)
    torch.testing.assert_close(a["rgb"], b["rgb"], atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(a["alpha"], b["alpha"], atol=1e-6, rtol=1e-5)


def test_reference_gradients_match_finite_differences_float64():
    s = random_scene(6, sh_degree=3, seed=1, z_range=(2.0, 3.0), scale_range=(-2.6, -2.0), dtype=torch.float64)
    W = H = 12
    w2c = look_at_w2c((0.1, -0.2, -0.3), (0.0, 0.0, 2.5), up=(0, -1, 0), dtype=torch.float64)
    K = intrinsics_from_fov(W, H, 60.0, dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    cot = {k: torch.randn(sh, generator=g, dtype=torch.float64) for k, sh in (("rgb", (H, W, 3)), ("alpha", (H, W)), ("depth", (H, W)))}

    def loss(*params):
        o = rasterize_dense(*params, w2c, K, W, H, background=torch.tensor([0.2, 0.3, 0.1], dtype=torch.float64))
        return sum((o[k] * c).sum() for k, c in cot.items()).reshape(1)

    params = tuple(s[k].clone().requires_grad_(True) for k in ARGS)
    assert torch.autograd.gradcheck(loss, params, eps=1e-6, atol=1e-5, rtol=1e-4)


def test_quaternions_need_not_be_unit():
    q = torch.randn(5, 4)
    torch.testing.assert_close(quat_to_rotmat(q), quat_to_rotmat(3.7 * q))
    R = quat_to_rotmat(q)
    torch.testing.assert_close(R @ R.transpose(1, 2), torch.eye(3).expand(5, 3, 3), atol=1e-6, rtol=0)


def test_bad_inputs_raise_one_input_error_naming_each_problem():
    s = random_scene(4)
    with pytest.raises(InputError) as e:
        rasterize_dense(s["means"], s["log_scales"][:3], s["quats"], s["logit_opacities"], torch.zeros(4, 5, 3),
                        torch.eye(3), intrinsics_from_fov(8, 8), 8, 0)
    msg = str(e.value)
    assert "log_scales" in msg and "'sh'" in msg and "K=5" in msg and "w2c" in msg and "width/height" in msg
