"""The Warp tile rasteriser against the dense torch reference: forward, backward, finite differences."""

import math

import numpy as np
import pytest
import torch

from splatbridge import InputError
from splatbridge.artifacts import Cameras, Gaussians, RenderSet
from splatbridge.nodes.render import autograd as A
from splatbridge.nodes.render import reference as R
from splatbridge.nodes.render.autograd import rasterize
from splatbridge.nodes.render.nodes import render_gaussians
from rasterkit import always_split, assert_directional_fd, assert_grad_close, fd_scene  # noqa: F401  (autouse fixture)

ARGS = ("means", "log_scales", "quats", "logit_opacities", "sh")
W = H = 64
# float32 tolerances: forward values are sums of ~100 terms of size <= 1 (error ~1e-6); the issue asks < 1e-4
FWD_TOL = 1e-4
# gradient tolerances (relative L2 1e-3 per group, cosine, elementwise): rasterkit.assert_grad_close
# discontinuities: a pair within this band of the 1/255 cut-off (the only one since the opacity-aware
# extent), or an early stop within this band of T = 1e-4, may flip between float32 implementations; allow a
# few such pixels and nowhere else
BAND_ALPHA, BAND_T = 1e-5, 1e-7
EXACT_TOL = 1e-4  # issue 19: max abs error everywhere (no flip budget) once tiles follow the 1/255 rule
FLIP_BUDGET = 0.005


def _cameras():
    K = R.intrinsics_from_fov(W, H, 60.0)
    views = [torch.eye(4), R.look_at_w2c((0.4, -0.3, -0.6), (0.0, 0.0, 4.0), up=(0, -1, 0)),
             R.look_at_w2c((-0.5, 0.2, 0.3), (0.1, 0.2, 3.5), up=(0.1, -1, 0))]
    return [(w2c, K) for w2c in views]


def _scene(deg, seed=0, n=500):
    return R.random_scene(n, sh_degree=deg, seed=seed, scale_range=(-4.0, -2.0))


def _boundary_band(s, w2c, K, deg):
    """(H, W) bool: pixels where some pair sits at a cut-off, or the early stop at T≈1e-4 (reference maths)."""
    with torch.no_grad():
        p = R.project(*(s[k] for k in ARGS), w2c, K, W, H, deg, 0.01)
        sel = R._select(p, R._sorted_visible(p, None))
        ys, xs = torch.meshgrid(torch.arange(H) + 0.5, torch.arange(W) + 0.5, indexing="ij")
        dx = xs.reshape(1, -1) - sel["mean2d"][:, :1]
        dy = ys.reshape(1, -1) - sel["mean2d"][:, 1:]
        c = sel["conic"]
        maha = c[:, :1] * dx * dx + 2 * c[:, 1:2] * dx * dy + c[:, 2:] * dy * dy
        a = sel["opacity"][:, None] * torch.exp(-0.5 * maha)
        band = (a - R.ALPHA_MIN).abs() < BAND_ALPHA
        valid = a >= R.ALPHA_MIN
        t = torch.cumprod(1 - torch.where(valid, a.clamp_max(R.ALPHA_MAX), torch.zeros_like(a)), 0)
        band |= (t - R.T_MIN).abs() < BAND_T
        return band.any(0).reshape(H, W)


def _assert_close_with_flips(got, want, band, tol, name):
    bad = (got - want).abs().reshape(H, W, -1).amax(-1) > tol
    assert not (bad & ~band).any(), f"{name}: {int((bad & ~band).sum())} pixels off outside the boundary band"
    assert bad.float().mean() <= FLIP_BUDGET, f"{name}: {int(bad.sum())} flipped pixels exceed the budget"


