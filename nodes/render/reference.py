"""Dense pure-torch splat rasteriser: every Gaussian x every pixel, autograd; the oracle for the Warp path.

``rasterize_dense`` has exactly the signature and outputs of ``autograd.rasterize`` (the rasteriser
contract, docs/rasteriser.md). It is slow (O(N·H·W) memory and time) and meant for tests, for tiny
scenes and as the definition of what the Warp kernels compute:

* projection: camera point t = W m + T (OpenCV), EWA ``Σ' = J W Σ Wᵀ Jᵀ + 0.3 I`` with the 3DGS
  frustum clamp of x/z, y/z to ±1.3·tan(half fov) inside J only; Gaussians with z <= near, with
  opacity o <= 1/255, or whose extent box misses the image are culled (radius 0);
* cut-off: a pair (Gaussian, pixel) counts iff α = min(0.99, o·exp(-d·Σ'⁻¹·d / 2)) >= 1/255 (the 1/255
  rule alone, tile independent); its extent is the ellipse d·Σ'⁻¹·d <= cut = 2 ln(255 o) (opacity-aware,
  gsplat/StopThePop tight bounds), radius = ⌈√(cut·λ_max)⌉;
* compositing front to back by camera z; a Gaussian is dropped, with all behind it, once including
  it would bring the transmittance below 1e-4 (INRIA/gsplat early stop);
* colour = max(0, SH(view dir) + 0.5), view dir = normalize(mean - camera centre), INRIA SH basis.

Issue-6 modes (``mode="surfel"``, ``part_weights``/``part_alpha``, ``mesh_depth``/``mesh_rgb``) go through
``_rasterize_dense_modes``: ``surfel_project`` + ``_pairs_surfel`` (2DGS ray–splat pairs) or
``_pairs_3dgs``, then ``blend_pairs``; maths in docs/rasteriser.md "Modes".
"""

from __future__ import annotations

import math

import numpy as np
import torch

from splatbridge import InputError
from splatbridge.artifacts.sh import SH_C0, SH_C1, SH_C2, SH_C3

LOWPASS = 0.3            # added to the 2D covariance diagonal (pixels²), anti-aliasing as in 3DGS
ALPHA_MIN = 1.0 / 255.0  # smaller alphas are skipped (their contribution is below 8-bit resolution); the only cut
ALPHA_MAX = 0.99         # clamp, keeps 1 - α away from 0 so the backward can divide by it
T_MIN = 1e-4             # early stop: transmittance floor
FRUSTUM_CLAMP = 1.3      # J uses x/z clamped to ±1.3·tan(half fov) (3DGS), stabilises off-screen Gaussians
DEPTH_ALPHA_MIN = 1e-4   # expected depth is 0 where alpha is below this
PART_ALPHA_MIN = 0.5     # part_id is -1 where alpha is below this


# --------------------------------------------------------------------------------------------------
# input checks (shared with autograd.rasterize)


def check_inputs(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height,
                 sh_degree, background, part_id, absgrad_accum, where: str = "rasterize") -> int:
    """Validate every contract input at once; returns the SH degree to use. Raises InputError."""
    problems = []

    def shape_of(t):
        return tuple(t.shape) if isinstance(t, torch.Tensor) else None

    N = shape_of(means)[0] if shape_of(means) is not None and len(shape_of(means)) == 2 else None
    specs = [("means", means, (N, 3)), ("log_scales", log_scales, (N, 3)), ("quats", quats, (N, 4)),
             ("logit_opacities", logit_opacities, (N,)), ("w2c", w2c, (4, 4)), ("intrinsics", intrinsics, (4,))]
    for name, t, shp in specs:
        s = shape_of(t)
        if s is None:
            problems.append(f"'{name}' must be a torch.Tensor, got {type(t).__name__}")
        elif len(s) != len(shp) or any(e is not None and e != g for e, g in zip(shp, s)):
            problems.append(f"'{name}' must have shape {tuple('N' if e is None else e for e in shp)} with N={N}, got {s}")
        elif not t.is_floating_point():
            problems.append(f"'{name}' must be a float tensor, got {t.dtype}")
    s = shape_of(sh)
    K = None
    if s is None:
        problems.append(f"'sh' must be a torch.Tensor, got {type(sh).__name__}")
    elif len(s) != 3 or s[0] != N or s[2] != 3 or s[1] < 1:
        problems.append(f"'sh' must have shape (N, K, 3) with N={N}, K >= 1, got {s}")
    else:
        K = s[1]
    degree = 0
    if K is not None:
        if sh_degree is None:
            d = int(round(math.sqrt(K))) - 1
            if (d + 1) ** 2 != K or d > 3:
                problems.append(f"'sh' has K={K} coefficients; K must be 1, 4, 9 or 16 (degree 0-3) when sh_degree is None")
            degree = d
        else:
            degree = int(sh_degree)
            if not 0 <= degree <= 3 or (degree + 1) ** 2 > K:
                problems.append(f"sh_degree={sh_degree} needs 0 <= degree <= 3 and (degree+1)^2 <= K={K}")
    if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
        problems.append(f"width/height must be positive ints, got {width!r} x {height!r}")
    if background is not None and shape_of(background) != (3,):
        problems.append(f"'background' must be a (3,) tensor or None, got {shape_of(background) or type(background).__name__}")
    if part_id is not None and (shape_of(part_id) != (N,) or part_id.is_floating_point()):
        problems.append(f"'part_id' must be an (N,) integer tensor with N={N}, got {shape_of(part_id)} {getattr(part_id, 'dtype', '')}")
    if absgrad_accum is not None and shape_of(absgrad_accum) != (N,):
        problems.append(f"'absgrad_accum' must be an (N,) float tensor with N={N}, got {shape_of(absgrad_accum)}")
    if intrinsics is not None and shape_of(intrinsics) == (4,) and not bool((intrinsics[:2] > 0).all()):
        problems.append(f"'intrinsics' fx, fy must be > 0, got {intrinsics.tolist()}")
    if problems:
        raise InputError(f"{where}: {len(problems)} problem(s) with the inputs:\n" + "\n".join(f"  - {p}" for p in problems))
    return degree


