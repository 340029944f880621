"""gsplat 1.5's projection (EWA, pinhole) and spherical harmonics in torch, batched over cameras.

The maths of ``gsplat.cuda._torch_impl._fully_fused_projection`` / ``_spherical_harmonics``, plus what its
CUDA kernel adds (``ProjectionEWA3DGSFused.cu``): the opacity-aware radius (Gaussians whose opacity, with the
antialiasing compensation, is below 1/255 are culled; the box extent is min(3.33, sqrt(2 ln(255 o))) σ per
axis), ``radius_clip``, and the near/far test ``near <= z <= far``. Differentiable by torch autograd.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

ALPHA_THRESHOLD = 1.0 / 255.0  # gsplat's ALPHA_THRESHOLD
EXTENT_SIGMAS = 3.33  # gsplat's radius in σ per axis


def quat_scale_to_covars(quats: torch.Tensor, scales: torch.Tensor) -> torch.Tensor:
    """quats (N,4) wxyz (any length), scales (N,3) → world covariances (N,3,3) = R S Sᵀ Rᵀ."""
    w, x, y, z = F.normalize(quats, p=2, dim=-1).unbind(-1)
    R = torch.stack([1 - 2 * (y**2 + z**2), 2 * (x * y - w * z), 2 * (x * z + w * y),
                     2 * (x * y + w * z), 1 - 2 * (x**2 + z**2), 2 * (y * z - w * x),
                     2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x**2 + y**2)], dim=-1).reshape(-1, 3, 3)
    M = R * scales[..., None, :]
    return M @ M.transpose(-1, -2)


def fully_fused_projection(means, covars, viewmats, Ks, width: int, height: int, *, eps2d: float = 0.3,
                           near_plane: float = 0.01, far_plane: float = 1e10, radius_clip: float = 0.0,
                           calc_compensations: bool = False, opacities=None):
    """Project N Gaussians into C pinhole cameras.

    means (N,3), covars (N,3,3) world; viewmats (C,4,4) world→camera (OpenCV); Ks (C,3,3) pixels.
    Returns radii (C,N,2) int32 (0: culled), means2d (C,N,2), depths (C,N), conics (C,N,3) [a, b, c] of
    Σ'⁻¹, compensations (C,N) or None. ``opacities`` (N,) turns on gsplat's opacity-aware radius.
    """
    Rv, tv = viewmats[:, :3, :3], viewmats[:, :3, 3]
    means_c = torch.einsum("cij,nj->cni", Rv, means) + tv[:, None, :]
    covars_c = torch.einsum("cij,njk,clk->cnil", Rv, covars, Rv)
    tx, ty, tz = means_c.unbind(-1)
    z_ok = (tz >= near_plane) & (tz <= far_plane) & (tz > 0)
    tz = torch.where(z_ok, tz, torch.ones_like(tz))  # culled entries stay finite, so their zero grads stay zero
    fx, fy = Ks[:, 0, 0, None], Ks[:, 1, 1, None]
    cx, cy = Ks[:, 0, 2, None], Ks[:, 1, 2, None]
    tan_fovx, tan_fovy = 0.5 * width / fx, 0.5 * height / fy
    lim_x_pos, lim_x_neg = (width - cx) / fx + 0.3 * tan_fovx, cx / fx + 0.3 * tan_fovx
    lim_y_pos, lim_y_neg = (height - cy) / fy + 0.3 * tan_fovy, cy / fy + 0.3 * tan_fovy
    txc = tz * torch.clamp(tx / tz, min=-lim_x_neg, max=lim_x_pos)
    tyc = tz * torch.clamp(ty / tz, min=-lim_y_neg, max=lim_y_pos)
    O = torch.zeros_like(tz)
    tz2 = tz**2
    J = torch.stack([fx / tz, O, -fx * txc / tz2, O, fy / tz, -fy * tyc / tz2], dim=-1).reshape(*tz.shape, 2, 3)
    cov2d = J @ covars_c @ J.transpose(-1, -2)
    means2d = torch.stack([fx * tx / tz + cx, fy * ty / tz + cy], dim=-1)
    det_orig = cov2d[..., 0, 0] * cov2d[..., 1, 1] - cov2d[..., 0, 1] * cov2d[..., 1, 0]
    cov2d = cov2d + torch.eye(2, dtype=cov2d.dtype) * eps2d
    det_raw = cov2d[..., 0, 0] * cov2d[..., 1, 1] - cov2d[..., 0, 1] * cov2d[..., 1, 0]
    det = det_raw.clamp(min=1e-10)
    compensations = torch.sqrt(torch.clamp(det_orig / det, min=0.0)) if calc_compensations else None
    conics = torch.stack([cov2d[..., 1, 1] / det, -(cov2d[..., 0, 1] + cov2d[..., 1, 0]) / 2.0 / det,
                          cov2d[..., 0, 0] / det], dim=-1)
    depths = means_c[..., 2]
    with torch.no_grad():
        valid = z_ok & (det_raw > 0)
        extend = torch.full_like(tz, EXTENT_SIGMAS)
        if opacities is not None:
            o = opacities.detach()[None, :].expand_as(tz)
            if compensations is not None:
                o = o * compensations.detach()
            valid &= o >= ALPHA_THRESHOLD
            extend = torch.minimum(extend, torch.sqrt(2.0 * torch.log(o.clamp(min=ALPHA_THRESHOLD) / ALPHA_THRESHOLD)))
        rx = torch.ceil(extend * torch.sqrt(cov2d[..., 0, 0].detach().clamp(min=0)))
        ry = torch.ceil(extend * torch.sqrt(cov2d[..., 1, 1].detach().clamp(min=0)))
        valid &= ~((rx <= radius_clip) & (ry <= radius_clip))
        m = means2d.detach()
        valid &= (m[..., 0] + rx > 0) & (m[..., 0] - rx < width) & (m[..., 1] + ry > 0) & (m[..., 1] - ry < height)
        radii = torch.where(valid[..., None], torch.stack([rx, ry], dim=-1), torch.zeros_like(m)).to(torch.int32)
    return radii, means2d, depths, conics, compensations


def _sh_bases(n_bases: int, dirs: torch.Tensor) -> torch.Tensor:
    """Real SH bases at unit directions (..., 3) → (..., n_bases), gsplat's ``_eval_sh_bases_fast`` (degree ≤ 4)."""
    x, y, z = dirs.unbind(-1)
    out = [torch.full_like(x, 0.2820947917738781)]
    if n_bases > 1:
        a = -0.48860251190292
        out += [a * y, -a * z, a * x]
    if n_bases > 4:
        z2 = z * z
        b = -1.092548430592079 * z
        c1, s1 = x * x - y * y, 2 * x * y
        out += [0.5462742152960395 * s1, b * y, 0.9461746957575601 * z2 - 0.3153915652525201, b * x,
                0.5462742152960395 * c1]
    if n_bases > 9:
        tc = -2.285228997322329 * z2 + 0.4570457994644658
        tb = 1.445305721320277 * z
        c2, s2 = x * c1 - y * s1, x * s1 + y * c1
        out += [-0.5900435899266435 * s2, tb * s1, tc * y, z * (1.865881662950577 * z2 - 1.119528997770346), tc * x,
                tb * c1, -0.5900435899266435 * c2]
    if n_bases > 16:
        td = z * (-4.683325804901025 * z2 + 2.007139630671868)
        tc3 = 3.31161143515146 * z2 - 0.47308734787878
        tb3 = -1.770130769779931 * z
        c3, s3 = x * c2 - y * s2, x * s2 + y * c2
        p20 = (1.984313483298443 * z2 * (1.865881662950577 * z2 - 1.119528997770346)
               + -1.006230589874905 * (0.9461746957575601 * z2 - 0.3153915652525201))
        out += [0.6258357354491763 * s3, tb3 * s2, tc3 * s1, td * y, p20, td * x, tc3 * c1, tb3 * c2,
                0.6258357354491763 * c3]
    return torch.stack(out[:n_bases], dim=-1)


def spherical_harmonics(degree: int, dirs: torch.Tensor, coeffs: torch.Tensor) -> torch.Tensor:
    """Colour of SH coefficients coeffs (..., K, 3) seen along dirs (..., 3) (normalised here), bands 0..degree."""
    n_bases = (degree + 1) ** 2
    bases = _sh_bases(n_bases, F.normalize(dirs, p=2, dim=-1))
    return (bases[..., None] * coeffs[..., :n_bases, :]).sum(dim=-2)