@pytest.mark.parametrize("deg", [0, 3])
def test_forward_matches_dense_reference(deg):
    s = _scene(deg, seed=deg)
    bg = torch.tensor([0.2, 0.5, 0.1])
    for w2c, K in _cameras():
        args = (*(s[k] for k in ARGS), w2c, K, W, H)
        ref = R.rasterize_dense(*args, background=bg, part_id=s["part_id"])
        out = rasterize(*args, background=bg, part_id=s["part_id"])
        band = _boundary_band(s, w2c, K, deg)
        assert float(ref["alpha"].mean()) > 0.2  # the scene covers much of the view
        _assert_close_with_flips(out["rgb"], ref["rgb"], band, FWD_TOL, "rgb")
        _assert_close_with_flips(out["alpha"], ref["alpha"], band, FWD_TOL, "alpha")
        _assert_close_with_flips(out["normal"], ref["normal"], band, FWD_TOL, "normal")
        solid = ref["alpha"] > 1e-2
        rel_depth = ((out["depth"] - ref["depth"]).abs() / ref["depth"].clamp_min(1e-6))[solid]
        assert float(rel_depth.max()) < 1e-4
        assert ((out["depth"] == 0) == (ref["depth"] == 0)).float().mean() > 0.999
        same = (out["median_depth"] == ref["median_depth"]) | ((out["median_depth"] - ref["median_depth"]).abs() < 1e-5)
        assert same.float().mean() > 0.995
        assert (out["part_id"] == ref["part_id"]).float().mean() > 0.995
        assert torch.equal(out["radii"], ref["radii"])
        assert out["part_id"].dtype == torch.int32 and out["radii"].dtype == torch.int32


def _alpha_flip_pixels(s, w2c, K):
    """(H, W) bool: pixels with a pair whose float64 α is within a relative 1e-4 of 1/255. float32 rounding
    of the screen mean alone (half an ulp ≈ 4e-6 px at x ≈ 64) moves α by ≈ 1e-5 relative there."""
    with torch.no_grad():
        p = R.project(*(s[k].double() for k in ARGS), w2c.double(), K.double(), W, H, 3, 0.01)
        ys, xs = torch.meshgrid(torch.arange(H, dtype=torch.float64) + 0.5, torch.arange(W, dtype=torch.float64) + 0.5,
                                indexing="ij")
        dx = xs.reshape(1, -1) - p["mean2d"][:, :1]
        dy = ys.reshape(1, -1) - p["mean2d"][:, 1:]
        c = p["conic"]
        a = p["opacity"][:, None] * torch.exp(-0.5 * (c[:, :1] * dx * dx + 2 * c[:, 1:2] * dx * dy + c[:, 2:] * dy * dy))
        return (((a / R.ALPHA_MIN - 1).abs() < 1e-4) & p["visible"][:, None]).any(0).reshape(H, W)


@pytest.mark.parametrize("opaque", [False, True])
def test_tile_lists_follow_the_alpha_rule_exactly(opaque):
    # issue 19: SH degree 3, 400 Gaussians, 3 views at 64², against the dense 1/255 reference in float64:
    # max abs error <= 1e-4 (the 3σ tile cut lost up to 0.014 / 0.026 here between 3σ and 3.33σ). Only a pixel
    # with a pair within 1e-4 (relative) of α = 1/255 may differ more: one float32 rounding flips it
    s = R.random_scene(400, sh_degree=3, seed=0, scale_range=(-4.0, -2.0))
    if opaque:
        s["logit_opacities"] = s["logit_opacities"].abs() + 2.0   # extents reach ≈ 3.3σ
    bg = torch.tensor([0.2, 0.5, 0.1])
    worst, flips = 0.0, 0
    for w2c, K in _cameras():
        out = rasterize(*(s[k] for k in ARGS), w2c, K, W, H, background=bg)
        ref = R.rasterize_dense(*(s[k].double() for k in ARGS), w2c.double(), K.double(), W, H,
                                background=bg.double())
        assert torch.equal(out["radii"], ref["radii"])
        edge = _alpha_flip_pixels(s, w2c, K)
        flips += int(edge.sum())
        for k in ("rgb", "alpha"):
            err = (out[k].double() - ref[k]).abs().reshape(H, W, -1).amax(-1)
            worst = max(worst, float(err[~edge].max()))
    assert worst <= EXACT_TOL, worst
    assert flips <= 2, flips