# --------------------------------------------------------------------------------------------------
# per-Gaussian pieces (torch, differentiable)


def quat_to_rotmat(quats: torch.Tensor) -> torch.Tensor:
    """(N, 4) wxyz (any length) -> (N, 3, 3) rotation matrices of the normalised quaternions."""
    q = quats / quats.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], -1).reshape(-1, 3, 3)


def eval_sh(sh: torch.Tensor, dirs: torch.Tensor, degree: int) -> torch.Tensor:
    """(N, K, 3) coefficients, (N, 3) unit directions -> (N, 3) SH value (INRIA basis, without +0.5)."""
    out = SH_C0 * sh[:, 0]
    if degree < 1:
        return out
    x, y, z = (dirs[:, i:i + 1] for i in range(3))
    out = out - SH_C1 * y * sh[:, 1] + SH_C1 * z * sh[:, 2] - SH_C1 * x * sh[:, 3]
    if degree < 2:
        return out
    xx, yy, zz, xy, yz, xz = x * x, y * y, z * z, x * y, y * z, x * z
    out = (out + SH_C2[0] * xy * sh[:, 4] + SH_C2[1] * yz * sh[:, 5] + SH_C2[2] * (2 * zz - xx - yy) * sh[:, 6]
           + SH_C2[3] * xz * sh[:, 7] + SH_C2[4] * (xx - yy) * sh[:, 8])
    if degree < 3:
        return out
    return (out + SH_C3[0] * y * (3 * xx - yy) * sh[:, 9] + SH_C3[1] * xy * z * sh[:, 10]
            + SH_C3[2] * y * (4 * zz - xx - yy) * sh[:, 11] + SH_C3[3] * z * (2 * zz - 3 * xx - 3 * yy) * sh[:, 12]
            + SH_C3[4] * x * (4 * zz - xx - yy) * sh[:, 13] + SH_C3[5] * z * (xx - yy) * sh[:, 14]
            + SH_C3[6] * x * (xx - 3 * yy) * sh[:, 15])


def project(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height, degree, near, oscale=None):
    """Per-Gaussian screen-space quantities (differentiable where it matters).

    Returns a dict: mean2d (N,2) pixels, conic (N,3) [a, b, c] of Σ'⁻¹ = [[a, b], [b, c]], depth (N,) camera z,
    opacity (N,), colors (N,3), normals (N,3) world shortest axis facing the camera (no grad),
    radii (N,) int32 (0 = culled), visible (N,) bool.
    """
    dt = means.dtype
    w2c = w2c.to(dt)
    fx, fy, cx, cy = intrinsics.to(dt).unbind(0)
    Rcw, tcw = w2c[:3, :3], w2c[:3, 3]
    t = means @ Rcw.T + tcw
    z = t[:, 2]
    zs = torch.where(z > near, z, torch.ones_like(z))  # safe divisor for culled ones
    u = fx * t[:, 0] / zs + cx
    v = fy * t[:, 1] / zs + cy
    mean2d = torch.stack([u, v], -1)

    R = quat_to_rotmat(quats)
    S = torch.exp(log_scales)
    M = R * S[:, None, :]                       # R diag(s)
    cov3 = M @ M.transpose(1, 2)
    limx = FRUSTUM_CLAMP * 0.5 * width / fx
    limy = FRUSTUM_CLAMP * 0.5 * height / fy
    tx = zs * torch.clamp(t[:, 0] / zs, -limx, limx)
    ty = zs * torch.clamp(t[:, 1] / zs, -limy, limy)
    zero = torch.zeros_like(zs)
    J = torch.stack([fx / zs, zero, -fx * tx / (zs * zs), zero, fy / zs, -fy * ty / (zs * zs)], -1).reshape(-1, 2, 3)
    JW = J @ Rcw
    cov2 = JW @ cov3 @ JW.transpose(1, 2)
    a = cov2[:, 0, 0] + LOWPASS
    b = cov2[:, 0, 1]
    c = cov2[:, 1, 1] + LOWPASS
    det = a * c - b * b
    dets = torch.where(det > 0, det, torch.ones_like(det))
    conic = torch.stack([c / dets, -b / dets, a / dets], -1)

    opacity = torch.sigmoid(logit_opacities) if oscale is None else torch.sigmoid(logit_opacities) * oscale
    with torch.no_grad():
        cut = extent_cutoff(opacity.detach())
        mid = 0.5 * (a + c)
        lam = mid + torch.sqrt(torch.clamp(mid * mid - det, min=0.0))
        radius = torch.ceil(torch.sqrt(cut.clamp_min(0.0) * torch.clamp(lam, min=0.0)))
        visible = (z > near) & (det > 0) & (cut > 0)
        visible &= (u + radius > 0) & (u - radius < width) & (v + radius > 0) & (v - radius < height)
        radii = torch.where(visible, radius, torch.zeros_like(radius)).to(torch.int32)

        cam = -Rcw.T @ tcw
        idx = torch.argmin(log_scales, dim=-1)
        n = torch.gather(R, 2, idx[:, None, None].expand(-1, 3, 1))[:, :, 0]
        flip = ((cam[None] - means) * n).sum(-1) < 0
        normals = torch.where(flip[:, None], -n, n)

    dirs = means - cam[None]
    dirs = dirs / dirs.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    colors = torch.clamp_min(eval_sh(sh.to(dt), dirs, degree) + 0.5, 0.0)
    return {"mean2d": mean2d, "conic": conic, "depth": z, "opacity": opacity,
            "colors": colors, "normals": normals, "radii": radii, "visible": visible}


