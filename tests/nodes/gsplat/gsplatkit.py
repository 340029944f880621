"""gsplat's own torch reference (``gsplat.cuda._torch_impl``) run on the CPU, and random scenes for the tests.

gsplat's ``_rasterize_to_pixels`` calls two CUDA-only helpers: ``gsplat.cuda._wrapper.rasterize_to_indices_in_range``
(a CUDA kernel) and nerfacc's ``render_weight_from_alpha`` / ``accumulate_along_rays``. The stand-ins below are
plain torch transcriptions of them (RasterizeToIndices3DGS.cu: per pixel, the tile's Gaussians front to back,
σ >= 0 and α = min(0.999, o e^{-σ}) >= 1/255, exclusive stop at T <= 1e-4, pairs grouped by pixel; nerfacc:
exclusive transmittance per ray, weighted sums), so the reference is gsplat's code everywhere else.
The reference runs in float64; the tested rasteriser in float32.
"""

from __future__ import annotations

import sys
import types

import pytest
import torch

try:  # no silent skip: these tests are the conformance evidence
    import gsplat  # noqa: F401
    from gsplat.cuda import _torch_impl as G
    from gsplat.cuda import _wrapper as GW  # importing it builds nothing; its CUDA calls are lazy
except ImportError as exc:  # pragma: no cover
    raise ImportError("tests/nodes/gsplat compare against gsplat's own code: install it with "
                      "`pip install --no-deps gsplat==1.5.3` (the test extra pins it)") from exc

from splatbridge.gsplat import autograd as SA  # noqa: E402

GRAD_RTOL = 1e-4  # the bar: gradients to 1e-4 relative (float32 kernels vs a float64 reference)
IMAGE_ATOL = 2e-5  # float32 accumulation over ≲ 100 blended Gaussians per pixel
ALPHA_THRESHOLD = 1.0 / 255.0


@torch.no_grad()
def rasterize_to_indices_in_range(range_start, range_end, transmittances, means2d, conics, opacities, image_width,
                                  image_height, tile_size, isect_offsets, flatten_ids):
    """CPU stand-in for gsplat's CUDA ``rasterize_to_indices_in_range`` (same inputs and outputs)."""
    th, tw = isect_offsets.shape[-2:]
    I = isect_offsets.numel() // (th * tw)
    N = means2d.shape[-2]
    HW = image_width * image_height
    mu = means2d.reshape(I * N, 2)
    q = conics.reshape(I * N, 3)
    o = opacities.reshape(I * N)
    T_img = transmittances.reshape(I, HW)
    offs = isect_offsets.reshape(-1).tolist() + [len(flatten_ids)]
    block = tile_size * tile_size
    out_g, out_p = [], []
    for img in range(I):
        for t in range(th * tw):
            k0, k1 = offs[img * th * tw + t], offs[img * th * tw + t + 1]
            a, b = k0 + block * range_start, min(k1, k0 + block * range_end)
            if a >= b:
                continue
            g = flatten_ids[a:b].long()
            ty, tx = divmod(t, tw)
            ys = torch.arange(ty * tile_size, min((ty + 1) * tile_size, image_height))
            xs = torch.arange(tx * tile_size, min((tx + 1) * tile_size, image_width))
            yy, xx = torch.meshgrid(ys, xs, indexing="ij")
            pix = (yy * image_width + xx).reshape(-1)
            dx = mu[g, :1] - (xx.reshape(1, -1).to(mu.dtype) + 0.5)
            dy = mu[g, 1:] - (yy.reshape(1, -1).to(mu.dtype) + 0.5)
            qg = q[g]
            sigma = 0.5 * (qg[:, :1] * dx * dx + qg[:, 2:] * dy * dy) + qg[:, 1:2] * dx * dy
            alpha = torch.clamp_max(o[g, None] * torch.exp(-sigma), 0.999)
            ok = (sigma >= 0) & (alpha >= ALPHA_THRESHOLD)
            t_next = T_img[img, pix][None].to(alpha.dtype) * torch.cumprod(1 - torch.where(ok, alpha, 0), dim=0)
            stop = ok & (t_next <= 1e-4)
            first = torch.where(stop.any(0), stop.to(torch.int8).argmax(0), len(g))
            keep = ok & (torch.arange(len(g))[:, None] < first[None])
            pi, gi = keep.T.nonzero(as_tuple=True)  # grouped by pixel, front to back inside
            out_g.append(g[gi] % N)
            out_p.append(img * HW + pix[pi])
    gs = torch.cat(out_g) if out_g else torch.zeros(0, dtype=torch.long)
    px = torch.cat(out_p) if out_p else torch.zeros(0, dtype=torch.long)
    order = torch.sort(px, stable=True).indices
    gs, px = gs[order], px[order]
    return gs, px % HW, px // HW


def _render_weight_from_alpha(alphas, ray_indices, n_rays):
    """nerfacc: weights = α_i Π_{j<i, same ray} (1 - α_j) (ray_indices sorted), and that transmittance."""
    log1m = torch.log1p(-alphas)
    excl = torch.cumsum(log1m, 0) - log1m
    is_start = torch.ones_like(ray_indices, dtype=torch.bool)
    is_start[1:] = ray_indices[1:] != ray_indices[:-1]
    start = torch.cummax(torch.where(is_start, torch.arange(len(alphas)), 0), 0).values
    trans = torch.exp(excl - excl[start])
    return alphas * trans, trans


def _accumulate_along_rays(weights, values, ray_indices, n_rays):
    src = weights[:, None] if values is None else weights[:, None] * values
    return torch.zeros(n_rays, src.shape[-1], dtype=src.dtype).index_add(0, ray_indices, src)


