"""``rasterization``: gsplat 1.5's ``gsplat.rendering.rasterization`` on the CPU (signature, return, meta).

Projection and SH run in torch (``projection.py``), tile binning and compositing in Warp (``autograd.py``).
What is supported and how it differs from gsplat: docs/gsplat_on_cpu.md. Arguments this backend does not
implement raise one ``InputError`` naming all of them; none is ignored.
"""

from __future__ import annotations

import numbers

import torch

from splatbridge import InputError

from .autograd import bin_tiles, composite
from .autograd import project as warp_project
from .projection import fully_fused_projection, quat_scale_to_covars, spherical_harmonics

RENDER_MODES = ("RGB", "D", "ED", "RGB+D", "RGB+ED")
RASTERIZE_MODES = ("classic", "antialiased")
_WHERE = "splatbridge.gsplat.rasterization"


def _shape(t) -> str:
    return "None" if t is None else f"{tuple(t.shape)} {str(t.dtype).replace('torch.', '')} on {t.device}"


def _unsupported(packed, sparse_grad, distributed, camera_model, with_ut, with_eval3d, radial_coeffs,
                 tangential_coeffs, thin_prism_coeffs, ftheta_coeffs, rolling_shutter, viewmats_rs) -> list[str]:
    out = []
    if sparse_grad:
        out.append("sparse_grad=True (gradients are dense)")
    if distributed:
        out.append("distributed=True (single process only)")
    if camera_model != "pinhole":
        out.append(f"camera_model={camera_model!r} (only 'pinhole')")
    if with_ut:
        out.append("with_ut=True (no unscented transform)")
    if with_eval3d:
        out.append("with_eval3d=True (2D evaluation only)")
    for name, v in (("radial_coeffs", radial_coeffs), ("tangential_coeffs", tangential_coeffs),
                    ("thin_prism_coeffs", thin_prism_coeffs), ("ftheta_coeffs", ftheta_coeffs),
                    ("viewmats_rs", viewmats_rs)):
        if v is not None:
            out.append(f"{name} (no lens distortion / rolling shutter)")
    rs = getattr(rolling_shutter, "name", rolling_shutter)
    if rs not in (None, "GLOBAL"):
        out.append(f"rolling_shutter={rs} (global shutter only)")
    return out