@pytest.mark.parametrize("deg", [0, 1, 3])  # 0: project_backward's DC path; 1, 3: sh_adjoint
def test_backward_matches_reference_autograd(deg):
    s = _scene(deg, seed=10 + deg)
    bg = torch.tensor([0.3, 0.1, 0.7])
    g = torch.Generator().manual_seed(deg)
    for w2c, K in _cameras()[1:]:
        cot = (torch.randn(H, W, 3, generator=g), torch.randn(H, W, generator=g), torch.randn(H, W, generator=g))
        grads = []
        for fn in (R.rasterize_dense, rasterize):
            params = [s[k].clone().requires_grad_(True) for k in ARGS]
            acc = torch.zeros(len(s["means"]))
            o = fn(*params, w2c, K, W, H, background=bg, absgrad_accum=acc)
            loss = (o["rgb"] * cot[0]).sum() + (o["alpha"] * cot[1]).sum() + (o["depth"] * cot[2]).sum()
            loss.backward()
            grads.append([p.grad for p in params] + [acc])
        for name, want, got in zip(ARGS + ("absgrad_accum",), *grads):
            assert_grad_close(got, want, f"deg {deg} {name}")


def test_warp_gradients_match_central_differences_float32():
    # wide Gaussians (σ ≈ 30 px) so no 3σ / 1/255 / T-floor discontinuity lies inside the 24×20 image:
    # a float32 step must not flip pairs, which it would for small splats
    s, w2c, K, w, h, g = fd_scene(8, scale_range=(1.2, 1.5))
    cot = (torch.randn(h, w, 3, generator=g), torch.randn(h, w, generator=g), torch.randn(h, w, generator=g))

    def loss(params):
        o = rasterize(*params, w2c, K, w, h, background=torch.tensor([0.2, 0.3, 0.1]))
        # summed in float64 so only the per-pixel float32 rounding (~1e-7) remains as noise
        return sum((o[k].double() * c.double()).sum() for k, c in zip(("rgb", "alpha", "depth"), cot))

    params = [s[k].clone().requires_grad_(True) for k in ARGS]
    loss(params).backward()
    assert_directional_fd(loss, params, ARGS, g)


def test_gaussian_at_world_point_lands_on_predicted_pixel():
    w, h = 48, 40
    K = torch.tensor([50.0, 55.0, 21.3, 18.7])
    w2c = R.look_at_w2c((3.0, 1.0, 2.0), (0.2, -0.1, 0.3))
    for P in ([0.5, 0.1, 0.4], [-0.3, 0.6, 0.0], [0.0, -0.2, 0.9]):
        P = torch.tensor(P)
        cam = w2c[:3, :3] @ P + w2c[:3, 3]
        u, v = K[0] * cam[0] / cam[2] + K[2], K[1] * cam[1] / cam[2] + K[3]
        one = (P[None], torch.full((1, 3), math.log(0.004)), torch.tensor([[1.0, 0, 0, 0]]), torch.tensor([2.0]),
               torch.full((1, 1, 3), 0.5))
        out = rasterize(*one, w2c, K, w, h)
        iy, ix = divmod(int(torch.argmax(out["alpha"])), w)
        assert (ix, iy) == (int(u), int(v))
        assert out["depth"][iy, ix] == pytest.approx(float(cam[2]), rel=1e-5)