def extent_cutoff(opacity: torch.Tensor) -> torch.Tensor:
    """(N,) Mahalanobis extent 2 ln(255 o): o·exp(−cut/2) = 1/255, so α >= 1/255 exactly inside it
    (<= 0: the Gaussian never reaches 1/255 and is culled). Opacity-aware tight bound (gsplat, StopThePop)."""
    return 2.0 * torch.log(torch.clamp_min(opacity / ALPHA_MIN, 1e-30))


def composite(proj, pix_x, pix_y, background, part_id):
    """Front-to-back compositing of the visible, depth-sorted Gaussians over a set of pixels.

    pix_x, pix_y : (P,) pixel-centre coordinates. Returns per-pixel rgb (P,3), alpha, depth, median_depth,
    normal (P,3), part (P,) int32 and the final transmittance (P,).
    """
    mean2d, conic, depth = proj["mean2d"], proj["conic"], proj["depth"]
    dx = pix_x[None, :] - mean2d[:, 0:1]            # (N, P)
    dy = pix_y[None, :] - mean2d[:, 1:2]
    maha = conic[:, 0:1] * dx * dx + 2 * conic[:, 1:2] * dx * dy + conic[:, 2:3] * dy * dy
    alpha = torch.clamp_max(proj["opacity"][:, None] * torch.exp(-0.5 * maha), ALPHA_MAX)
    with torch.no_grad():
        valid = alpha >= ALPHA_MIN
    alpha = torch.where(valid, alpha, torch.zeros_like(alpha))
    t_after = torch.cumprod(1 - alpha, dim=0)
    with torch.no_grad():
        keep = t_after >= T_MIN                     # a prefix per pixel (t_after is non-increasing)
    alpha = torch.where(keep, alpha, torch.zeros_like(alpha))
    t_after = torch.cumprod(1 - alpha, dim=0)
    t_before = torch.cat([torch.ones_like(t_after[:1]), t_after[:-1]], 0)
    w = alpha * t_before                            # (N, P) blend weights
    t_final = t_after[-1] if len(t_after) else torch.ones_like(pix_x)
    rgb = w.T @ proj["colors"]
    if background is not None:
        rgb = rgb + t_final[:, None] * background.to(rgb.dtype)[None]
    acc = 1 - t_final
    dsum = (w * depth[:, None]).sum(0)
    depth_px = torch.where(acc >= DEPTH_ALPHA_MIN, dsum / torch.clamp_min(acc, 1e-8), torch.zeros_like(acc))
    with torch.no_grad():
        normal = w.T @ proj["normals"]
        crossed = (t_after <= 0.5) & keep
        if len(depth):
            first = torch.argmax(crossed.to(torch.int8), dim=0)
            median = torch.where(crossed.any(0), depth[first], torch.zeros_like(acc))
        else:
            median = torch.zeros_like(acc)
        if part_id is None or len(depth) == 0:
            part = torch.full(acc.shape, -1, dtype=torch.int32)
        else:
            best = torch.argmax(w, dim=0)
            part = torch.where(acc >= PART_ALPHA_MIN, part_id.to(torch.int32)[best], torch.full_like(best, -1).to(torch.int32))
    return {"rgb": rgb, "alpha": acc, "depth": depth_px, "median_depth": median, "normal": normal,
            "part_id": part.to(torch.int32), "t_final": t_final, "w": w}