def _check(means, quats, scales, opacities, colors, viewmats, Ks, width, height, sh_degree, backgrounds,
           render_mode, rasterize_mode, covars, tile_size) -> list[str]:
    """Every shape/dtype/value problem of the inputs (gsplat asserts; we list them)."""
    p = []
    tensors = {"means": means, "opacities": opacities, "colors": colors, "viewmats": viewmats, "Ks": Ks}
    tensors.update({"covars": covars} if covars is not None else {"quats": quats, "scales": scales})
    if backgrounds is not None:
        tensors["backgrounds"] = backgrounds
    for name, t in tensors.items():
        if not isinstance(t, torch.Tensor):
            p.append(f"'{name}' must be a torch.Tensor, got {type(t).__name__}")
        elif t.device.type != "cpu":
            p.append(f"'{name}' must be a CPU tensor (this backend runs on the CPU), got device {t.device}: "
                     "move inputs with .cpu()")
        elif t.dtype != torch.float32:
            p.append(f"'{name}' must be float32 (as in gsplat), got {t.dtype}")
    if p:
        return p
    for name, t in tensors.items():
        bad = int((~torch.isfinite(t.detach())).sum())
        if bad:
            p.append(f"'{name}' has {bad} non-finite value{'s' if bad > 1 else ''} (NaN or inf)")
    if means.dim() != 2 or means.shape[-1] != 3:
        extra = " (leading batch dimensions are not supported: loop over batches)" if means.dim() > 2 else ""
        p.append(f"'means' must be (N, 3), got {_shape(means)}{extra}")
        return p
    N = means.shape[0]
    if viewmats.dim() != 3 or viewmats.shape[1:] != (4, 4):
        p.append(f"'viewmats' must be (C, 4, 4) world-to-camera, got {_shape(viewmats)}")
    C = viewmats.shape[0] if viewmats.dim() == 3 else None
    if Ks.shape != (C, 3, 3):
        p.append(f"'Ks' must be (C, 3, 3) with C = {C} cameras, got {_shape(Ks)}")
    if covars is not None:
        if covars.shape != (N, 3, 3):
            p.append(f"'covars' must be (N, 3, 3) with N = {N}, got {_shape(covars)}")
    else:
        if quats.shape != (N, 4):
            p.append(f"'quats' must be (N, 4) wxyz with N = {N}, got {_shape(quats)}")
        if scales.shape != (N, 3):
            p.append(f"'scales' must be (N, 3) with N = {N}, got {_shape(scales)}")
    if opacities.shape != (N,):
        p.append(f"'opacities' must be (N,) with N = {N}, got {_shape(opacities)}")
    if sh_degree is None:
        if not (colors.dim() == 2 and colors.shape[0] == N) and not (colors.dim() == 3 and colors.shape[:2] == (C, N)):
            p.append(f"'colors' must be (N, D) or (C, N, D) post-activation values when sh_degree is None, "
                     f"got {_shape(colors)} with N = {N}, C = {C}")
    else:
        if not isinstance(sh_degree, int) or not 0 <= sh_degree <= 4:
            p.append(f"'sh_degree' must be an int in 0..4, got {sh_degree!r}")
        elif not ((colors.dim() == 3 and colors.shape[0] == N) or (colors.dim() == 4 and colors.shape[:2] == (C, N))) \
                or colors.shape[-1] != 3:
            p.append(f"'colors' must be SH coefficients (N, K, 3) or (C, N, K, 3) when sh_degree is set, "
                     f"got {_shape(colors)} with N = {N}, C = {C}")
        elif (sh_degree + 1) ** 2 > colors.shape[-2]:
            p.append(f"sh_degree={sh_degree} needs K >= {(sh_degree + 1) ** 2} SH coefficients, got K = "
                     f"{colors.shape[-2]}")
    for name, v in (("width", width), ("height", height), ("tile_size", tile_size)):
        if not isinstance(v, numbers.Integral) or isinstance(v, bool) or v <= 0:
            p.append(f"'{name}' must be a positive int, got {v!r}")
    if render_mode not in RENDER_MODES:
        p.append(f"render_mode must be one of {', '.join(RENDER_MODES)}, got {render_mode!r}")
    if rasterize_mode not in RASTERIZE_MODES:
        p.append(f"rasterize_mode must be one of {', '.join(RASTERIZE_MODES)}, got {rasterize_mode!r}")
    if backgrounds is not None and not p:
        D = 3 if sh_degree is not None else colors.shape[-1]
        if backgrounds.shape != (C, D):
            p.append(f"'backgrounds' must be (C, D) = ({C}, {D}), got {_shape(backgrounds)}")
    return p


def _offsets(bins) -> torch.Tensor:
    """gsplat's ``isect_offset_encode``: exclusive cumulative pair count per (image, tile), empty tiles included."""
    n = (bins.ends - bins.starts).long()
    return (torch.cumsum(n, 0) - n).to(torch.int32)


