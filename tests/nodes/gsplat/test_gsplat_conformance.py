"""splatbridge.gsplat.rasterization against gsplat 1.5's own torch reference (gsplat.cuda._torch_impl) on CPU.

Random scenes (a few Gaussians behind the cameras or outside them), 2 cameras, an image size that is not a
multiple of the tile: projection outputs, colours/alphas and gradients (random cotangents) to 1e-4 relative.
"""

from __future__ import annotations

import pytest
import torch

from gsplatkit import (IMAGE_ATOL, always_split, assert_grad_close, gsplat_on_cpu,  # noqa: F401  (fixtures)
                       random_scene, reference_rasterization)

from splatbridge.gsplat import rasterization
from splatbridge.gsplat.autograd import project as warp_project
from splatbridge.gsplat.projection import fully_fused_projection, quat_scale_to_covars, spherical_harmonics

PARAMS = ("means", "quats", "scales", "opacities", "colors")


def _leaves(scene, dtype, params=PARAMS):
    return {k: (v.to(dtype).clone().requires_grad_(True) if k in params else
                (v.to(dtype) if isinstance(v, torch.Tensor) else v)) for k, v in scene.items()}


def _run_both(G, scene, seed=1, params=PARAMS, **kw):
    """Our rasterization (float32) and the reference (float64) on the same scene, with gradients of one random
    linear loss of colours and alphas; returns (ours, ref) each as (colors, alphas, meta, grads, means2d grad)."""
    out = []
    for fn, dtype in ((rasterization, torch.float32), (reference_rasterization, torch.float64)):
        s = _leaves(scene, dtype, params)
        extra = {"packed": False} if fn is rasterization else {}
        bg = kw.get("backgrounds")
        kw_d = dict(kw, backgrounds=None if bg is None else bg.to(dtype))
        rc, ra, meta = fn(**s, **kw_d, **extra)
        meta["means2d"].retain_grad()
        g = torch.Generator().manual_seed(seed)
        v_c = torch.randn(rc.shape, generator=g, dtype=torch.float64).to(dtype)
        v_a = torch.randn(ra.shape, generator=g, dtype=torch.float64).to(dtype)
        ((rc * v_c).sum() + (ra * v_a).sum()).backward()
        out.append((rc.detach(), ra.detach(), meta, {k: s[k].grad for k in params}, meta["means2d"].grad))
    return out


def _check(ours, ref, visible_frac_min=0.5):
    rc, ra, meta, grads, g2d = ours
    rc_r, ra_r, meta_r, grads_r, g2d_r = ref
    assert rc.shape == rc_r.shape and ra.shape == ra_r.shape
    torch.testing.assert_close(ra, ra_r.float(), rtol=0, atol=IMAGE_ATOL, msg="render_alphas")
    torch.testing.assert_close(rc, rc_r.float(), rtol=1e-5, atol=IMAGE_ATOL, msg="render_colors")
    assert float(ra.mean()) > 0.2, "the scene should cover a good part of the image"
    vis = (meta_r["radii"] > 0).all(-1)
    assert vis.float().mean() > visible_frac_min and (~vis).any(), "scene should have visible and culled Gaussians"
    assert_grad_close(g2d[vis], g2d_r[vis], "means2d.grad")
    for k in grads_r:
        if grads_r[k] is None:  # colours are unused in "D"/"ED"
            assert grads[k] is None or not grads[k].any(), k
            continue
        assert_grad_close(grads[k], grads_r[k], f"{k}.grad")