def _sorted_visible(proj, part_id):
    """Indices of visible Gaussians sorted front to back (stable by index on equal depth)."""
    vis = torch.nonzero(proj["visible"]).flatten()
    order = torch.sort(proj["depth"].detach()[vis], stable=True).indices
    return vis[order]


def _select(proj, idx):
    return {k: v[idx] for k, v in proj.items()}


# --------------------------------------------------------------------------------------------------
# the contract entry point


def rasterize_dense(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width: int, height: int, *,
                    sh_degree: int | None = None, background=None, part_id=None, near: float = 0.01,
                    absgrad_accum=None, mode: str = "3dgs", part_weights=None, part_alpha: bool = False,
                    mesh_depth=None, mesh_rgb=None) -> dict[str, torch.Tensor]:
    """Render one camera by evaluating every visible Gaussian at every pixel (torch autograd).

    means (N,3), log_scales (N,3), quats (N,4 wxyz), logit_opacities (N,), sh (N,K,3): float tensors
    (float32, or float64 for finite-difference checks); w2c (4,4) OpenCV world->camera;
    intrinsics (4,) [fx, fy, cx, cy] pixels. Returns rgb (H,W,3), alpha (H,W), depth (H,W),
    median_depth (H,W), normal (H,W,3), part_id (H,W) int32, radii (N,) int32 — see docs/rasteriser.md.
    """
    degree = check_inputs(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height,
                          sh_degree, background, part_id, absgrad_accum, where="rasterize_dense")
    dt = means.dtype
    modes = mode != "3dgs" or part_weights is not None or part_alpha or mesh_depth is not None
    if modes:
        return _rasterize_dense_modes(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height,
                                      degree, background, part_id, near, absgrad_accum, mode, part_weights,
                                      part_alpha, mesh_depth, mesh_rgb)
    proj = project(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height, degree, near)
    if absgrad_accum is not None and proj["mean2d"].requires_grad:
        def _accumulate(g):
            absgrad_accum.add_(g.detach().norm(dim=-1).to(absgrad_accum.dtype))

        proj["mean2d"].register_hook(_accumulate)
    idx = _sorted_visible(proj, part_id)
    sel = _select(proj, idx)
    ys, xs = torch.meshgrid(torch.arange(height, dtype=dt) + 0.5, torch.arange(width, dtype=dt) + 0.5, indexing="ij")
    out = composite(sel, xs.reshape(-1), ys.reshape(-1), background, None if part_id is None else part_id[idx])
    H, W = height, width
    return {"rgb": out["rgb"].reshape(H, W, 3), "alpha": out["alpha"].reshape(H, W),
            "depth": out["depth"].reshape(H, W), "median_depth": out["median_depth"].reshape(H, W),
            "normal": out["normal"].reshape(H, W, 3), "part_id": out["part_id"].reshape(H, W),
            "radii": proj["radii"]}


# --------------------------------------------------------------------------------------------------
# modes (issue 6): part weights, mesh occlusion, 2DGS surfels — shared checks and the dense oracle

MODES = ("3dgs", "surfel")
SURFEL_LOWPASS = 2.0     # ρ2 = 2·|pixel − projected centre|² (2DGS screen-space filter)


def check_modes(means, part_id, width, height, background, mode, part_weights, part_alpha, mesh_depth, mesh_rgb,
                where: str = "rasterize"):
    """Validate the mode options; returns (oscale (N,), n_parts, mesh_depth (H,W) with inf = no mesh or None,
    bg_px (H,W,3) or None). oscale = part_weights[part_id] keeps the autograd link to part_weights."""
    problems = []
    N = means.shape[0]
    dt = means.dtype
    if mode not in MODES:
        problems.append(f"'mode' must be one of {MODES}, got {mode!r}")
    if (part_weights is not None or part_alpha) and part_id is None:
        problems.append("'part_weights'/'part_alpha' need 'part_id' (N,) integer tensor")
    if part_weights is not None and (not isinstance(part_weights, torch.Tensor) or part_weights.dim() != 1
                                     or not part_weights.is_floating_point()):
        problems.append(f"'part_weights' must be a (P,) float tensor, got {getattr(part_weights, 'shape', type(part_weights))}")
    n_max = int(part_id.max()) + 1 if part_id is not None and N else 0
    if part_id is not None and N and int(part_id.min()) < 0 and (part_weights is not None or part_alpha):
        problems.append("'part_id' must be >= 0 when 'part_weights'/'part_alpha' are used")
    if isinstance(part_weights, torch.Tensor) and part_weights.dim() == 1 and part_weights.shape[0] < n_max:
        problems.append(f"'part_weights' has {part_weights.shape[0]} entries but part_id reaches {n_max - 1}")
    if (mesh_depth is None) != (mesh_rgb is None):
        problems.append("'mesh_depth' (H,W) and 'mesh_rgb' (H,W,3) must be given together")
    if mesh_depth is not None and tuple(getattr(mesh_depth, "shape", ())) != (height, width):
        problems.append(f"'mesh_depth' must have shape ({height}, {width}), got {tuple(getattr(mesh_depth, 'shape', ()))}")
    if mesh_rgb is not None and tuple(getattr(mesh_rgb, "shape", ())) != (height, width, 3):
        problems.append(f"'mesh_rgb' must have shape ({height}, {width}, 3), got {tuple(getattr(mesh_rgb, 'shape', ()))}")
    if problems:
        raise InputError(f"{where}: {len(problems)} problem(s) with the mode options:\n"
                         + "\n".join(f"  - {p}" for p in problems))
    if part_weights is not None and N:
        oscale = part_weights.to(dt)[part_id.long()]
    else:
        oscale = torch.from_numpy(np.ones(N, dtype=np.float64 if dt == torch.float64 else np.float32))
    n_parts = (part_weights.shape[0] if part_weights is not None else n_max) if part_alpha else 0
    md = bg_px = None
    if mesh_depth is not None:
        md = mesh_depth.detach().to(dt)
        md = torch.where(torch.isfinite(md) & (md > 0), md, torch.full_like(md, float("inf")))
        bg = torch.zeros(3, dtype=dt) if background is None else background.detach().to(dt)
        bg_px = torch.where(torch.isfinite(md)[..., None], mesh_rgb.detach().to(dt), bg.expand(height, width, 3))
    return oscale, n_parts, md, bg_px