def test_early_stop_on_an_opaque_stack_and_empty_inputs():
    w = h = 32
    n = 40
    K = R.intrinsics_from_fov(w, h)
    zs = torch.linspace(2, 5, n)
    means = torch.stack([torch.zeros(n), torch.zeros(n), zs], -1)
    args = (means, torch.log(25.0 * zs / K[0])[:, None].repeat(1, 3), torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1),
            torch.full((n,), math.log(0.95 / 0.05)), torch.randn(n, 1, 3, generator=torch.Generator().manual_seed(0)))
    ref = R.rasterize_dense(*args, torch.eye(4), K, w, h, part_id=torch.arange(n, dtype=torch.int32))
    out = rasterize(*args, torch.eye(4), K, w, h, part_id=torch.arange(n, dtype=torch.int32))
    assert float(ref["alpha"].max()) > 1 - 2e-4  # the stop is reached
    for k in ("rgb", "alpha", "depth", "median_depth"):
        torch.testing.assert_close(out[k], ref[k], atol=1e-4, rtol=1e-4)
    assert torch.equal(out["part_id"], ref["part_id"])

    bg = torch.tensor([0.1, 0.2, 0.3])
    z = torch.zeros
    empty = rasterize(z(0, 3), z(0, 3), z(0, 4), z(0), z(0, 1, 3), torch.eye(4), K, w, h, background=bg)
    assert torch.allclose(empty["rgb"], bg.expand(h, w, 3)) and float(empty["alpha"].abs().max()) == 0
    assert empty["radii"].shape == (0,) and (empty["part_id"] == -1).all()
    params = [t.clone().requires_grad_(True) for t in args]
    params[0].data[:, 2] = -3.0  # everything behind the camera: culled, zero gradients
    o = rasterize(*params, torch.eye(4), K, w, h, background=bg)
    assert (o["radii"] == 0).all() and torch.allclose(o["rgb"], bg.expand(h, w, 3))
    (o["rgb"].sum() + o["alpha"].sum()).backward()
    assert all(float(p.grad.abs().max()) == 0 for p in params)


def test_ellipse_culling_lists_fewer_pairs_than_boxes_and_loses_none():
    # thin diagonal needles: their 3σ box covers many tiles the ellipse never touches
    n = 200
    g = torch.Generator().manual_seed(7)
    s = R.random_scene(n, seed=7, scale_range=(-4.5, -4.0))
    s["log_scales"][:, 0] = -1.3
    axis = torch.tensor([0.0, 0.0, 1.0]) * math.sin(math.pi / 8)
    s["quats"] = torch.cat([torch.full((n, 1), math.cos(math.pi / 8)), axis.expand(n, 3)], 1) + 0.01 * torch.randn(n, 4, generator=g)
    w = h = 96
    K = R.intrinsics_from_fov(w, h)
    args = (*(s[k] for k in ARGS), torch.eye(4), K, w, h)
    ref = R.rasterize_dense(*args)
    out = rasterize(*args)
    torch.testing.assert_close(out["rgb"], ref["rgb"], atol=FWD_TOL, rtol=0)
    proj = A._Projected(n)
    cam = A._camera_params(torch.eye(4), K, w, h, 0, 0.01)
    A._launch_project(A._project_inputs(*(s[k].contiguous() for k in ARGS)), cam, proj.warp_outputs())
    _, _, _, pairs = A._bin(proj, w, h)
    r, m = proj.radii.double(), proj.mean2d.double()
    tiles = lambda lo, hi, size: (torch.clamp(torch.floor((hi - 0.5) / 16), max=size / 16 - 1) - torch.clamp(torch.floor((lo - 0.5) / 16), min=0) + 1).clamp_min(0)
    box_pairs = float((tiles(m[:, 0] - r, m[:, 0] + r, w) * tiles(m[:, 1] - r, m[:, 1] + r, h))[proj.radii > 0].sum())
    assert 0 < pairs < 0.6 * box_pairs


def test_one_and_two_threads_agree():
    s = _scene(3, seed=5)
    w2c, K = _cameras()[1]
    res = []
    try:
        for n in (1, 2):
            A.set_threads(n)
            params = [s[k].clone().requires_grad_(True) for k in ARGS]
            o = rasterize(*params, w2c, K, W, H)
            (o["rgb"].square().sum() + o["depth"].sum()).backward()
            res.append((o, [p.grad for p in params]))
    finally:
        A.set_threads(2)
    for k in ("rgb", "alpha", "depth", "median_depth", "normal", "part_id"):
        assert torch.equal(res[0][0][k], res[1][0][k]), k
    for a, b in zip(res[0][1], res[1][1]):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5 * float(a.abs().max()))  # summation order differs