def rasterization(
    means, quats, scales, opacities, colors, viewmats, Ks, width: int, height: int,
    near_plane: float = 0.01, far_plane: float = 1e10, radius_clip: float = 0.0, eps2d: float = 0.3,
    sh_degree: int | None = None, packed: bool = True, tile_size: int = 16, backgrounds=None,
    render_mode: str = "RGB", sparse_grad: bool = False, absgrad: bool = False, rasterize_mode: str = "classic",
    channel_chunk: int = 32, distributed: bool = False, camera_model: str = "pinhole", segmented: bool = False,
    covars=None, with_ut: bool = False, with_eval3d: bool = False, radial_coeffs=None, tangential_coeffs=None,
    thin_prism_coeffs=None, ftheta_coeffs=None, rolling_shutter=None, viewmats_rs=None,
):
    """Rasterize N 3D Gaussians into C pinhole cameras, as ``gsplat.rendering.rasterization`` (1.5) does.

    means (N,3), quats (N,4) wxyz (any length), scales (N,3) (activated, not log), opacities (N,)
    (activated, in [0, 1]), colors (N,D) / (C,N,D) values or, with ``sh_degree``, SH coefficients (N,K,3) /
    (C,N,K,3); viewmats (C,4,4) world→camera (OpenCV); Ks (C,3,3) pixel intrinsics; all float32 CPU tensors.
    ``backgrounds`` (C,D) under the remaining transmittance. ``covars`` (N,3,3) replaces quats/scales.

    Returns ``render_colors`` (C,H,W,X) (X = D, 1 for "D"/"ED", D+1 for "RGB+D"/"RGB+ED"), ``render_alphas``
    (C,H,W,1) and ``meta`` with gsplat's keys: means2d (its ``.grad`` / ``.absgrad`` after backward are what
    ``gsplat.strategy.DefaultStrategy`` reads), radii (C,N,2) int32, depths, conics, opacities, width, height,
    n_cameras, tile_size, tiles_per_gauss, isect_ids, flatten_ids, isect_offsets; with ``packed=True`` the
    per-(camera, Gaussian) entries are packed (nnz,…) with camera_ids/gaussian_ids, like gsplat.

    ``tile_size``, ``channel_chunk`` and ``segmented`` are accepted: they change speed, not the result
    (tile_size is honoured). Unsupported: batch dimensions, sparse_grad, distributed, non-pinhole cameras,
    UT / eval3d, distortion, rolling shutter: one ``InputError`` lists every one passed.
    """
    problems = _unsupported(packed, sparse_grad, distributed, camera_model, with_ut, with_eval3d, radial_coeffs,
                            tangential_coeffs, thin_prism_coeffs, ftheta_coeffs, rolling_shutter, viewmats_rs)
    problems += _check(means, quats, scales, opacities, colors, viewmats, Ks, width, height, sh_degree, backgrounds,
                       render_mode, rasterize_mode, covars, tile_size)
    if problems:
        head = f"{_WHERE}: {len(problems)} problem{'s' if len(problems) > 1 else ''} with the arguments:"
        raise InputError("\n  - ".join([head] + problems)
                         + "\nSee docs/gsplat_on_cpu.md for what this CPU backend supports.")

    N, C = means.shape[0], viewmats.shape[0]
    width, height, tile_size = int(width), int(height), int(tile_size)
    antialiased = rasterize_mode == "antialiased"
    opts = dict(eps2d=eps2d, near_plane=near_plane, far_plane=far_plane, radius_clip=radius_clip,
                calc_compensations=antialiased)
    cols = None
    if covars is None and not viewmats.requires_grad and not Ks.requires_grad and (sh_degree or 0) <= 3:
        # fast path: projection and SH in one Warp kernel with its generated adjoint
        radii, means2d, depths, conics, compensations, cols = warp_project(
            means, quats, scales, opacities, colors if sh_degree is not None else None, viewmats, Ks, width, height,
            sh_degree=sh_degree, **opts)
    else:  # torch autograd: gradients to viewmats, user covariances, SH degree 4
        if covars is None:
            covars = quat_scale_to_covars(quats, scales)
        radii, means2d, depths, conics, compensations = fully_fused_projection(
            means, covars, viewmats, Ks, width, height, opacities=opacities, **opts)
        if sh_degree is not None:
            campos = torch.linalg.inv(viewmats)[:, :3, 3]
            dirs = means[None, :, :] - campos[:, None, :]
            shs = colors if colors.dim() == 4 else colors[None].expand(C, *colors.shape)
            cols = torch.clamp_min(spherical_harmonics(sh_degree, dirs, shs) + 0.5, 0.0)
    opac = opacities[None, :].expand(C, N)
    if compensations is not None:
        opac = opac * compensations
    if sh_degree is None:
        cols = colors if colors.dim() == 3 else colors[None].expand(C, N, colors.shape[-1])
    if render_mode in ("RGB+D", "RGB+ED"):
        cols = torch.cat([cols, depths[..., None]], dim=-1)
        if backgrounds is not None:
            backgrounds = torch.cat([backgrounds, torch.zeros(C, 1)], dim=-1)
    elif render_mode in ("D", "ED"):
        cols = depths[..., None]
        if backgrounds is not None:
            backgrounds = torch.zeros(C, 1)

    meta = {"batch_ids": None, "camera_ids": None, "gaussian_ids": None}
    bins = bin_tiles(means2d.detach(), radii, depths.detach(), width, height, tile_size)
    if packed:
        # gsplat's packed layout: entries (camera, Gaussian) with radii > 0, camera-major; the packed means2d is
        # the tensor whose gradient the strategies read, so the compositing input is scattered from it
        visible = (radii > 0).all(dim=-1)
        camera_ids, gaussian_ids = visible.nonzero(as_tuple=True)
        means2d_p = means2d[camera_ids, gaussian_ids]
        means2d_in = torch.zeros_like(means2d).index_put((camera_ids, gaussian_ids), means2d_p)
        lookup = torch.full((C * N,), -1, dtype=torch.int64)
        lookup[camera_ids * N + gaussian_ids] = torch.arange(len(camera_ids))
        meta.update({"batch_ids": torch.zeros_like(camera_ids), "camera_ids": camera_ids, "gaussian_ids": gaussian_ids,
                     "radii": radii[camera_ids, gaussian_ids], "means2d": means2d_p,
                     "depths": depths[camera_ids, gaussian_ids], "conics": conics[camera_ids, gaussian_ids],
                     "opacities": opac[camera_ids, gaussian_ids]})
        flatten_ids = lookup[bins.ids.long()].to(torch.int32)
        tiles_per_gauss = bins.counts.reshape(C, N)[camera_ids, gaussian_ids]
        absgrad_target = (means2d_p, camera_ids, gaussian_ids)
    else:
        means2d_in = means2d
        meta.update({"radii": radii, "means2d": means2d, "depths": depths, "conics": conics, "opacities": opac})
        flatten_ids = bins.ids
        tiles_per_gauss = bins.counts.reshape(C, N)
        absgrad_target = (means2d, None, None)

    tile_width, tile_height = bins.tiles_x, bins.tiles_y
    n_tiles = tile_width * tile_height
    tile_n_bits = n_tiles.bit_length()
    keys = bins.keys.long()
    depth_bits = depths.detach().reshape(-1)[bins.ids.long()].view(torch.int32).long() & 0xFFFFFFFF
    isect_ids = ((((keys // n_tiles) << tile_n_bits) | (keys % n_tiles)) << 32) | depth_bits
    meta.update({"tile_width": tile_width, "tile_height": tile_height, "tiles_per_gauss": tiles_per_gauss,
                 "isect_ids": isect_ids, "flatten_ids": flatten_ids,
                 "isect_offsets": _offsets(bins).reshape(C, tile_height, tile_width), "width": width, "height": height,
                 "tile_size": tile_size, "n_batches": 1, "n_cameras": C})

    render_colors, render_alphas = composite(means2d_in, conics, cols, opac, backgrounds, bins, width, height,
                                             absgrad=absgrad, absgrad_target=absgrad_target)
    if render_mode in ("ED", "RGB+ED"):
        render_colors = torch.cat([render_colors[..., :-1],
                                   render_colors[..., -1:] / render_alphas.clamp(min=1e-10)], dim=-1)
    return render_colors, render_alphas, meta


__all__ = ["rasterization", "RENDER_MODES", "RASTERIZE_MODES"]