def add_depth_normal(out: dict, w2c, intrinsics) -> dict:
    """2DGS depth–normal consistency pieces (torch, differentiable in depth and normal):
    "normal_from_depth" (H,W,3) world unit normals of the expected-depth surface (central differences of
    the back-projected points, facing the camera; 0 on the border and where a neighbour has no depth) and
    "depth_normal" (H,W) = 1 − normal·normal_from_depth there (0 elsewhere)."""
    depth, normal = out["depth"], out["normal"]
    H, W = depth.shape
    dt = depth.dtype
    fx, fy, cx, cy = intrinsics.to(dt).unbind(0)
    ys, xs = torch.meshgrid(torch.arange(H, dtype=dt) + 0.5, torch.arange(W, dtype=dt) + 0.5, indexing="ij")
    pts = torch.stack([(xs - cx) / fx * depth, (ys - cy) / fy * depth, depth], -1)   # camera frame
    nf = torch.zeros(H, W, 3, dtype=dt)
    ok = torch.zeros(H, W, dtype=torch.bool)
    if H >= 3 and W >= 3:
        dx = pts[1:-1, 2:] - pts[1:-1, :-2]
        dy = pts[2:, 1:-1] - pts[:-2, 1:-1]
        n = torch.linalg.cross(dx, dy)
        n = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        flip = (n * pts[1:-1, 1:-1]).sum(-1, keepdim=True) > 0
        n = torch.where(flip, -n, n)
        with torch.no_grad():
            d = depth > 0
            inner = d[1:-1, 2:] & d[1:-1, :-2] & d[2:, 1:-1] & d[:-2, 1:-1] & d[1:-1, 1:-1]
        Rt = w2c.to(dt)[:3, :3]
        nw = n @ Rt                                    # camera -> world: Rᵀ n (row vectors: n R)
        nf = torch.nn.functional.pad((nw * inner[..., None]).permute(2, 0, 1), (1, 1, 1, 1)).permute(1, 2, 0)
        ok = torch.nn.functional.pad(inner, (1, 1, 1, 1))
    out["normal_from_depth"] = nf
    out["depth_normal"] = torch.where(ok, 1 - (normal.to(dt) * nf).sum(-1), torch.zeros_like(depth))
    return out


