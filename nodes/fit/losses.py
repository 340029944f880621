"""Image losses and Gaussian regularisers for fitting: L1, SSIM / D-SSIM, flatness, opacity entropy,
depth-normal consistency.

SSIM follows Wang et al. 2004 with an 11-tap Gaussian window (sigma 1.5), K1 = 0.01, K2 = 0.03 and a data
range of 1. ``padding="valid"`` reproduces ``skimage.metrics.structural_similarity(gaussian_weights=True,
sigma=1.5, use_sample_covariance=False, data_range=1)`` exactly (skimage crops the 5-pixel border before
averaging); ``padding="reflect"`` gives skimage's full SSIM map (used for masked means); ``padding="zeros"``
is the INRIA 3DGS training loss.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from splatbridge.artifacts.metrics import psnr_from_mse  # noqa: F401  (the trainer logs losses.psnr_from_mse)

SSIM_WINDOW = 11  # taps; skimage: radius = int(truncate * sigma + 0.5) = 5 with truncate 3.5
SSIM_SIGMA = 1.5
SSIM_C1 = (0.01 * 1.0) ** 2  # K1 * data_range, squared
SSIM_C2 = (0.03 * 1.0) ** 2


def _gaussian_taps(window: int = SSIM_WINDOW, sigma: float = SSIM_SIGMA, dtype=torch.float32) -> torch.Tensor:
    x = torch.arange(window, dtype=torch.float64) - (window - 1) / 2
    g = torch.exp(-0.5 * (x / sigma) ** 2)
    return (g / g.sum()).to(dtype)


def _blur(x: torch.Tensor, taps: torch.Tensor, padding: str) -> torch.Tensor:
    """Separable Gaussian blur of (B, C, H, W) images."""
    r = (len(taps) - 1) // 2
    C = x.shape[1]
    if padding == "reflect":
        # scipy.ndimage's 'reflect' (d c b a | a b c d) repeats the edge sample, unlike torch's 'reflect'
        x = torch.cat([x[..., :, :r].flip(-1), x, x[..., :, -r:].flip(-1)], dim=-1)
        x = torch.cat([x[..., :r, :].flip(-2), x, x[..., -r:, :].flip(-2)], dim=-2)
        pad = 0
    elif padding == "zeros":
        pad = r
    elif padding == "valid":
        pad = 0
    else:
        raise ValueError(f"padding must be 'valid', 'reflect' or 'zeros', got {padding!r}")
    kx = taps.to(x.dtype).view(1, 1, 1, -1).expand(C, 1, 1, -1)
    ky = taps.to(x.dtype).view(1, 1, -1, 1).expand(C, 1, -1, 1)
    x = F.conv2d(x, kx, padding=(0, pad), groups=C)
    return F.conv2d(x, ky, padding=(pad, 0), groups=C)


def ssim_map(a: torch.Tensor, b: torch.Tensor, *, padding: str = "zeros") -> torch.Tensor:
    """Per-pixel, per-channel SSIM of two images.

    a, b : (H, W, 3) or (B, H, W, 3) float tensors in [0, 1]
    returns (B, 3, H', W') (H' = H - 10 for ``padding="valid"``, else H)
    """
    if a.shape != b.shape:
        raise ValueError(f"ssim: image shapes differ, {tuple(a.shape)} vs {tuple(b.shape)}")
    if a.ndim == 3:
        a, b = a[None], b[None]
    a = a.permute(0, 3, 1, 2)
    b = b.permute(0, 3, 1, 2)
    taps = _gaussian_taps(dtype=a.dtype)
    mu_a, mu_b = _blur(a, taps, padding), _blur(b, taps, padding)
    saa = _blur(a * a, taps, padding) - mu_a * mu_a
    sbb = _blur(b * b, taps, padding) - mu_b * mu_b
    sab = _blur(a * b, taps, padding) - mu_a * mu_b
    num = (2 * mu_a * mu_b + SSIM_C1) * (2 * sab + SSIM_C2)
    den = (mu_a * mu_a + mu_b * mu_b + SSIM_C1) * (saa + sbb + SSIM_C2)
    return num / den


def ssim(a: torch.Tensor, b: torch.Tensor, *, padding: str = "zeros") -> torch.Tensor:
    """Mean SSIM (scalar tensor); ``padding="valid"`` matches skimage's ``structural_similarity``."""
    return ssim_map(a, b, padding=padding).mean()


def l1(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a - b).abs().mean()


def photometric_loss(pred: torch.Tensor, target: torch.Tensor, lambda_dssim: float) -> torch.Tensor:
    """3DGS image loss (1 - lambda) * L1 + lambda * (1 - SSIM), zero-padded SSIM as in INRIA's code.

    (H, W, 3) images with lambda > 0 take ``_PhotometricFn`` (the same value, its gradient in closed form:
    ~2x cheaper than autograd through the blurs); anything else the plain composition of ``l1`` and ``ssim``."""
    if (lambda_dssim > 0 and pred.ndim == 3 and pred.shape[-1] == 3 and pred.shape == target.shape
            and pred.dtype in (torch.float32, torch.float64) and target.dtype == pred.dtype
            and not target.requires_grad and pred.device.type == "cpu"):
        return _PhotometricFn.apply(pred, target, float(lambda_dssim))
    return _photometric_autograd(pred, target, lambda_dssim)


def _photometric_autograd(pred: torch.Tensor, target: torch.Tensor, lambda_dssim: float) -> torch.Tensor:
    """``photometric_loss`` by plain autograd (the reference ``_PhotometricFn`` is tested against)."""
    loss = (1.0 - lambda_dssim) * l1(pred, target)
    if lambda_dssim > 0:
        loss = loss + lambda_dssim * (1.0 - ssim(pred, target, padding="zeros"))
    return loss


_BANDS: dict[tuple, torch.Tensor] = {}


def _band(n: int, dtype) -> torch.Tensor:
    """(n, n) symmetric banded matrix of the zero-padded Gaussian blur along one axis: x @ M blurs rows.
    One BLAS matmul per axis is ~5x faster on CPU than a depthwise conv2d over 15 channels."""
    key = (n, dtype)
    m = _BANDS.get(key)
    if m is None:
        taps = _gaussian_taps(dtype=torch.float64)
        r = (len(taps) - 1) // 2
        d = torch.arange(n)[:, None] - torch.arange(n)[None, :]
        m = torch.where(d.abs() <= r, taps[(d + r).clamp(0, 2 * r)], torch.zeros((), dtype=torch.float64))
        m = _BANDS[key] = m.to(dtype).contiguous()
    return m


BLUR_BLOCK = 32  # output rows / columns per GEMM of _blur_band (0: one GEMM per axis, as before issue 19's last wave)


def _blur_band(x: torch.Tensor) -> torch.Tensor:
    """Zero-padded separable Gaussian blur of (H, K, W) images (K of them, rows outermost) by the banded
    matrices (symmetric: the blur is its own adjoint), as GEMMs on strided views, no batched matmul and no copy.

    Issue 19: each axis is cut into blocks of BLUR_BLOCK outputs, and a block multiplies only the rows of the band
    matrix it reaches (the block ± the 5-tap radius): at 128² that is 42 of 128, so ~3x fewer multiply-adds, and
    the blur of the fit's loss ran 1.9x faster. The products left out are exact zeros of the band; at 48²-128² the
    loss and gradient are the whole-matrix GEMM's bytes, at some other sizes (256², 45×70) the gradient's last
    digits differ (BLAS sums a shorter row in another order)."""
    H, K, W = x.shape
    m_w, m_h = _band(W, x.dtype), _band(H, x.dtype)
    flat = x.reshape(H * K, W)
    rows = torch.empty(H * K, W, dtype=x.dtype)
    for c0, c1, lo, hi in _blocks(W):
        torch.mm(flat[:, lo:hi], m_w[lo:hi, c0:c1], out=rows[:, c0:c1])
    rows = rows.view(H, K * W)
    out = torch.empty(H, K * W, dtype=x.dtype)
    for r0, r1, lo, hi in _blocks(H):
        torch.mm(m_h[r0:r1, lo:hi], rows[lo:hi], out=out[r0:r1])
    return out.view(H, K, W)


def _blocks(n: int) -> list[tuple[int, int, int, int]]:
    """(first, end) of each block of outputs along an axis of n, with (first, end) of the inputs it reads."""
    r = (SSIM_WINDOW - 1) // 2
    step = BLUR_BLOCK if BLUR_BLOCK > 0 else n
    return [(a, min(n, a + step), max(0, a - r), min(n, a + step + r)) for a in range(0, n, step)]


class _PhotometricFn(torch.autograd.Function):
    """(1 - λ)·L1 + λ·(1 - SSIM) of (H, W, 3) images (zero padding), with ∂/∂pred computed in the forward.

    With μ = G a, P = G a², Q = G ab (G: the blur, self-adjoint with zero padding), σ_ab = Q − μ_a μ_b,
    S = A1·A2 / (B1·B2), A1 = 2μ_aμ_b + C1, A2 = 2σ_ab + C2, B1 = μ_a² + μ_b² + C1, B2 = σ_aa + σ_bb + C2:
    ∂S/∂Q = 2S/A2, ∂S/∂P = −S/B2, ∂S/∂μ_a = 2S(μ_b/A1 − μ_b/A2 − μ_a/B1 + μ_a/B2), and
    ∂L/∂a = G(∂L/∂μ_a) + 2a·G(∂L/∂P) + b·G(∂L/∂Q) + (1 − λ)·sign(a − b)/n (as fused-ssim does)."""

    @staticmethod
    def forward(ctx, pred, target, lam):
        H, W, C = pred.shape
        dt = pred.dtype
        a = pred.detach().permute(0, 2, 1)  # (H, 3, W): rows outermost, so both blur passes are plain GEMMs
        b = target.detach().permute(0, 2, 1)
        st = torch.empty(H, 5, C, W, dtype=dt)  # a, b, a², b², ab (in-place ops below: fewer temporaries)
        st[:, 0] = a
        st[:, 1] = b
        torch.mul(a, a, out=st[:, 2])
        torch.mul(b, b, out=st[:, 3])
        torch.mul(a, b, out=st[:, 4])
        mu_a, mu_b, p_a, p_b, q = _blur_band(st.view(H, 5 * C, W)).view(H, 5, C, W).unbind(1)
        mab = mu_a * mu_b
        maa = mu_a * mu_a
        mbb = mu_b * mu_b
        a1 = mab * 2.0
        a1 += SSIM_C1
        a2 = q - mab
        a2 *= 2.0
        a2 += SSIM_C2
        b1 = maa + mbb
        b1 += SSIM_C1
        b2 = p_a - maa
        b2 += p_b
        b2 -= mbb
        b2 += SSIM_C2
        s = (a1 * a2).div_(b1 * b2)
        n = s.numel()
        d = a - b
        loss = (1.0 - lam) * d.abs().mean() + lam * (1.0 - s.mean())
        if ctx.needs_input_grad[0]:
            ks = s.mul_(-lam / n)  # s is not needed after the mean
            g = torch.empty(H, 3, C, W, dtype=dt)  # ∂L/∂μ_a, ∂L/∂(G a²), ∂L/∂(G ab)
            t_b2 = torch.div(ks, b2, out=g[:, 1])
            t_a2 = torch.div(ks, a2, out=g[:, 2])
            g_m = ks / a1
            g_m -= t_a2
            g_m *= mu_b
            x = ks / b1
            torch.sub(t_b2, x, out=x)
            x *= mu_a
            g_m += x
            g_m *= 2.0
            g[:, 0] = g_m
            g[:, 1].neg_()
            g[:, 2].mul_(2.0)
            gm, gp, gq = _blur_band(g.view(H, 3 * C, W)).view(H, 3, C, W).unbind(1)
            grad = a * 2.0
            grad *= gp
            grad.addcmul_(b, gq)
            grad += gm
            grad.add_(torch.sign(d), alpha=(1.0 - lam) / n)
            ctx.save_for_backward(grad.permute(0, 2, 1))
        return loss

    @staticmethod
    def backward(ctx, g_out):
        (grad,) = ctx.saved_tensors
        return g_out * grad, None, None


# ---------------------------------------------------------------------------------------------
# regularisers on the Gaussians themselves


def opacity_entropy(logit_opacities: torch.Tensor) -> torch.Tensor:
    """Mean binary entropy of the opacities (nats): pushes each splat to fully opaque or transparent,
    so pruning removes the ones that only haze the surface."""
    o = torch.sigmoid(logit_opacities).clamp(1e-6, 1 - 1e-6)
    return -(o * torch.log(o) + (1 - o) * torch.log(1 - o)).mean()


def flatness(log_scales: torch.Tensor, extent: float) -> torch.Tensor:
    """Mean smallest standard deviation over the scene extent: flattens ellipsoids into surface discs
    (the normal axis is the shortest one), the seed's fix for "Gaussians thick across the surface"."""
    return torch.exp(log_scales).min(dim=1).values.mean() / extent


def depth_normal_consistency(depth: torch.Tensor, normal: torch.Tensor, alpha: torch.Tensor,
                             w2c: torch.Tensor, intrinsics: torch.Tensor) -> torch.Tensor:
    """2DGS-style consistency 1 - <n_rendered, n_from_depth>, alpha-weighted, over interior pixels.

    depth : (H, W) expected camera-z depth; normal : (H, W, 3) world-frame rendered normal;
    alpha : (H, W); w2c (4, 4) OpenCV; intrinsics (4,) fx fy cx cy. The normal from depth is the cross
    product of the finite differences of the back-projected points, turned into the world frame and
    flipped to face the camera. Gradients flow through whichever inputs carry them.
    """
    H, W = depth.shape
    fx, fy, cx, cy = intrinsics
    v, u = torch.meshgrid(torch.arange(H, dtype=depth.dtype) + 0.5, torch.arange(W, dtype=depth.dtype) + 0.5,
                          indexing="ij")
    pts = torch.stack([(u - cx) / fx * depth, (v - cy) / fy * depth, depth], dim=-1)  # camera frame
    dx = pts[1:-1, 2:] - pts[1:-1, :-2]
    dy = pts[2:, 1:-1] - pts[:-2, 1:-1]
    n_cam = torch.linalg.cross(dx, dy, dim=-1)
    n_cam = n_cam / n_cam.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    # face the camera: camera looks along +z, so a visible surface normal has negative z
    n_cam = torch.where(n_cam[..., 2:3] > 0, -n_cam, n_cam)
    R = w2c[:3, :3]
    n_world = n_cam @ R  # R^T n  (row vectors)
    n_r = normal[1:-1, 1:-1]
    n_r = n_r / n_r.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    # only where the pixel and its four neighbours are covered (no depth cliffs against the background)
    cov = (alpha > 0.5).to(depth.dtype)
    m = cov[1:-1, 1:-1] * cov[1:-1, 2:] * cov[1:-1, :-2] * cov[2:, 1:-1] * cov[:-2, 1:-1]
    w = alpha[1:-1, 1:-1] * m
    return ((1.0 - (n_r * n_world).sum(-1)) * w).sum() / w.sum().clamp_min(1.0)