@pytest.mark.parametrize("rasterize_mode", ["classic", "antialiased"])
def test_projection_outputs_match_gsplat(gsplat_on_cpu, rasterize_mode):
    """means2d, conics, depths, compensations on the visible Gaussians; radii exactly (3.33σ box without
    opacities, as _torch_impl; gsplat's CUDA opacity-aware box with them)."""
    G = gsplat_on_cpu
    s = random_scene(seed=3)
    aa = rasterize_mode == "antialiased"
    sd = {k: v.double() for k, v in s.items() if isinstance(v, torch.Tensor)}
    covars_r, _ = G._quat_scale_to_covar_preci(sd["quats"], sd["scales"], compute_preci=False)
    radii_r, m2_r, depth_r, conic_r, comp_r = G._fully_fused_projection(
        sd["means"], covars_r, sd["viewmats"], sd["Ks"], s["width"], s["height"], 0.3, 0.01, 1e10,
        calc_compensations=aa)
    covars = quat_scale_to_covars(s["quats"], s["scales"])
    torch.testing.assert_close(covars, covars_r.float(), rtol=1e-5, atol=1e-7)
    radii, m2, depth, conic, comp = fully_fused_projection(s["means"], covars, s["viewmats"], s["Ks"], s["width"],
                                                          s["height"], calc_compensations=aa)
    assert torch.equal(radii, radii_r), "radii (3.33σ per axis) differ from _torch_impl"
    vis = (radii_r > 0).all(-1)
    assert 0.5 < vis.float().mean() < 1.0
    torch.testing.assert_close(m2[vis], m2_r[vis].float(), rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(depth[vis], depth_r[vis].float(), rtol=1e-6, atol=0)
    torch.testing.assert_close(conic[vis], conic_r[vis].float(), rtol=1e-4, atol=1e-6)
    if aa:
        torch.testing.assert_close(comp[vis], comp_r[vis].float(), rtol=1e-5, atol=1e-6)
    # with opacities: gsplat's CUDA kernel culls o·ρ < 1/255 and shrinks the box to min(3.33, sqrt(2 ln(255 o ρ))) σ
    radii_o, *_ = fully_fused_projection(s["means"], covars, s["viewmats"], s["Ks"], s["width"], s["height"],
                                         calc_compensations=aa, opacities=s["opacities"])
    o = sd["opacities"][None].expand_as(depth_r) * (comp_r if aa else 1.0)
    ext = torch.sqrt(2 * torch.log((o * 255).clamp(min=1.0))).clamp(max=3.33)
    cov = torch.stack([conic_r[..., 2], conic_r[..., 0]], -1) / (conic_r[..., 0] * conic_r[..., 2]
                                                                 - conic_r[..., 1] ** 2)[..., None]
    want = torch.ceil(ext[..., None] * cov.sqrt())
    keep = vis & (o >= 1 / 255) & ((want > 0).all(-1))
    m = m2_r
    keep &= (m[..., 0] + want[..., 0] > 0) & (m[..., 0] - want[..., 0] < s["width"]) \
        & (m[..., 1] + want[..., 1] > 0) & (m[..., 1] - want[..., 1] < s["height"])
    assert torch.equal(radii_o, torch.where(keep[..., None], want, 0).to(torch.int32))
    assert (radii_o <= radii_r).all()


@pytest.mark.parametrize("rasterize_mode", ["classic", "antialiased"])
def test_warp_projection_equals_torch_projection(rasterize_mode):
    """The Warp kernel (fast path) computes what projection.py (checked against _torch_impl above) does."""
    s = random_scene(seed=3, sh_degree=2)
    aa = rasterize_mode == "antialiased"
    opts = dict(eps2d=0.3, near_plane=0.01, far_plane=1e10, radius_clip=0.5, calc_compensations=aa)
    radii, m2, depth, conic, comp, cols = warp_project(s["means"], s["quats"], s["scales"], s["opacities"],
                                                       s["colors"], s["viewmats"], s["Ks"], s["width"],
                                                       s["height"], sh_degree=2, **opts)
    covars = quat_scale_to_covars(s["quats"], s["scales"])
    radii_t, m2_t, depth_t, conic_t, comp_t = fully_fused_projection(
        s["means"], covars, s["viewmats"], s["Ks"], s["width"], s["height"], opacities=s["opacities"], **opts)
    assert torch.equal(radii, radii_t)
    vis = (radii_t > 0).all(-1)
    torch.testing.assert_close(m2[vis], m2_t[vis], rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(depth[vis], depth_t[vis], rtol=1e-6, atol=0)
    torch.testing.assert_close(conic[vis], conic_t[vis], rtol=1e-4, atol=1e-6)
    if aa:
        torch.testing.assert_close(comp[vis], comp_t[vis], rtol=1e-5, atol=1e-6)
    campos = torch.linalg.inv(s["viewmats"])[:, :3, 3]
    cols_t = torch.clamp_min(spherical_harmonics(2, s["means"][None] - campos[:, None], s["colors"][None]) + 0.5, 0)
    torch.testing.assert_close(cols[vis], cols_t[vis], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("rasterize_mode", ["classic", "antialiased"])
def test_rgb_colours_alphas_gradients(gsplat_on_cpu, rasterize_mode):
    ours, ref = _run_both(gsplat_on_cpu, random_scene(seed=0), rasterize_mode=rasterize_mode)
    _check(ours, ref)


@pytest.mark.parametrize("pose_grad", [False, True])
def test_sh_degree3_backgrounds_expected_depth(gsplat_on_cpu, pose_grad):
    """SH colours (degree 3, view-dependent per camera), backgrounds, RGB+ED. With pose_grad, viewmats
    require grad too (the torch projection path; otherwise the Warp kernel)."""
    s = random_scene(seed=5, sh_degree=3)
    bg = torch.tensor([[0.2, 0.5, 0.9], [1.0, 0.0, 0.3]])
    params = PARAMS + (("viewmats",) if pose_grad else ())
    ours, ref = _run_both(gsplat_on_cpu, s, params=params, sh_degree=3, backgrounds=bg, render_mode="RGB+ED")
    assert ours[0].shape[-1] == 4
    _check(ours, ref)


@pytest.mark.parametrize("render_mode", ["D", "RGB+D", "ED"])
def test_depth_modes_and_features(gsplat_on_cpu, render_mode):
    """Accumulated / expected depth; per-camera N-D features (C, N, 5) for RGB+D."""
    s = random_scene(seed=7, n_channels=5)
    if render_mode == "RGB+D":
        s["colors"] = torch.rand(2, *s["colors"].shape, generator=torch.Generator().manual_seed(2))
    ours, ref = _run_both(gsplat_on_cpu, s, render_mode=render_mode, rasterize_mode="antialiased")
    _check(ours, ref)


def test_one_camera_equals_its_slice_of_a_batch():
    """Batched over cameras: camera c of a C-camera call is the 1-camera call with that camera."""
    s = random_scene(seed=11, n_cameras=3)
    rc, ra, meta = rasterization(**s, packed=False)
    for c in range(3):
        s1 = dict(s, viewmats=s["viewmats"][c:c + 1], Ks=s["Ks"][c:c + 1])
        rc1, ra1, meta1 = rasterization(**s1, packed=False)
        # torch's batched matmuls round differently for other batch sizes: float32 rounding, not a bug
        torch.testing.assert_close(rc1[0], rc[c], rtol=0, atol=IMAGE_ATOL)
        torch.testing.assert_close(ra1[0], ra[c], rtol=0, atol=IMAGE_ATOL)
        assert torch.equal(meta1["radii"][0], meta["radii"][c])


def test_packed_equals_unpacked():
    """packed=True (gsplat's default): same images and gradients; meta packed by (camera, Gaussian)."""
    s = random_scene(seed=13)
    res = {}
    for packed in (False, True):
        leaves = {k: (v.clone().requires_grad_(True) if k in PARAMS else v) for k, v in s.items()}
        rc, ra, meta = rasterization(**leaves, packed=packed, absgrad=True)
        meta["means2d"].retain_grad()
        (rc.square().sum() + ra.sum()).backward()
        res[packed] = (rc.detach(), meta, {k: leaves[k].grad for k in PARAMS})
    (rc0, m0, g0), (rc1, m1, g1) = res[False], res[True]
    torch.testing.assert_close(rc1, rc0, rtol=0, atol=0)
    cam, gid = m1["camera_ids"], m1["gaussian_ids"]
    vis = (m0["radii"] > 0).all(-1)
    assert torch.equal(torch.stack([cam, gid]), torch.stack(vis.nonzero(as_tuple=True)))
    assert torch.equal(m1["radii"], m0["radii"][cam, gid])
    # the workers pull tile chunks dynamically, so per-worker gradient buffers sum in a varying order
    torch.testing.assert_close(m1["means2d"].grad, m0["means2d"].grad[cam, gid], rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(m1["means2d"].absgrad, m0["means2d"].absgrad[cam, gid], rtol=1e-5, atol=1e-7)
    for k in PARAMS:
        torch.testing.assert_close(g1[k], g0[k], rtol=1e-5, atol=1e-6)
    # absgrad sums |per-pixel gradient|, so it bounds the gradient's magnitude
    assert (m0["means2d"].absgrad >= m0["means2d"].grad.abs() - 1e-6).all()
    assert (m0["means2d"].absgrad[vis] > 0).float().mean() > 0.5


def test_tile_size_does_not_change_the_image():
    """Every pixel a Gaussian reaches with α >= 1/255 lies in its radius box, whatever the tile size."""
    s = random_scene(seed=17)
    rc16, ra16, _ = rasterization(**s, packed=False)
    for tile_size in (8, 32):
        rc, ra, meta = rasterization(**s, packed=False, tile_size=tile_size)
        assert meta["tile_width"] == -(-s["width"] // tile_size)
        torch.testing.assert_close(rc, rc16, rtol=0, atol=0)
        torch.testing.assert_close(ra, ra16, rtol=0, atol=0)