def surfel_project(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height, degree, near,
                   oscale=None):
    """Per-surfel screen quantities (torch): mean2d (N,2), rows tu, tv, tw (N,3) of M = K·[a, b, t],
    depth (N,) centre camera z, opacity, colors (N,3), normals (N,3) world disk normal facing the camera
    (differentiable), radii (N,) int32 and visible (N,) bool — the maths of ``surfel_kernels.surfel_project``."""
    dt = means.dtype
    base = project(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height, degree, near,
                   oscale)
    w2c = w2c.to(dt)
    fx, fy, cx, cy = intrinsics.to(dt).unbind(0)
    Rcw, tcw = w2c[:3, :3], w2c[:3, 3]
    t = means @ Rcw.T + tcw
    z = t[:, 2]
    R = quat_to_rotmat(quats)
    s = torch.exp(log_scales)
    a = (R[:, :, 0] * s[:, :1]) @ Rcw.T
    b = (R[:, :, 1] * s[:, 1:2]) @ Rcw.T
    M = torch.stack([a, b, t], -1)                                   # (N, 3, 3) columns a, b, t
    tu = fx * M[:, 0] + cx * M[:, 2]
    tv = fy * M[:, 1] + cy * M[:, 2]
    tw = M[:, 2]
    zs = torch.where(z > near, z, torch.ones_like(z))
    mean2d = torch.stack([tu[:, 2] / zs, tv[:, 2] / zs], -1)
    with torch.no_grad():
        cut = extent_cutoff(base["opacity"].detach())
        d3 = torch.stack([cut, cut, -torch.ones_like(cut)], -1)   # boundary ρ3 = cut (dual conic)
        c22 = (tw * tw * d3).sum(-1)
        c22s = torch.where(c22 < 0, c22, -torch.ones_like(c22))
        xc = (tu * tw * d3).sum(-1) / c22s
        yc = (tv * tw * d3).sum(-1) / c22s
        ex = torch.sqrt(torch.clamp(xc * xc - (tu * tu * d3).sum(-1) / c22s, min=1e-4))
        ey = torch.sqrt(torch.clamp(yc * yc - (tv * tv * d3).sum(-1) / c22s, min=1e-4))
        r2 = torch.sqrt(cut.clamp_min(0.0) / SURFEL_LOWPASS) + 1e-3   # low-pass disk ρ2 <= cut, + margin
        u, v = mean2d[:, 0], mean2d[:, 1]
        x_lo, x_hi = torch.minimum(xc - ex, u - r2), torch.maximum(xc + ex, u + r2)
        y_lo, y_hi = torch.minimum(yc - ey, v - r2), torch.maximum(yc + ey, v + r2)
        hx, hy = 0.5 * (x_hi - x_lo) + 0.5, 0.5 * (y_hi - y_lo) + 0.5
        bx, by = 0.5 * (x_hi + x_lo), 0.5 * (y_hi + y_lo)
        visible = (z > near) & (c22 < 0) & (cut > 0)
        visible &= (bx + hx > 0) & (bx - hx < width) & (by + hy > 0) & (by - hy < height)
        radii = torch.where(visible, torch.ceil(torch.maximum(hx, hy)), torch.zeros_like(hx)).to(torch.int32)
        cam = -Rcw.T @ tcw
    n = R[:, :, 2]
    flip = (((cam[None] - means) * n).sum(-1) < 0).detach()
    normals = torch.where(flip[:, None], -n, n)
    return {"mean2d": mean2d, "tu": tu, "tv": tv, "tw": tw, "depth": z, "opacity": base["opacity"],
            "colors": base["colors"], "normals": normals, "radii": radii, "visible": visible}


def _pairs_3dgs(sel, xs, ys):
    """(alpha, valid, z) (N,P) of the EWA pairs (see ``composite``)."""
    dx = xs[None, :] - sel["mean2d"][:, 0:1]
    dy = ys[None, :] - sel["mean2d"][:, 1:2]
    c = sel["conic"]
    maha = c[:, 0:1] * dx * dx + 2 * c[:, 1:2] * dx * dy + c[:, 2:3] * dy * dy
    alpha = torch.clamp_max(sel["opacity"][:, None] * torch.exp(-0.5 * maha), ALPHA_MAX)
    with torch.no_grad():
        valid = alpha >= ALPHA_MIN
    return alpha, valid, sel["depth"][:, None].expand_as(alpha)


def _pairs_surfel(sel, xs, ys):
    """(alpha, valid, z) (N,P) of the ray–splat pairs: (u, v, 1) ∝ (x·tw − tu) × (y·tw − tv)."""
    tu, tv, tw = (sel[k][:, None, :] for k in ("tu", "tv", "tw"))
    hu = xs[None, :, None] * tw - tu
    hv = ys[None, :, None] * tw - tv
    c = torch.linalg.cross(hu, hv)
    with torch.no_grad():
        par = c[..., 2].abs() < 1e-12
    cz = torch.where(par, torch.ones_like(c[..., 2]), c[..., 2])
    u, v = c[..., 0] / cz, c[..., 1] / cz
    rho3 = u * u + v * v
    ddx = sel["mean2d"][:, 0:1] - xs[None, :]
    ddy = sel["mean2d"][:, 1:2] - ys[None, :]
    rho2 = SURFEL_LOWPASS * (ddx * ddx + ddy * ddy)
    with torch.no_grad():
        use3 = rho3 <= rho2
    rho = torch.where(use3, rho3, rho2)
    z = torch.where(use3, tw[..., 0] * u + tw[..., 1] * v + tw[..., 2], tw[..., 2].expand_as(u))
    alpha = torch.clamp_max(sel["opacity"][:, None] * torch.exp(-0.5 * rho), ALPHA_MAX)
    with torch.no_grad():
        valid = (alpha >= ALPHA_MIN) & ~par
    return alpha, valid, z