def test_lower_sh_degree_and_non_unit_quaternions():
    s = _scene(3, seed=2, n=300)
    w2c, K = _cameras()[2]
    q = s["quats"] * 2.5
    a = rasterize(s["means"], s["log_scales"], q, s["logit_opacities"], s["sh"], w2c, K, W, H, sh_degree=1)
    b = R.rasterize_dense(s["means"], s["log_scales"], s["quats"], s["logit_opacities"], s["sh"][:, :4], w2c, K, W, H)
    torch.testing.assert_close(a["rgb"], b["rgb"], atol=FWD_TOL, rtol=0)
    with pytest.raises(InputError, match="sh_degree"):
        rasterize(s["means"], s["log_scales"], q, s["logit_opacities"], s["sh"][:, :4], w2c, K, W, H, sh_degree=2)


def test_render_gaussians_node_fills_a_render_set():
    s = _scene(1, seed=3, n=400)
    gs = Gaussians(**{k: s[k].numpy() for k in ARGS}, part_id=s["part_id"].numpy(), part_names=["a", "b", "c"])
    views = _cameras()
    K = views[0][1]
    cams = Cameras(np.stack([v[0].numpy() for v in views]).astype(np.float64), float(K[0]), float(K[1]),
                   float(K[2]), float(K[3]), W, H)
    rs = render_gaussians(gs, cams, background=[1.0, 1.0, 1.0])
    assert isinstance(rs, RenderSet) and rs.rgb.shape == (3, H, W, 3) and rs.part_names == ["a", "b", "c"]
    assert rs.extras["median_depth"].shape == (3, H, W) and rs.part_id.dtype == np.int32
    ref = R.rasterize_dense(*(s[k] for k in ARGS), views[1][0].double(), K.double(), W, H,
                            background=torch.ones(3), part_id=s["part_id"])
    band = _boundary_band(s, views[1][0], K, 1)
    _assert_close_with_flips(torch.from_numpy(rs.rgb[1]), ref["rgb"].float(), band, FWD_TOL, "node rgb")
    assert (rs.part_id[1] == ref["part_id"].numpy()).mean() > 0.995
    with pytest.raises(InputError, match="sh_degree=2"):
        render_gaussians(gs, cams, sh_degree=2)
    # antialiased: the rasteriser's antialiased render of each camera; surfels refuse it by name
    aa = render_gaussians(gs, cams.subset([1]), background=[1.0, 1.0, 1.0], antialiased=True)
    want = rasterize(*(s[k] for k in ARGS), views[1][0], K, W, H, background=torch.ones(3), antialiased=True)
    np.testing.assert_array_equal(aa.rgb[0], want["rgb"].numpy())
    assert np.abs(aa.rgb[0] - rs.rgb[1]).max() > 1e-2
    with pytest.raises(InputError, match="render.gaussians: antialiased"):
        render_gaussians(gs, cams, mode="surfel", antialiased=True)


def test_same_inputs_and_threads_give_the_same_bytes():
    # issue 19: the backward's tile chunks go to fixed workers, so the per-worker gradient sums (and the
    # fit built on them) repeat bit for bit; forward outputs are per tile and never depended on scheduling
    s = _scene(3, seed=6, n=800)
    w2c, K = _cameras()[1]
    runs = []
    for _ in range(3):
        params = [s[k].clone().requires_grad_(True) for k in ARGS]
        acc = torch.zeros(len(s["means"]))
        o = rasterize(*params, w2c, K, W, H, absgrad_accum=acc)
        (o["rgb"].square().sum() + o["depth"].sum() + o["alpha"].sum()).backward()
        runs.append([o["rgb"], o["depth"]] + [p.grad for p in params] + [acc])
    for other in runs[1:]:
        for a, b in zip(runs[0], other):
            assert torch.equal(a, b)


