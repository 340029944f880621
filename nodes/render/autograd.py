"""torch.autograd.Function around the Warp splat rasteriser, and ``rasterize`` (the contract entry point).

Forward runs the kernels of ``kernels.py`` on Warp's CPU device; the compositing (forward and backward)
is split into tile chunks pulled by the threads of a small pool (Warp CPU launches are single-threaded
and release the GIL), each worker with its own gradient buffer (Warp's CPU atomics are plain adds). Backward:
hand-written adjoints throughout: the compositing (``kernels.composite_backward``), the projection
(``kernels.project_backward``) and the SH colour (``sh_adjoint.sh_backward``); surfels use Warp's generated adjoint
of ``surfel_kernels.surfel_project``.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import torch
import warp as wp

from splatbridge import InputError, NodeError

from . import buffers, launches, sh_adjoint, threads
from . import kernels as K
from . import surfel_kernels as SK
from .reference import add_depth_normal, check_inputs, check_modes

_DEVICE = "cpu"

# one home for the thread pool and the tensor<->Warp helpers (shared with gsplat.autograd)
set_threads, get_threads = threads.set_threads, threads.get_threads
parallel_log, last_thread_cpu, PARALLEL_LOG_MAX = threads.parallel_log, threads.last_thread_cpu, threads.PARALLEL_LOG_MAX
_zeros, _warp_views = buffers.zeros, buffers.wp_views
_wp = buffers.wp_tmp  # views used inside one call (cached by pointer and shape)
_run_ranges, _run_dynamic, _run_static = threads.run_ranges, threads.run_dynamic, threads.run_static
_split_tiles = threads.split_tiles
_MIN_PARALLEL_PAIRS, _CHUNKS_PER_THREAD = threads.MIN_PARALLEL_PAIRS, threads.CHUNKS_PER_THREAD


def __key_settings__() -> dict:
    """Enters the cache key of every node whose code imports this module (docs/cache.md): the backward's
    per-worker gradient sums, and so fitted values, follow the compositing thread count."""
    return {"threads": threads.get_threads()}


class _Projected:
    """Per-Gaussian projection outputs as torch tensors (shared with their Warp views)."""

    def __init__(self, n: int, mode: str = "3dgs"):
        f = torch.float32
        self.mode = mode
        self.mean2d = _zeros(n, 2, dtype=f)
        self.depth = _zeros(n, dtype=f)
        self.opacity = _zeros(n, dtype=f)
        self.colors = _zeros(n, 3, dtype=f)
        self.normals = _zeros(n, 3, dtype=f)
        self.radii = _zeros(n, dtype=torch.int32)
        self.cutoff = _zeros(n, dtype=f)
        if mode == "surfel":
            self.tu, self.tv, self.tw = (_zeros(n, 3, dtype=f) for _ in range(3))
            self.bin_mu = _zeros(n, 2, dtype=f)
            self.conic = _zeros(n, 3, dtype=f)  # binning ellipse
            self.counts = None  # counted by kernels.count_tiles in _bin
        else:
            self.conic = _zeros(n, 3, dtype=f)
            self.bin_mu = self.mean2d
            self.rec = _zeros(n, K.REC, dtype=f)  # the compositing record (kernels.REC)
            self.counts = _zeros(n, dtype=torch.int32)  # tiles per Gaussian, counted by kernels.project

    def tensors(self):
        if self.mode == "surfel":
            return [self.mean2d, self.tu, self.tv, self.tw, self.depth, self.opacity, self.colors, self.normals,
                    self.radii, self.bin_mu, self.conic, self.cutoff]
        return [self.mean2d, self.conic, self.depth, self.opacity, self.colors, self.normals, self.radii, self.cutoff,
                self.rec, self.counts]

    def warp_outputs(self):
        """Warp views of ``tensors()``, made once (wrapping costs ~30 µs a tensor; a step used ~100)."""
        if getattr(self, "_views", None) is None:
            ts = self.tensors()
            self._views = [buffers.wp_view(t, K.vec16) if t.dim() == 2 and t.shape[1] == K.REC else v
                           for t, v in zip(ts, _warp_views(ts))]
            self._by_id = {id(t): v for t, v in zip(self.tensors(), self._views)}
        return self._views

    def view(self, t: torch.Tensor):
        """The cached Warp view of one of ``tensors()``."""
        self.warp_outputs()
        return self._by_id[id(t)]


class _Pool:
    """Free 3DGS ``_Projected`` sets (with the binning and per-pixel buffers of one render) for reuse: a fit
    renders the same N and size every step, and fresh buffers of that size cost page faults (~0.3 ms for the
    REC array alone). A set is taken in ``forward`` and given back when its backward is done (or at once when
    no gradient is needed), so a set is never shared by two live renders; a render whose graph is dropped
    without a backward just leaves its set to the garbage collector. Only one size, one set, and sets under
    MAX_BYTES are kept (a 1 M-Gaussian render's buffers are not held for the life of the process)."""

    MAX = 1
    MAX_BYTES = 256 * 2**20

    def __init__(self):
        self._lock = threading.Lock()
        self._free: dict[tuple, list] = {}

    def take(self, n: int, mode: str, P: int) -> "_Projected":
        if mode == "3dgs":
            with self._lock:
                lst = self._free.get((n, P))
                if lst:
                    return lst.pop()
        proj = _Projected(n, mode)
        proj.key = (n, P)
        return proj

    def give(self, proj: "_Projected") -> None:
        if proj.mode != "3dgs":
            return
        size = sum(t.numel() * t.element_size() for t in vars(proj).values() if isinstance(t, torch.Tensor))
        if size > self.MAX_BYTES:
            return
        with self._lock:
            for k in [k for k in self._free if k != proj.key]:  # the fit's size changed: drop the old sets
                del self._free[k]
            lst = self._free.setdefault(proj.key, [])
            if len(lst) < self.MAX:
                lst.append(proj)


_POOL = _Pool()


def _grow(proj, name: str, size: int, dtype=torch.int32) -> torch.Tensor:
    """A buffer of ``proj`` of at least ``size`` elements (uninitialised), kept for the next render."""
    buf = getattr(proj, name, None)
    if buf is None or buf.numel() < size:
        buf = torch.empty(max(size + size // 4, 2), dtype=dtype)
        setattr(proj, name, buf)
    return buf[:size]


def _zeroed(proj, name: str, shape: tuple) -> torch.Tensor:
    """``_grow``'s buffer as a zero-filled float32 tensor of ``shape`` (numpy's fill: single-threaded)."""
    t = _grow(proj, name, math.prod(shape), torch.float32).view(shape)
    if t.numel():
        t.numpy().fill(0.0)
    return t


_CAMS: dict[tuple, list] = {}  # a fit's few cameras: their Warp parameters are made once, not every step
_CAMS_MAX = 256


def _camera_params(w2c: torch.Tensor, intrinsics: torch.Tensor, width, height, degree, near):
    """Warp launch parameters of one camera (the list is shared between calls: read it, do not change it)."""
    w_c, k_c = w2c.detach().cpu(), intrinsics.detach().cpu()
    key = (w_c.dtype, w_c.numpy().tobytes(), k_c.dtype, k_c.numpy().tobytes(), int(width), int(height),
           int(degree), float(near))
    hit = _CAMS.get(key)
    if hit is None:
        hit = _camera_params_uncached(w_c, k_c, width, height, degree, near)
        if len(_CAMS) >= _CAMS_MAX:
            _CAMS.clear()
        _CAMS[key] = hit
    return hit


def _camera_params_uncached(w2c: torch.Tensor, intrinsics: torch.Tensor, width, height, degree, near):
    w = w2c.detach().to(torch.float64).cpu()
    R, t = w[:3, :3], w[:3, 3]
    centre = -R.T @ t
    fx, fy, cx, cy = (float(v) for v in intrinsics.detach().to(torch.float64).cpu())
    return [wp.mat33(*R.flatten().tolist()), wp.vec3(*t.tolist()), wp.vec3(*centre.tolist()),
            fx, fy, cx, cy, int(width), int(height), int(degree), float(near)]


def _project_inputs(means, log_scales, quats, logits, sh, oscale=None):
    """Warp views in the kernels' argument order; oscale (N,) per-Gaussian opacity factor (default 1)."""
    if oscale is None:
        oscale = torch.from_numpy(np.ones(means.shape[0], np.float32))
    keep = buffers.wp_view  # these views keep their tensors alive (callers pass temporaries)
    return [keep(means, wp.vec3), keep(log_scales, wp.vec3), keep(quats, wp.vec4), keep(logits), keep(oscale),
            keep(sh, wp.vec3)]


def _launch_project(inputs, cam, outputs, adj_inputs=None, adj_outputs=None, kernel=K.project, aa: bool = False):
    """``kernels.project`` (or its Warp-generated adjoint) over halves of the Gaussians concurrently;
    ``aa``: the 3DGS kernel's antialiased flag (``rasterize(antialiased=)``)."""
    n = inputs[0].shape[0]
    if n == 0:
        return
    n_par = threads.get_threads() if n >= _MIN_PARALLEL_PAIRS // 4 else 1
    bounds = [round(n * j / n_par) for j in range(n_par + 1)]
    ranges = [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    cam = cam + [int(aa)] if kernel is K.project else cam
    if adj_inputs is None:
        _run_ranges(lambda a, b: wp.launch(kernel, b - a, inputs + cam + [a], outputs, device=_DEVICE), ranges)
    else:
        _run_ranges(lambda a, b: wp.launch(kernel, b - a, inputs + cam + [a], outputs,
                                           adj_inputs=adj_inputs + cam + [a], adj_outputs=adj_outputs,
                                           adjoint=True, device=_DEVICE), ranges)


def _project_backward(inputs, grads, proj, cam, adj, aa: bool = False) -> None:
    """Gradients of ``kernels.project`` (3DGS) into ``grads`` (means, log_scales, quats, logits, sh, oscale):
    the hand-written ``project_backward`` for the geometry and opacity (and the colour at SH degree 0),
    ``sh_adjoint.sh_backward`` for the colour at degree 1-3; both over halves of the Gaussians like the forward."""
    means, log_scales, quats, logits, sh, oscale = inputs
    n = means.shape[0]
    rot, trans, centre, fx, fy, _cx, _cy, width, height, degree, _near = cam
    geo_in = [_wp(means, wp.vec3), _wp(log_scales, wp.vec3), _wp(quats, wp.vec4), _wp(logits), _wp(oscale),
              proj.view(proj.radii), rot, trans, fx, fy, width, height, int(aa)]
    geo_adj = [_wp(adj["mean2d"], wp.vec2), _wp(adj["conic"], wp.vec3), _wp(adj["depth"]), _wp(adj["opacity"])]
    geo_out = [_wp(grads[0], wp.vec3), _wp(grads[1], wp.vec3), _wp(grads[2], wp.vec4), _wp(grads[3]), _wp(grads[5]),
               int(degree == 0), proj.view(proj.colors), _wp(adj["colors"], wp.vec3), _wp(grads[4], wp.vec3)]
    if degree > 0:
        sh_in = [_wp(means, wp.vec3), _wp(sh, wp.vec3), centre, degree, proj.view(proj.radii), proj.view(proj.colors),
                 _wp(adj["colors"], wp.vec3)]
        sh_out = [_wp(grads[0], wp.vec3), _wp(grads[4], wp.vec3)]

    def run(a, b):
        wp.launch(K.project_backward, b - a, geo_in + [a] + geo_adj, geo_out, device=_DEVICE)
        if degree > 0:  # after the geometry's: both add to the same means' gradients, one range per thread
            wp.launch(sh_adjoint.sh_backward, b - a, sh_in + [a], sh_out, device=_DEVICE)

    n_par = threads.get_threads() if n >= _MIN_PARALLEL_PAIRS // 4 else 1
    bounds = [round(n * j / n_par) for j in range(n_par + 1)]
    _run_ranges(run, [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a])


def _bin(proj: _Projected, width: int, height: int):
    """Depth order, tile lists and per-tile ranges. Returns (gauss_ids, starts, ends, n_pairs)."""
    n = len(proj.depth)
    tiles_x, tiles_y = -(-width // K.TILE), -(-height // K.TILE)
    n_tiles = tiles_x * tiles_y
    starts = _zeros(n_tiles, dtype=torch.int32)
    ends = _zeros(n_tiles, dtype=torch.int32)
    if n == 0:
        return torch.zeros(0, dtype=torch.int32), starts, ends, 0
    dkeys = _grow(proj, "_dkeys", 2 * n, torch.float32)
    order = _grow(proj, "_order", 2 * n)
    wp.launch(K.depth_keys, n, [proj.view(proj.depth), proj.view(proj.radii)], [_wp(dkeys), _wp(order)], device=_DEVICE)
    wp.utils.radix_sort_pairs(_wp(dkeys), _wp(order), n)
    order_n = order[:n].numpy()
    mean2d, conic, cutoff = proj.view(proj.bin_mu), proj.view(proj.conic), proj.view(proj.cutoff)
    n_par = threads.get_threads() if n >= _MIN_PARALLEL_PAIRS // 4 else 1
    bounds = [round(n * j / n_par) for j in range(n_par + 1)]
    g_ranges = [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    counts = proj.counts
    if counts is None:  # surfels: their binning ellipse is counted here (3DGS: by kernels.project)
        counts = torch.empty(n, dtype=torch.int32)
        _run_ranges(lambda a, b: wp.launch(K.count_tiles, b - a, [a, mean2d, conic, cutoff, tiles_x, tiles_y, width,
                                                                  height], [_wp(counts)], device=_DEVICE), g_ranges)
    offsets, total = buffers.depth_rank_offsets(counts.numpy(), order_n)
    if total >= 2**31 - 1:
        raise NodeError(f"rasterize: {total} Gaussian-tile pairs exceed the int32 intersection buffer; "
                        "render at a lower resolution or with fewer/smaller Gaussians")
    offsets = torch.from_numpy(offsets)
    keys = _grow(proj, "_keys", max(2 * total, 2))
    ids = _grow(proj, "_ids", max(2 * total, 2))
    if total:
        _run_ranges(lambda a, b: wp.launch(K.emit_tiles, b - a, [a, mean2d, conic, cutoff, tiles_x, tiles_y, width,
                                                                 height, _wp(offsets)], [_wp(keys), _wp(ids)],
                                           device=_DEVICE), g_ranges)
        end_bit = max(1, int(math.ceil(math.log2(n_tiles + 1))))
        wp.utils.radix_sort_pairs(_wp(keys), _wp(ids), total, 0, end_bit)
        wp.launch(K.tile_ranges, total, [_wp(keys), total], [_wp(starts), _wp(ends)], device=_DEVICE)
    return ids[:total].contiguous(), starts, ends, total


class _RasterizeFn(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means, log_scales, quats, logits, sh, oscale, w2c, intrinsics, background, part_id,
                absgrad_accum, mesh_depth, bg_px, settings):
        width, height, degree, near, mode, n_parts, extras, aa = settings
        surfel = mode == "surfel"
        n = means.shape[0]
        dev_inputs = [t.detach().to(torch.float32).contiguous() for t in (means, log_scales, quats, logits, sh, oscale)]
        proj = _POOL.take(n, mode, width * height)
        cam = _camera_params(w2c, intrinsics, width, height, degree, near)
        ctx.cam = cam
        kernel = SK.surfel_project if surfel else K.project
        if n:
            _launch_project(_project_inputs(*dev_inputs), cam, proj.warp_outputs(), kernel=kernel, aa=aa)
        ids, starts, ends, total = _bin(proj, width, height)
        tiles_x = -(-width // K.TILE)
        P = width * height
        f = torch.float32
        out = {"rgb": torch.empty(P, 3, dtype=f), "alpha": torch.empty(P, dtype=f), "depth": torch.empty(P, dtype=f),
               "median_depth": torch.empty(P, dtype=f), "normal": torch.empty(P, 3, dtype=f),
               "part_id": torch.empty(P, dtype=torch.int32)}
        T_final = _grow(proj, "_T_final", P, f)
        last = _grow(proj, "_last", P)
        bg = wp.vec3(*[float(v) for v in background])
        if part_id is not None:
            part = part_id.to(torch.int32).contiguous()
        else:
            part = getattr(proj, "_part0", None)
            if part is None:
                part = proj._part0 = _zeros(max(n, 1), dtype=torch.int32)
        scratch_w, scratch_done = _grow(proj, "_best_w", P, f), _grow(proj, "_done", P)
        occl = int(mesh_depth is not None)
        md = mesh_depth.reshape(P).to(f).contiguous() if occl else _zeros(1, dtype=f)
        bgp = bg_px.reshape(P, 3).to(f).contiguous() if occl else _zeros(1, 3, dtype=f)
        part_acc = _zeros(max(n_parts, 1) * P if n_parts else 1, dtype=f)
        modes = [occl, _wp(bgp, wp.vec3), _wp(md), int(n_parts), _wp(part_acc)]
        dist = torch.empty(P, dtype=f) if surfel else _zeros(P, dtype=f)
        D2 = torch.empty(P, dtype=f) if surfel else None
        if surfel:
            shared = ([_wp(starts), _wp(ends), _wp(ids)]
                      + [proj.view(t) for t in (proj.mean2d, proj.tu, proj.tv, proj.tw, proj.bin_mu, proj.conic,
                                                  proj.opacity, proj.cutoff, proj.colors, proj.normals)]
                      + [_wp(part), int(part_id is not None), bg, _wp(scratch_w), _wp(scratch_done), _wp(D2)] + modes)
            outs = [_wp(out["rgb"], wp.vec3), _wp(out["alpha"]), _wp(out["depth"]), _wp(out["median_depth"]),
                    _wp(out["normal"], wp.vec3), _wp(out["part_id"]), _wp(dist), _wp(T_final), _wp(last)]
            comp = SK.surfel_composite
        else:
            shared = [_wp(starts), _wp(ends), _wp(ids), proj.view(proj.rec), int(extras), _wp(part),
                      int(part_id is not None), bg] + modes
            outs = [_wp(out["rgb"], wp.vec3), _wp(out["alpha"]), _wp(out["depth"]), _wp(out["median_depth"]),
                    _wp(out["normal"], wp.vec3), _wp(out["part_id"]), _wp(T_final), _wp(last)]
            comp = K.composite

        chunk_launch = launches.Chunked(comp, [tiles_x, width, height] + shared, outs, device=_DEVICE)

        def run(worker, t0, t1):
            chunk_launch(worker, t0, t1 - t0)

        workers = threads.get_threads() if total >= _MIN_PARALLEL_PAIRS else 1
        chunks = _split_tiles(starts, ends, workers * _CHUNKS_PER_THREAD if workers > 1 else 1)
        workers = min(workers, len(chunks))
        _run_dynamic(run, chunks, workers, "composite")
        ctx.settings = settings
        ctx.set_materialize_grads(False)  # an unused output's cotangent arrives as None, not a zero tensor
        ctx.bg = bg
        ctx.occl = (occl, bgp, md)
        ctx.chunks, ctx.workers = chunks, workers
        ctx.absgrad_accum = absgrad_accum
        ctx.proj = proj
        ctx.D2 = D2
        ctx.save_for_backward(means, log_scales, quats, logits, sh, oscale, ids, starts, out["depth"], T_final, last)
        H, W = height, width
        part_alpha = part_acc.reshape(max(n_parts, 1), H, W)[:n_parts] if n_parts else torch.zeros(0, H, W)
        radii = proj.radii.clone() if proj.mode == "3dgs" else proj.radii  # a pooled set's radii are reused
        non_diff = [out["median_depth"], out["part_id"], radii, part_alpha]
        if not surfel:
            non_diff += [out["normal"], dist]
        ctx.mark_non_differentiable(*non_diff)
        if not any(ctx.needs_input_grad):  # no backward will read the set
            ctx.proj = None
            _POOL.give(proj)
        return (out["rgb"].reshape(H, W, 3), out["alpha"].reshape(H, W), out["depth"].reshape(H, W),
                out["median_depth"].reshape(H, W), out["normal"].reshape(H, W, 3), out["part_id"].reshape(H, W),
                radii, part_alpha, dist.reshape(H, W))

    @staticmethod
    def backward(ctx, v_rgb, v_alpha, v_depth, _vm, v_normal, _vp, _vr, _vpa, v_dist):
        means, log_scales, quats, logits, sh, oscale, ids, starts, out_depth, T_final, last = ctx.saved_tensors
        width, height, degree, near, mode, n_parts, _extras, aa = ctx.settings
        surfel = mode == "surfel"
        proj = ctx.proj
        if proj is None:
            raise NodeError("rasterize: a second backward through one render (retain_graph) is not supported; "
                            "render again for each backward")
        n = means.shape[0]
        P = width * height
        f = torch.float32
        z = _zeros
        v_rgb = z(P, 3, dtype=f) if v_rgb is None else v_rgb.to(f).reshape(P, 3).contiguous()
        v_alpha = z(P, dtype=f) if v_alpha is None else v_alpha.to(f).reshape(P).contiguous()
        has_depth = int(v_depth is not None)  # grads are not materialised: None = no cotangent
        v_depth = z(P, dtype=f) if v_depth is None else v_depth.to(f).reshape(P).contiguous()
        nt = ctx.workers  # one gradient buffer per worker (Warp CPU atomics are plain adds)
        tiles_x = -(-width // K.TILE)
        occl, bgp, md = ctx.occl
        if surfel:
            v_normal = z(P, 3, dtype=f) if v_normal is None else v_normal.to(f).reshape(P, 3).contiguous()
            v_dist = z(P, dtype=f) if v_dist is None else v_dist.to(f).reshape(P).contiguous()
            names = ("mean2d", "tu", "tv", "tw", "opacity", "colors", "normals")
            adj = {k: z(nt, n, *((2,) if k == "mean2d" else (3,) if k not in ("opacity",) else ()), dtype=f)
                   for k in names}
            shared = ([_wp(starts), _wp(ids)]
                      + [proj.view(t) for t in (proj.mean2d, proj.tu, proj.tv, proj.tw, proj.bin_mu, proj.conic,
                                                  proj.opacity, proj.cutoff, proj.colors, proj.normals)]
                      + [ctx.bg, occl, _wp(bgp, wp.vec3), _wp(md), _wp(out_depth), _wp(ctx.D2), _wp(T_final),
                         _wp(last), _wp(v_rgb, wp.vec3), _wp(v_alpha), _wp(v_depth), _wp(v_normal, wp.vec3),
                         _wp(v_dist)] + [buffers.wp_view(torch.empty(P, dtype=f)) for _ in range(3)])
            comp_bw = SK.surfel_composite_backward
        else:
            names = ("mean2d", "conic", "opacity", "colors", "depth")
            adj = {k: _zeroed(proj, "_adj_" + k, (nt, n, *dims))
                   for k, dims in (("mean2d", (2,)), ("conic", (3,)), ("opacity", ()), ("colors", (3,)), ("depth", ()))}
            shared = [_wp(starts), _wp(ids), proj.view(proj.rec), ctx.bg, occl, _wp(bgp, wp.vec3),
                      _wp(md), _wp(out_depth), _wp(T_final), _wp(last),
                      _wp(v_rgb, wp.vec3), _wp(v_alpha), _wp(v_depth), has_depth]
            comp_bw = K.composite_backward

        worker_outs = [_warp_views([adj[k][j] for k in names]) for j in range(nt)]  # once per worker, not per chunk

        chunk_launch = launches.Chunked(comp_bw, [tiles_x, width, height] + shared, worker_outs,
                                        per_worker_outputs=True, device=_DEVICE)

        def run(j, t0, t1):
            chunk_launch(j, t0, t1 - t0)

        if n and P:
            _run_static(run, ctx.chunks, nt, "composite_backward")
        adj = {k: v[0] if nt == 1 else torch.from_numpy(v.numpy().sum(0)) for k, v in adj.items()}
        if ctx.absgrad_accum is not None:
            ctx.absgrad_accum.add_(adj["mean2d"].norm(dim=-1).to(ctx.absgrad_accum.dtype))

        inputs = [t.detach().to(f).contiguous() for t in (means, log_scales, quats, logits, sh, oscale)]
        grads = [_zeros(*t.shape) for t in inputs]
        if n:
            outputs = proj.warp_outputs()
            if surfel:
                adj_t = [adj["mean2d"], adj["tu"], adj["tv"], adj["tw"], z(n, dtype=f), adj["opacity"], adj["colors"],
                         adj["normals"], z(n, dtype=torch.int32), z(n, 2, dtype=f), z(n, 3, dtype=f), z(n, dtype=f)]
            else:
                adj_t = [adj["mean2d"], adj["conic"], adj["depth"], adj["opacity"], adj["colors"], z(n, 3, dtype=f),
                         z(n, dtype=torch.int32), z(n, dtype=f)]
            if surfel:
                _launch_project(_project_inputs(*inputs), ctx.cam, outputs, _project_inputs(*grads),
                                _warp_views(adj_t), kernel=SK.surfel_project)
            else:
                _project_backward(inputs, grads, proj, ctx.cam, adj, aa)
        grads = [g.to(t.dtype) for g, t in zip(grads, (means, log_scales, quats, logits, sh, oscale))]
        ctx.proj = None
        _POOL.give(proj)
        return (*grads, None, None, None, None, None, None, None, None)


def rasterize(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width: int, height: int, *,
              sh_degree: int | None = None, background=None, part_id=None, near: float = 0.01,
              absgrad_accum=None, mode: str = "3dgs", part_weights=None, part_alpha: bool = False,
              mesh_depth=None, mesh_rgb=None, extra_outputs: bool = True,
              antialiased: bool = False) -> dict[str, torch.Tensor]:
    """Render one camera with the Warp tile rasteriser; differentiable in rgb, alpha and depth.

    means (N,3), log_scales (N,3), quats (N,4 wxyz, any length), logit_opacities (N,), sh (N,K,3):
    float32 CPU tensors; w2c (4,4) OpenCV world->camera; intrinsics (4,) [fx, fy, cx, cy] pixels (pixel
    centres at +0.5); background (3,) composited under the remaining transmittance (default black);
    part_id (N,) int32 or None; absgrad_accum (N,): backward adds ||dL/d mean2d|| (pixels) per Gaussian.
    Returns rgb (H,W,3), alpha (H,W), depth (H,W) expected camera z, median_depth (H,W), normal (H,W,3)
    world frame, part_id (H,W) int32, radii (N,) int32 — identical maths to ``reference.rasterize_dense``.

    Modes (docs/rasteriser.md "Modes"): ``mode="surfel"`` renders 2DGS disks (ray–splat intersection; depth
    of the intersection; normal and extra "distortion" (H,W) differentiable, plus "depth_normal" (H,W) =
    1 − normal·normal_from_depth and "normal_from_depth" (H,W,3)). ``part_weights`` (P,) float (needs
    part_id; learnable): the opacity of Gaussian i is scaled by ω[part_id[i]], so ω_p = 0 removes part p
    exactly. ``part_alpha=True`` adds "part_alpha" (P,H,W) = Σ over part p of wᵢ (needs part_id;
    P = len(part_weights) or max(part_id)+1). ``mesh_depth`` (H,W) camera z of an opaque mesh (<= 0 or
    inf: no mesh) with ``mesh_rgb`` (H,W,3): Gaussians behind the mesh are skipped per pixel and the mesh
    colour replaces the background under the remaining transmittance (UniMGS-style one pass).
    ``extra_outputs=False`` (3DGS): median_depth, normal and part_id are not computed and not returned (a
    fit that reads only rgb / alpha / depth saves their per-pair work); surfels always compute them.
    ``antialiased=True`` (3DGS; gsplat's ``rasterize_mode="antialiased"``, Mip-Splatting's 2D filter): each
    opacity is multiplied by ρ = sqrt(max(0, det Σ / det(Σ + 0.3·I))) of its screen covariance Σ, so the 0.3 px²
    low-pass no longer dilates splat outlines by ~1 px; the extent and the 1/255 cut use o·ρ, and the
    gradients carry ∂ρ/∂Σ and ∂ρ/∂o. Off by default (the same bytes as before the option).
    """
    degree = check_inputs(means, log_scales, quats, logit_opacities, sh, w2c, intrinsics, width, height,
                          sh_degree, background, part_id, absgrad_accum, where="rasterize")
    for name, t in (("means", means), ("w2c", w2c)):
        if t.device.type != "cpu":
            raise InputError(f"rasterize: '{name}' must be a CPU tensor (the Warp rasteriser runs on Warp's CPU device), "
                             f"got device {t.device}")
    oscale, n_parts, md, bg_px = check_modes(means, part_id, width, height, background, mode, part_weights,
                                             part_alpha, mesh_depth, mesh_rgb, where="rasterize")
    if antialiased and mode == "surfel":
        raise InputError("rasterize: antialiased=True applies to mode='3dgs' only (the opacity compensation of "
                         "the EWA low-pass); surfels use the 2DGS screen-space filter, pass antialiased=False")
    bg = (0.0, 0.0, 0.0) if background is None else tuple(float(v) for v in background.detach().cpu())
    K_use = (degree + 1) ** 2
    sh_in = sh[:, :K_use] if sh.shape[1] != K_use else sh
    out = _RasterizeFn.apply(means, log_scales, quats, logit_opacities, sh_in, oscale, w2c, intrinsics, bg, part_id,
                             absgrad_accum, md, bg_px, (int(width), int(height), degree, float(near), mode, n_parts,
                                                                bool(extra_outputs), bool(antialiased)))
    keys = ("rgb", "alpha", "depth", "median_depth", "normal", "part_id", "radii")
    res = dict(zip(keys, out[:7]))
    if not extra_outputs and mode != "surfel":
        for k in ("median_depth", "normal", "part_id"):
            del res[k]
    if n_parts:
        res["part_alpha"] = out[7]
    if mode == "surfel":
        res["distortion"] = out[8]
        add_depth_normal(res, w2c, intrinsics)
    return res