def blend_pairs(alpha, valid, zp, sel, background, bg_px=None, mesh_depth=None, part_id=None, n_parts=0):
    """Front-to-back compositing of (N,P) pair alphas (rows depth-sorted) with per-pair depths zp.

    mesh_depth (P,): pairs whose depth zp is beyond it are skipped; bg_px (P,3) replaces the
    background. Returns rgb, alpha, depth, median_depth, normal (differentiable), part_id, part_alpha
    (n_parts, P), distortion (P,) = Σ_{i>j} wᵢ wⱼ (zᵢ − zⱼ)², t_final, w."""
    P = alpha.shape[1]
    dt = alpha.dtype
    if mesh_depth is not None:  # 3DGS: the centre z (zp is constant per row); surfels: the ray-disk depth
        valid = valid & (zp.detach() <= mesh_depth[None, :])
    alpha = torch.where(valid, alpha, torch.zeros_like(alpha))
    t_after = torch.cumprod(1 - alpha, dim=0)
    with torch.no_grad():
        keep = t_after >= T_MIN
    alpha = torch.where(keep, alpha, torch.zeros_like(alpha))
    t_after = torch.cumprod(1 - alpha, dim=0)
    t_before = torch.cat([torch.ones_like(t_after[:1]), t_after[:-1]], 0)
    w = alpha * t_before
    t_final = t_after[-1] if len(t_after) else torch.ones(P, dtype=dt)
    rgb = w.T @ sel["colors"]
    if bg_px is not None:
        rgb = rgb + t_final[:, None] * bg_px
    elif background is not None:
        rgb = rgb + t_final[:, None] * background.to(dt)[None]
    acc = 1 - t_final
    dsum = (w * zp).sum(0)
    depth_px = torch.where(acc >= DEPTH_ALPHA_MIN, dsum / torch.clamp_min(acc, 1e-8), torch.zeros_like(acc))
    normal = w.T @ sel["normals"]
    wz, wz2 = w * zp, w * zp * zp
    excl = lambda a: torch.cumsum(a, 0) - a  # noqa: E731  (exclusive prefix sum over the sorted Gaussians)
    distortion = (w * (zp * zp * excl(w) + excl(wz2) - 2 * zp * excl(wz))).sum(0)
    with torch.no_grad():
        crossed = (t_after <= 0.5) & keep
        if len(alpha):
            first = torch.argmax(crossed.to(torch.int8), dim=0)
            median = torch.where(crossed.any(0), zp.detach().gather(0, first[None])[0], torch.zeros_like(acc))
        else:
            median = torch.zeros_like(acc)
        if part_id is None or len(alpha) == 0:
            part = torch.full(acc.shape, -1, dtype=torch.int32)
        else:
            best = torch.argmax(w, dim=0)
            part = torch.where(acc >= PART_ALPHA_MIN, part_id.to(torch.int32)[best],
                               torch.full_like(best, -1).to(torch.int32))
        part_alpha = torch.zeros(n_parts, P, dtype=dt)
        if n_parts and len(alpha):
            part_alpha.index_add_(0, part_id.long(), w.detach())
    return {"rgb": rgb, "alpha": acc, "depth": depth_px, "median_depth": median, "normal": normal,
            "part_id": part.to(torch.int32), "part_alpha": part_alpha, "distortion": distortion,
            "t_final": t_final, "w": w}


def _rasterize_dense_modes(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height, degree,
                          background, part_id, near, absgrad_accum, mode, part_weights, part_alpha, mesh_depth,
                          mesh_rgb):
    """rasterize_dense with the issue-6 options (surfel mode, part weights/alpha, mesh occlusion)."""
    dt = means.dtype
    oscale, n_parts, md, bg_px = check_modes(means, part_id, width, height, background, mode, part_weights,
                                             part_alpha, mesh_depth, mesh_rgb, where="rasterize_dense")
    fn = surfel_project if mode == "surfel" else project
    proj = fn(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height, degree, near, oscale)
    if absgrad_accum is not None and proj["mean2d"].requires_grad:
        proj["mean2d"].register_hook(lambda g: absgrad_accum.add_(g.detach().norm(dim=-1).to(absgrad_accum.dtype)))
    idx = _sorted_visible(proj, part_id)
    sel = _select(proj, idx)
    ys, xs = torch.meshgrid(torch.arange(height, dtype=dt) + 0.5, torch.arange(width, dtype=dt) + 0.5, indexing="ij")
    xs, ys = xs.reshape(-1), ys.reshape(-1)
    alpha, valid, zp = (_pairs_surfel if mode == "surfel" else _pairs_3dgs)(sel, xs, ys)
    out = blend_pairs(alpha, valid, zp, sel, background, None if bg_px is None else bg_px.reshape(-1, 3),
                      None if md is None else md.reshape(-1), None if part_id is None else part_id[idx], n_parts)
    H, W = height, width
    res = {"rgb": out["rgb"].reshape(H, W, 3), "alpha": out["alpha"].reshape(H, W),
           "depth": out["depth"].reshape(H, W), "median_depth": out["median_depth"].reshape(H, W),
           "normal": out["normal"].reshape(H, W, 3) if mode == "surfel" else out["normal"].detach().reshape(H, W, 3),
           "part_id": out["part_id"].reshape(H, W), "radii": proj["radii"]}
    if n_parts:
        res["part_alpha"] = out["part_alpha"].reshape(n_parts, H, W)
    if mode == "surfel":
        res["distortion"] = out["distortion"].reshape(H, W)
        add_depth_normal(res, w2c, intrinsics)
    return res