def test_skipped_outputs_and_reused_buffers_change_no_byte():
    # issue 19: extra_outputs=False (what the 3DGS fit asks for) drops normal / median depth / part id and
    # nothing else; renders reuse pooled buffers (a set from a finished backward or a no-grad render), and a
    # reused set's stale entries (Gaussians culled now, visible before) must not leak into any output
    s = _scene(0, seed=7, n=800)
    cams = _cameras()

    def run(view, **kw):
        params = [s[k].clone().requires_grad_(True) for k in ARGS]
        acc = torch.zeros(len(s["means"]))
        o = rasterize(*params, *cams[view], W, H, absgrad_accum=acc, **kw)
        (o["rgb"].square().sum() + o["depth"].sum() + o["alpha"].sum()).backward()
        return o, [o["rgb"], o["alpha"], o["depth"], o["radii"]] + [p.grad for p in params] + [acc]

    o_full, first = run(0)
    run(1)  # another view fills the pooled set with other values (other Gaussians culled)
    with torch.no_grad():
        rasterize(*(s[k] for k in ARGS), *cams[2], W, H)
    o_skip, again = run(0, extra_outputs=False)
    assert not {"normal", "median_depth", "part_id"} & set(o_skip)
    assert (o_full["radii"] > 0).any() and (o_full["alpha"] > 0.5).any()
    for a, b in zip(first, again):
        assert torch.equal(a, b)


def test_loss_without_depth_takes_the_no_depth_backward_with_equal_gradients():
    # an unused output's cotangent arrives as None (grads not materialised); without a depth cotangent the
    # backward skips the depth terms, which must equal the full backward with a zero depth cotangent
    s = _scene(3, seed=8, n=600)
    w2c, K = _cameras()[2]
    grads = []
    for with_depth in (False, True):
        params = [s[k].clone().requires_grad_(True) for k in ARGS]
        o = rasterize(*params, w2c, K, W, H)
        loss = (o["rgb"] * torch.linspace(0.0, 1.0, 3)).square().sum() + o["alpha"].sum()
        if with_depth:
            loss = loss + 0.0 * o["depth"].sum()
        loss.backward()
        grads.append([p.grad for p in params])
    assert any(g.abs().sum() > 0 for g in grads[0])
    for a, b in zip(*grads):
        assert torch.equal(a, b)


def _dense_antialiased(*params, w2c, K, **kw):
    """The dense reference with gsplat's antialiased compensation, built here from its own projection: the
    opacity times ρ = sqrt(max(0, det Σ / det(Σ + 0.3 I))) as a per-Gaussian part weight (so the 1/255 cut
    and the extent use o·ρ, and autograd carries ∂ρ through Σ)."""
    s = dict(zip(ARGS, params))
    deg = int(round(math.sqrt(s["sh"].shape[1]))) - 1
    p = R.project(*params, w2c, K, W, H, deg, 0.01)
    ca, cb, cc = p["conic"].unbind(-1)
    dc = ca * cc - cb * cb
    a, b, c = cc / dc, -cb / dc, ca / dc  # Σ + 0.3 I = conic⁻¹
    rho = torch.sqrt(torch.clamp_min(((a - R.LOWPASS) * (c - R.LOWPASS) - b * b) / (a * c - b * b), 0.0))
    part = torch.arange(len(rho), dtype=torch.int32)
    return R.rasterize_dense(*params, w2c, K, W, H, part_id=part, part_weights=rho, **kw)