@pytest.fixture
def gsplat_on_cpu(monkeypatch):
    """gsplat's torch reference with the CPU stand-ins patched in."""
    nerfacc = types.ModuleType("nerfacc")
    nerfacc.render_weight_from_alpha = _render_weight_from_alpha
    nerfacc.accumulate_along_rays = _accumulate_along_rays
    monkeypatch.setitem(sys.modules, "nerfacc", nerfacc)
    monkeypatch.setattr(GW, "rasterize_to_indices_in_range", rasterize_to_indices_in_range)
    return G


@pytest.fixture(autouse=True)
def always_split(monkeypatch):
    """Small scenes take the concurrent (several workers) path too."""
    monkeypatch.setattr(SA, "_MIN_PARALLEL_PAIRS", 0)


def reference_rasterization(means, quats, scales, opacities, colors, viewmats, Ks, width, height, *, sh_degree=None,
                            backgrounds=None, render_mode="RGB", rasterize_mode="classic", eps2d=0.3,
                            near_plane=0.01, far_plane=1e10, tile_size=16):
    """gsplat 1.5 ``rasterization``'s non-packed path written with ``_torch_impl`` functions (rendering.py's
    order of operations). Returns render_colors, render_alphas, meta (radii, means2d, depths, conics)."""
    C, N = viewmats.shape[0], means.shape[0]
    covars, _ = G._quat_scale_to_covar_preci(quats, scales, compute_preci=False)
    radii, means2d, depths, conics, comp = G._fully_fused_projection(
        means, covars, viewmats, Ks, width, height, eps2d, near_plane, far_plane,
        calc_compensations=rasterize_mode == "antialiased")
    opac = opacities[None].expand(C, N)
    if comp is not None:
        opac = opac * comp
    if sh_degree is None:
        cols = colors if colors.dim() == 3 else colors[None].expand(C, *colors.shape)
    else:
        campos = torch.inverse(viewmats)[:, :3, 3]
        dirs = means[None] - campos[:, None]
        shs = colors if colors.dim() == 4 else colors[None].expand(C, *colors.shape)
        cols = torch.clamp_min(G._spherical_harmonics(sh_degree, dirs, shs) + 0.5, 0.0)
    if render_mode in ("RGB+D", "RGB+ED"):
        cols = torch.cat([cols, depths[..., None]], -1)
        if backgrounds is not None:
            backgrounds = torch.cat([backgrounds, torch.zeros(C, 1, dtype=backgrounds.dtype)], -1)
    elif render_mode in ("D", "ED"):
        cols = depths[..., None]
        if backgrounds is not None:
            backgrounds = torch.zeros(C, 1, dtype=backgrounds.dtype)
    tw, th = -(-width // tile_size), -(-height // tile_size)
    _, isect_ids, flatten_ids = G._isect_tiles(means2d, radii, depths, tile_size, tw, th)
    offsets = G._isect_offset_encode(isect_ids, C, tw, th)
    rc, ra = G._rasterize_to_pixels(means2d, conics, cols, opac, width, height, tile_size, offsets, flatten_ids,
                                    backgrounds=backgrounds)
    if render_mode in ("ED", "RGB+ED"):
        rc = torch.cat([rc[..., :-1], rc[..., -1:] / ra.clamp(min=1e-10)], -1)
    return rc, ra, {"radii": radii, "means2d": means2d, "depths": depths, "conics": conics, "compensations": comp}


def random_scene(n=300, n_cameras=2, width=56, height=40, *, sh_degree=None, n_channels=3, seed=0):
    """N Gaussians at z ∈ [1.5, 5] in front of C cameras (a few behind and outside, to exercise culling), float32."""
    g = torch.Generator().manual_seed(seed)
    means = (torch.rand(n, 3, generator=g) - 0.5) * torch.tensor([2.4, 2.0, 3.5]) + torch.tensor([0.0, 0.0, 3.25])
    means[: n // 50, 2] = -1.0  # behind the cameras
    quats = torch.randn(n, 4, generator=g)
    scales = torch.rand(n, 3, generator=g) * 0.12 + 0.01
    opacities = torch.rand(n, generator=g) * 0.97 + 0.02
    if sh_degree is None:
        colors = torch.rand(n, n_channels, generator=g)
    else:
        colors = torch.randn(n, (sh_degree + 1) ** 2, 3, generator=g) * 0.4
    viewmats = torch.eye(4).repeat(n_cameras, 1, 1)
    for c in range(n_cameras):
        a = 0.15 * c
        viewmats[c, :3, :3] = torch.tensor([[1.0, 0, 0], [0, torch.cos(torch.tensor(a)), -torch.sin(torch.tensor(a))],
                                            [0, torch.sin(torch.tensor(a)), torch.cos(torch.tensor(a))]])
        viewmats[c, 0, 3] = 0.2 * c
    f = 0.9 * width
    Ks = torch.tensor([[f, 0, 0.47 * width], [0, f, 0.53 * height], [0, 0, 1]]).repeat(n_cameras, 1, 1)
    return {"means": means, "quats": quats, "scales": scales, "opacities": opacities, "colors": colors,
            "viewmats": viewmats, "Ks": Ks, "width": width, "height": height}


def assert_grad_close(got, want, name, rtol=GRAD_RTOL):
    """Relative L2, cosine and elementwise (slack: a fraction of the group's largest gradient)."""
    want = want.to(got.dtype)
    rel = float((got - want).norm() / want.norm())
    cos = float((got * want).sum() / (got.norm() * want.norm()))
    assert rel < rtol, f"{name}: relative L2 error {rel:.2e} (bar {rtol:.0e})"
    assert cos > 1 - 1e-6, f"{name}: cosine {cos}"
    torch.testing.assert_close(got, want, rtol=rtol, atol=rtol * float(want.abs().max()), msg=name)