def rasterize_tiled_torch(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width: int, height: int, *,
                          sh_degree: int | None = None, background=None, near: float = 0.01, tile: int = 64):
    """A tiled pure-torch rasteriser (benchmark peer): per tile only the Gaussians whose extent box touches it.

    Same maths as ``rasterize_dense`` (rgb and alpha only, autograd); the speed baseline of DESIGN §9.
    """
    degree = check_inputs(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height,
                          sh_degree, background, None, None, where="rasterize_tiled_torch")
    dt = means.dtype
    proj = project(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height, degree, near)
    idx = _sorted_visible(proj, None)
    sel = _select(proj, idx)
    r = sel["radii"].to(dt)
    m2 = sel["mean2d"].detach()
    rows = []
    for y0 in range(0, height, tile):
        row = []
        for x0 in range(0, width, tile):
            x1, y1 = min(x0 + tile, width), min(y0 + tile, height)
            hit = (m2[:, 0] + r > x0) & (m2[:, 0] - r < x1) & (m2[:, 1] + r > y0) & (m2[:, 1] - r < y1)
            sub = _select(sel, torch.nonzero(hit).flatten())
            ys, xs = torch.meshgrid(torch.arange(y0, y1, dtype=dt) + 0.5, torch.arange(x0, x1, dtype=dt) + 0.5, indexing="ij")
            o = composite(sub, xs.reshape(-1), ys.reshape(-1), background, None)
            row.append(torch.cat([o["rgb"], o["alpha"][:, None]], -1).reshape(y1 - y0, x1 - x0, 4))
        rows.append(torch.cat(row, 1))
    img = torch.cat(rows, 0)
    return {"rgb": img[..., :3], "alpha": img[..., 3], "radii": proj["radii"]}


# --------------------------------------------------------------------------------------------------
# scenes for tests and benchmarks


def look_at_w2c(eye, target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0), dtype=torch.float32) -> torch.Tensor:
    """(4, 4) OpenCV world->camera matrix of a camera at ``eye`` looking at ``target`` (y down in image)."""
    eye, target, up = (torch.as_tensor(v, dtype=torch.float64) for v in (eye, target, up))
    f = target - eye
    f = f / f.norm()
    r = torch.linalg.cross(f, up)
    if r.norm() < 1e-9:
        r = torch.linalg.cross(f, torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
    r = r / r.norm()
    d = torch.linalg.cross(f, r)                    # camera y (down)
    R = torch.stack([r, d, f], 0)                   # rows: camera axes in world
    w2c = torch.eye(4, dtype=torch.float64)
    w2c[:3, :3] = R
    w2c[:3, 3] = -R @ eye
    return w2c.to(dtype)


def intrinsics_from_fov(width: int, height: int, fov_deg: float = 60.0, dtype=torch.float32) -> torch.Tensor:
    """(4,) [fx, fy, cx, cy] for a horizontal field of view, principal point at the image centre."""
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2)
    return torch.tensor([f, f, width / 2, height / 2], dtype=dtype)


def random_scene(n: int, *, sh_degree: int = 0, seed: int = 0, z_range=(2.0, 6.0), fov_deg: float = 60.0,
                 scale_range=(-4.5, -2.5), n_parts: int = 3, dtype=torch.float32) -> dict[str, torch.Tensor]:
    """Random Gaussians inside the view frustum of the identity camera (z in ``z_range``, DESIGN §9 scene).

    Returns means, log_scales, quats, logit_opacities, sh (N, (d+1)^2, 3), part_id (N,) int32.
    """
    g = torch.Generator().manual_seed(seed)
    t = math.tan(math.radians(fov_deg) / 2)
    z = z_range[0] + (z_range[1] - z_range[0]) * torch.rand(n, generator=g, dtype=torch.float64)
    x = (2 * torch.rand(n, generator=g, dtype=torch.float64) - 1) * t * z
    y = (2 * torch.rand(n, generator=g, dtype=torch.float64) - 1) * t * z
    K = (sh_degree + 1) ** 2
    sh = torch.randn(n, K, 3, generator=g, dtype=torch.float64) * 0.3
    sh[:, 0] = (torch.rand(n, 3, generator=g, dtype=torch.float64) - 0.5) * 2.5
    lo, hi = scale_range
    return {
        "means": torch.stack([x, y, z], -1).to(dtype),
        "log_scales": (lo + (hi - lo) * torch.rand(n, 3, generator=g, dtype=torch.float64)).to(dtype),
        "quats": torch.randn(n, 4, generator=g, dtype=torch.float64).to(dtype),
        "logit_opacities": (torch.randn(n, generator=g, dtype=torch.float64) * 1.5).to(dtype),
        "sh": sh.to(dtype),
        "part_id": torch.randint(0, n_parts, (n,), generator=g).to(torch.int32),
    }