def test_antialiased_mode_matches_the_compensated_dense_reference():
    # gsplat rasterize_mode="antialiased": forward at 1e-4 against the float64 dense reference (tiny splats,
    # ρ from ~0.02 up, so the compensation and its o·ρ cut matter), gradients against its autograd (∂ρ/∂Σ and
    # ∂ρ/∂o included); off by default with the same bytes; surfels refuse it
    s = R.random_scene(400, sh_degree=3, seed=0, scale_range=(-5.0, -2.0))
    bg = torch.tensor([0.2, 0.5, 0.1])
    w2c, K = _cameras()[1]
    out = rasterize(*(s[k] for k in ARGS), w2c, K, W, H, background=bg, antialiased=True)
    ref = _dense_antialiased(*(s[k].double() for k in ARGS), w2c=w2c.double(), K=K.double(), background=bg.double())
    plain = rasterize(*(s[k] for k in ARGS), w2c, K, W, H, background=bg)
    edge = _alpha_flip_pixels(s, w2c, K)
    assert torch.equal(out["radii"], ref["radii"]) and int((out["radii"] > 0).sum()) < int((plain["radii"] > 0).sum())
    for k in ("rgb", "alpha"):
        err = (out[k].double() - ref[k]).abs().reshape(H, W, -1).amax(-1)
        assert float(err[~edge].max()) <= EXACT_TOL, k
        assert float((plain[k].double() - ref[k]).abs().max()) > 0.1  # the compensation is not a no-op here
    off = rasterize(*(s[k] for k in ARGS), w2c, K, W, H, background=bg, antialiased=False)
    for k in plain:
        assert torch.equal(off[k], plain[k]), k

    g = torch.Generator().manual_seed(3)
    cot = (torch.randn(H, W, 3, generator=g), torch.randn(H, W, generator=g), torch.randn(H, W, generator=g))
    grads = []
    for dense in (True, False):
        params = [s[k].clone().requires_grad_(True) for k in ARGS]
        o = (_dense_antialiased(*params, w2c=w2c, K=K, background=bg) if dense
             else rasterize(*params, w2c, K, W, H, background=bg, antialiased=True))
        ((o["rgb"] * cot[0]).sum() + (o["alpha"] * cot[1]).sum() + (o["depth"] * cot[2]).sum()).backward()
        grads.append([p.grad for p in params])
    for name, want, got in zip(ARGS, *grads):
        assert_grad_close(got, want, f"antialiased {name}")
    with pytest.raises(InputError, match="antialiased"):
        rasterize(*(s[k] for k in ARGS), w2c, K, W, H, mode="surfel", antialiased=True)


def test_run_exp_is_within_1e6_relative_of_exp_on_its_domain():
    # the compositing runs' polynomial exp (kernels._exp8) against float64 exp on every α >= 1/255 argument
    # of an opacity <= 1 ([-5.6, 0]); below the domain it clamps (those lanes fail the 1/255 test)
    import warp as wp

    from splatbridge.nodes.render import kernels as K

    @wp.kernel
    def run_exp(x: wp.array(dtype=K.vec8), out: wp.array(dtype=K.vec8)):
        i = wp.tid()
        out[i] = K._exp8(x[i])

    x = np.linspace(-5.6, 0.0, 8 * 20000, dtype=np.float32)
    xw = wp.array(x.reshape(-1, 8), dtype=K.vec8, device="cpu")
    out = wp.zeros_like(xw)
    wp.launch(run_exp, xw.shape[0], [xw], [out], device="cpu")
    rel = np.abs(out.numpy().reshape(-1).astype(np.float64) / np.exp(x.astype(np.float64)) - 1.0)
    assert float(rel.max()) <= 1e-6, float(rel.max())
    low = wp.array(np.full((1, 8), -20.0, np.float32), dtype=K.vec8, device="cpu")
    wp.launch(run_exp, 1, [low], [out], device="cpu")
    assert np.allclose(out.numpy()[0], np.exp(-5.6), rtol=1e-6)


def test_partial_tiles_match_the_dense_reference():
    # 45×27: tiles cut at both image edges, and 8-pixel runs that reach past the last column (masked lanes)
    w, h = 45, 27
    s = R.random_scene(500, sh_degree=1, seed=3, scale_range=(-4.0, -2.0))
    K = R.intrinsics_from_fov(w, h, 60.0)
    w2c = R.look_at_w2c((0.4, -0.3, -0.6), (0.0, 0.0, 4.0), up=(0, -1, 0))
    bg = torch.tensor([0.2, 0.5, 0.1])
    args = (*(s[k] for k in ARGS), w2c, K, w, h)
    ref = R.rasterize_dense(*args, background=bg, part_id=s["part_id"])
    out = rasterize(*args, background=bg, part_id=s["part_id"])
    assert float(ref["alpha"].mean()) > 0.2
    for k in ("rgb", "alpha", "normal"):
        assert float((out[k] - ref[k]).abs().max()) <= EXACT_TOL, k
    assert float((out["median_depth"] - ref["median_depth"]).abs().max()) < 1e-4
    assert (out["part_id"] == ref["part_id"]).float().mean() > 0.995
