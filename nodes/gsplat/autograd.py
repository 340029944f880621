"""Tile binning and the ``torch.autograd.Function`` around the gsplat-rule compositing kernels.

``bin_tiles`` is gsplat's ``isect_tiles`` + ``isect_offset_encode`` on Warp's CPU device (depth sort,
per-axis radius boxes, stable radix sort by (image, tile)). ``composite`` is gsplat's
``rasterize_to_pixels`` (non-packed): its inputs are the projected tensors, so ``means2d`` is a node of
the autograd graph whose ``.grad`` (and ``.absgrad``) gsplat's densification strategies read.
Work is split into (image, tile) ranges pulled by a small thread pool (Warp CPU launches are
single-threaded and release the GIL), one adjoint buffer per worker.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import warp as wp

from splatbridge import NodeError

from splatbridge.nodes.render import buffers, threads
from splatbridge.nodes.render.threads import get_threads, set_threads  # noqa: F401  (one thread count for both rasterisers)
from . import kernels as K

_DEVICE = "cpu"
_MIN_PARALLEL_PAIRS = threads.MIN_PARALLEL_PAIRS  # below this many listed pairs one launch beats a second thread
_CHUNKS_PER_THREAD = threads.CHUNKS_PER_THREAD
_zeros, _wp = buffers.zeros, buffers.wp_view
_split, _run_ranges = threads.split, threads.run_ranges


@dataclass
class Bins:
    """Tile lists of I images: ``ids`` (M,) flat ``i·N + g`` sorted by (image, tile, depth); ``starts``/``ends``
    (I·T,) ranges per (image, tile); ``counts`` (I·N,) tiles per Gaussian; ``keys`` (M,) image·T + tile."""

    ids: torch.Tensor
    keys: torch.Tensor
    starts: torch.Tensor
    ends: torch.Tensor
    counts: torch.Tensor
    tile: int
    tiles_x: int
    tiles_y: int


@torch.no_grad()
def bin_tiles(means2d: torch.Tensor, radii: torch.Tensor, depths: torch.Tensor, width: int, height: int,
              tile_size: int = 16) -> Bins:
    """means2d (I,N,2) float32, radii (I,N,2) int32, depths (I,N) float32 → ``Bins`` (gsplat tile rules)."""
    I, N = depths.shape
    n = I * N
    tiles_x, tiles_y = -(-width // tile_size), -(-height // tile_size)
    n_jobs = I * tiles_x * tiles_y
    starts = _zeros(n_jobs, dtype=torch.int32)
    ends = _zeros(n_jobs, dtype=torch.int32)
    empty = torch.zeros(0, dtype=torch.int32)
    if n == 0:
        return Bins(empty, empty, starts, ends, _zeros(0, dtype=torch.int32), tile_size, tiles_x, tiles_y)
    mu = _wp(means2d.reshape(n, 2).float(), wp.vec2)
    rad = _wp(radii.reshape(n, 2).to(torch.int32))
    counts = torch.empty(n, dtype=torch.int32)
    ranges = _split(n, get_threads() if n >= _MIN_PARALLEL_PAIRS // 4 else 1)
    wc = _wp(counts)
    grid = [tile_size, tiles_x, tiles_y]
    _run_ranges(lambda a, b: wp.launch(K.count_tiles, b - a, [a, mu, rad, *grid], [wc], device=_DEVICE), ranges)
    dkeys = torch.empty(2 * n, dtype=torch.float32)
    order = torch.empty(2 * n, dtype=torch.int32)
    wp.launch(K.depth_keys, n, [_wp(depths.reshape(n).float()), rad], [_wp(dkeys), _wp(order)], device=_DEVICE)
    wp.utils.radix_sort_pairs(_wp(dkeys), _wp(order), n)
    order_n = order[:n].numpy()
    offsets, total = buffers.depth_rank_offsets(counts.numpy(), order_n)
    if total >= 2**31 - 1 or n_jobs >= 2**31 - 1:
        raise NodeError(f"splatbridge.gsplat.rasterization: {total} Gaussian-tile pairs exceed the int32 "
                        "intersection buffer; render fewer cameras per call or at a lower resolution")
    offsets_t = torch.from_numpy(offsets)
    keys = torch.empty(max(2 * total, 2), dtype=torch.int32)
    ids = torch.empty(max(2 * total, 2), dtype=torch.int32)
    if total:
        wk, wi, wo = _wp(keys), _wp(ids), _wp(offsets_t)
        _run_ranges(lambda a, b: wp.launch(K.emit_tiles, b - a, [a, mu, rad, *grid, N, wo], [wk, wi], device=_DEVICE),
                    ranges)
        end_bit = max(1, int(math.ceil(math.log2(n_jobs + 1))))
        wp.utils.radix_sort_pairs(wk, wi, total, 0, end_bit)
        wp.launch(K.tile_ranges, total, [wk, total], [_wp(starts), _wp(ends)], device=_DEVICE)
    return Bins(ids[:total].contiguous(), keys[:total].contiguous(), starts, ends, counts, tile_size, tiles_x,
                tiles_y)


def _job_chunks(bins: Bins, parts: int) -> list[tuple[int, int]]:
    return threads.split_tiles(bins.starts.numpy(), bins.ends.numpy(), parts)


def _groups(t: torch.Tensor, D: int) -> list[torch.Tensor]:
    """(M, D) → ceil(D/4) contiguous (M, 4) groups, the last padded with zeros (the kernels blend 4 channels)."""
    G = -(-D // 4)
    if D % 4:
        t = torch.cat([t, _zeros(t.shape[0], 4 * G - D)], 1)
    return [t[:, 4 * j:4 * j + 4].contiguous() for j in range(G)]


class _CompositeFn(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means2d, conics, colors, opacities, backgrounds, bins, width, height, absgrad_target):
        I, N = opacities.shape
        D = colors.shape[-1]
        P = I * height * width
        f = torch.float32
        mu, q, op = (t.detach().to(f).contiguous() for t in (means2d, conics, opacities))
        col_groups = _groups(colors.detach().to(f).reshape(I * N, D), D)
        has_bg = int(backgrounds is not None)
        bg_groups = _groups(backgrounds.detach().to(f).reshape(I, D), D) if has_bg else [_zeros(1, 4)] * len(col_groups)
        out_groups = [torch.empty(P, 4, dtype=f) for _ in col_groups]
        out_alpha = torch.empty(P, dtype=f)
        out_T = torch.empty(P, dtype=f)
        out_last = torch.empty(P, dtype=torch.int32)
        done = torch.empty(P, dtype=torch.int32)
        n_tiles = bins.tiles_x * bins.tiles_y
        dims = [bins.tile, n_tiles, bins.tiles_x, width, height, has_bg]
        head = [_wp(bins.starts), _wp(bins.ends), _wp(bins.ids), _wp(mu.reshape(-1, 2), wp.vec2),
                _wp(q.reshape(-1, 3), wp.vec3), _wp(op.reshape(-1))]
        tail = [_wp(out_alpha), _wp(out_T), _wp(out_last)]
        launches = [(head + [_wp(c, wp.vec4), _wp(b, wp.vec4), _wp(done)], [_wp(o, wp.vec4)] + tail)
                    for c, b, o in zip(col_groups, bg_groups, out_groups)]

        def run(_j, a, b):
            for ins, outs in launches:  # every group recomputes the same T and ranges; each writes its 4 channels
                wp.launch(K.composite, b - a, [a, *dims] + ins, outs, device=_DEVICE)

        workers = get_threads() if len(bins.ids) >= _MIN_PARALLEL_PAIRS else 1
        chunks = _job_chunks(bins, workers * _CHUNKS_PER_THREAD if workers > 1 else 1)
        workers = min(workers, len(chunks))
        if P:
            threads.run_dynamic(run, chunks, workers)
        ctx.bins, ctx.chunks, ctx.workers = bins, chunks, workers
        ctx.dims = (I, N, D, width, height, has_bg)
        ctx.absgrad_target = absgrad_target
        ctx.bg_requires_grad = has_bg and backgrounds.requires_grad
        ctx.save_for_backward(mu, q, op, *col_groups, *bg_groups, out_T, out_last)
        out = torch.cat(out_groups, 1)[:, :D] if len(out_groups) > 1 or D < 4 else out_groups[0]
        return out.reshape(I, height, width, D), out_alpha.reshape(I, height, width, 1)

    @staticmethod
    def backward(ctx, v_colors, v_alphas):
        I, N, D, width, height, has_bg = ctx.dims
        saved = ctx.saved_tensors
        G = -(-D // 4)
        mu, q, op = saved[:3]
        col_groups, bg_groups = saved[3:3 + G], saved[3 + G:3 + 2 * G]
        out_T, out_last = saved[-2:]
        bins = ctx.bins
        P = I * height * width
        f = torch.float32
        v_colors = _zeros(P, D) if v_colors is None else v_colors.to(f).reshape(P, D)
        v_groups = _groups(v_colors, D)
        v_alphas = _zeros(P) if v_alphas is None else v_alphas.to(f).reshape(P).contiguous()
        no_alpha = _zeros(P)
        nt, n = ctx.workers, I * N
        adj = {"means2d": _zeros(nt, n, 2), "conics": _zeros(nt, n, 3), "opacities": _zeros(nt, n),
               "colors": _zeros(G, nt, n, 4), "abs": _zeros(nt, n, 2)}
        n_tiles = bins.tiles_x * bins.tiles_y
        dims = [bins.tile, n_tiles, bins.tiles_x, width, height, has_bg]
        head = [_wp(bins.starts), _wp(bins.ids), _wp(mu.reshape(-1, 2), wp.vec2), _wp(q.reshape(-1, 3), wp.vec3),
                _wp(op.reshape(-1))]
        scratch = [[_wp(torch.empty(P, dtype=f)), _wp(torch.empty(P, dtype=f))] for _ in range(nt)]
        # the α terms (∂L/∂alpha) enter once, with the first group; the colour terms add up over groups
        group_args = [[_wp(c, wp.vec4), _wp(b, wp.vec4), _wp(out_T), _wp(out_last), _wp(v, wp.vec4),
                       _wp(v_alphas if g == 0 else no_alpha)] for g, (c, b, v) in enumerate(zip(col_groups, bg_groups,
                                                                                                 v_groups))]

        def run(j, a, b):
            for g, args in enumerate(group_args):
                outs = [_wp(adj["means2d"][j], wp.vec2), _wp(adj["conics"][j], wp.vec3), _wp(adj["opacities"][j]),
                        _wp(adj["colors"][g, j], wp.vec4), _wp(adj["abs"][j], wp.vec2)]
                wp.launch(K.composite_backward, b - a, [a, *dims] + head + args + scratch[j], outs, device=_DEVICE)

        if n and P:
            threads.run_static(run, ctx.chunks, nt)  # fixed order: same bytes each run
        red = {k: torch.from_numpy(v.numpy().sum(-3 if k == "colors" else 0)) if nt > 1 else
               (v[:, 0] if k == "colors" else v[0]) for k, v in adj.items()}
        v_col = red["colors"].permute(1, 0, 2).reshape(n, 4 * G)[:, :D]
        if ctx.absgrad_target is not None:  # gsplat: ``means2d.absgrad`` = Σ over pixels of |∂L/∂means2d|
            target, cams, gids = ctx.absgrad_target
            a = red["abs"].reshape(I, N, 2)
            target.absgrad = a if cams is None else a[cams, gids]
        v_bg = None
        if ctx.bg_requires_grad:
            v_bg = (out_T.reshape(I, -1, 1) * v_colors.reshape(I, -1, D)).sum(1)
        return (red["means2d"].reshape(I, N, 2), red["conics"].reshape(I, N, 3), v_col.reshape(I, N, D),
                red["opacities"].reshape(I, N), v_bg, None, None, None, None)


def composite(means2d, conics, colors, opacities, backgrounds, bins: Bins, width: int, height: int,
              absgrad: bool = False, absgrad_target=None):
    """gsplat ``rasterize_to_pixels`` (non-packed): means2d (I,N,2), conics (I,N,3), colors (I,N,D),
    opacities (I,N), backgrounds (I,D) or None → render_colors (I,H,W,D), render_alphas (I,H,W,1).

    ``absgrad``: backward sets ``.absgrad`` (I,N,2) on means2d, or on ``absgrad_target`` = (tensor, camera_ids,
    gaussian_ids) picked from it (gsplat's packed layout; ids None: the whole (I,N,2))."""
    target = (absgrad_target or (means2d, None, None)) if absgrad else None
    return _CompositeFn.apply(means2d, conics, colors, opacities, backgrounds, bins, int(width), int(height), target)


# --------------------------------------------------------------------------------------------------
# projection + SH in Warp (the fast path of rendering.py; projection.py is the torch path)


class _ProjectFn(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means, quats, scales, opacities, sh, viewmats, Ks, settings):
        width, height, eps2d, near, far, radius_clip, calc_comp, degree, sh_per_cam = settings
        C, N = viewmats.shape[0], means.shape[0]
        f = torch.float32
        vm = viewmats.detach().to(f)
        cam = [vm[:, :3, :3].contiguous(), vm[:, :3, 3].contiguous(), torch.linalg.inv(vm)[:, :3, 3].contiguous(),
               torch.stack([Ks[:, 0, 0], Ks[:, 1, 1], Ks[:, 0, 2], Ks[:, 1, 2]], -1).detach().to(f).contiguous()]
        ins = [t.detach().to(f).contiguous() for t in (means, quats, scales, opacities)]
        sh_in = sh.detach().to(f).reshape(-1, sh.shape[-2], 3).contiguous() if degree >= 0 else _zeros(1, 1, 3)
        n = C * N
        outs = [_zeros(n, 2), _zeros(n, 3), _zeros(n), _zeros(n), _zeros(n, 3), _zeros(n, 2, dtype=torch.int32)]
        ctx.settings = settings
        args = ctx.args = _project_args(ins, sh_in, cam, N, settings)
        w_outs = _project_outs(outs)
        ranges = _split(n, get_threads() if n >= _MIN_PARALLEL_PAIRS // 4 else 1)
        if n:
            _run_ranges(lambda a, b: wp.launch(K.project, b - a, [a, *args], w_outs, device=_DEVICE), ranges)
        ctx.ranges, ctx.outs, ctx.dims = ranges, outs, (C, N)
        ctx.keep = (ins, sh_in, cam)  # the Warp views in ctx.args point into these
        ctx.mark_non_differentiable(outs[5])
        return (outs[0].reshape(C, N, 2), outs[1].reshape(C, N, 3), outs[2].reshape(C, N), outs[3].reshape(C, N),
                outs[4].reshape(C, N, 3), outs[5].reshape(C, N, 2))

    @staticmethod
    def backward(ctx, v_means2d, v_conics, v_depths, v_comps, v_colors, _v_radii):
        C, N = ctx.dims
        n = C * N
        ins, sh_in, cam = ctx.keep
        shapes = [(n, 2), (n, 3), (n,), (n,), (n, 3)]
        adj_out = [_zeros(*s) if v is None else v.to(torch.float32).reshape(s).contiguous()
                   for v, s in zip((v_means2d, v_conics, v_depths, v_comps, v_colors), shapes)]
        adj_out.append(_zeros(n, 2, dtype=torch.int32))
        bufs = []

        def run(a, b, j):
            g_ins = [_zeros(*t.shape) for t in ins]
            g_sh = _zeros(*sh_in.shape)
            g_cam = [_zeros(*t.shape) for t in cam]
            bufs.append((j, g_ins, g_sh))
            g_args = _project_args(g_ins, g_sh, g_cam, N, ctx.settings)
            wp.launch(K.project, b - a, [a, *ctx.args], _project_outs(ctx.outs), adj_inputs=[a, *g_args],
                      adj_outputs=_project_outs(adj_out), adjoint=True, device=_DEVICE)

        if n:
            _run_ranges(lambda a, b: run(a, b, a), ctx.ranges)
        g_ins = [sum(b[1][i] for b in bufs) for i in range(4)] if bufs else [torch.zeros_like(t) for t in ins]
        g_sh = sum(b[2] for b in bufs) if bufs else torch.zeros_like(sh_in)
        degree, sh_per_cam = ctx.settings[7], ctx.settings[8]
        v_sh = g_sh.reshape(*((C, N) if sh_per_cam else (N,)), *sh_in.shape[1:]) if degree >= 0 else None
        return g_ins[0], g_ins[1], g_ins[2], None, v_sh, None, None, None


def _project_args(ins, sh_in, cam, N, settings) -> list:
    """``kernels.project``'s inputs after ``k_begin`` (the same list shape for its adjoint buffers)."""
    width, height, eps2d, near, far, radius_clip, calc_comp, degree, sh_per_cam = settings
    means, quats, scales, opacities = ins
    rots, trans, campos, intr = cam
    return [N, _wp(means, wp.vec3), _wp(quats, wp.vec4), _wp(scales, wp.vec3), _wp(opacities),
            _wp(sh_in, wp.vec3), _wp(rots, wp.mat33), _wp(trans, wp.vec3), _wp(campos, wp.vec3), _wp(intr, wp.vec4),
            int(width), int(height), float(eps2d), float(near), float(far), float(radius_clip), 1, int(calc_comp),
            int(degree), int(sh_per_cam)]


def _project_outs(outs):
    return [_wp(outs[0], wp.vec2), _wp(outs[1], wp.vec3), _wp(outs[2]), _wp(outs[3]), _wp(outs[4], wp.vec3),
            _wp(outs[5])]


def project(means, quats, scales, opacities, sh, viewmats, Ks, width: int, height: int, *, eps2d: float,
            near_plane: float, far_plane: float, radius_clip: float, calc_compensations: bool,
            sh_degree: int | None):
    """Warp twin of ``projection.fully_fused_projection`` (with opacities) + SH colours, differentiable in means,
    quats, scales and SH (not viewmats/Ks). sh: (N,K,3) or (C,N,K,3) with sh_degree <= 3, or None.
    Returns radii (C,N,2), means2d (C,N,2), depths (C,N), conics (C,N,3), compensations (C,N) or None,
    colors (C,N,3) or None."""
    degree = -1 if sh_degree is None else int(sh_degree)
    per_cam = int(sh is not None and sh.dim() == 4)
    settings = (int(width), int(height), float(eps2d), float(near_plane), float(far_plane), float(radius_clip),
                int(bool(calc_compensations)), degree, per_cam)
    sh_arg = sh if degree >= 0 else torch.zeros(1, 1, 3)
    m2, con, dep, comp, col, radii = _ProjectFn.apply(means, quats, scales, opacities, sh_arg, viewmats, Ks, settings)
    return radii, m2, dep, con, (comp if calc_compensations else None), (col if degree >= 0 else None)
