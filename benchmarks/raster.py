"""Benchmark of the Warp splat rasteriser (render.gaussians) against pure-torch peers, in one process.

    python benchmarks/raster.py            # 100 k Gaussians at 512², 1 M at 1024² (DESIGN §9 scene)
    python benchmarks/raster.py --tiny     # seconds; CI smoke test
    python benchmarks/raster.py --skip-1m  # only the 100 k case
    python benchmarks/raster.py --versus-legacy  # 100 k at 512²: today vs before issue 19, interleaved, and
                                                 # useful pairs/s vs numpy's element-wise limit (raster.md section)

Scene: N Gaussians with camera z in [2, 6] inside a 60° frustum, SH degree 3, log-scales uniform in
[-5.2, -3.8] (≈ 8 M Gaussian-pixel pairs inside 3σ at 100 k / 512², as DESIGN §9).
Peers: the tiled pure-torch rasteriser (64-px tiles, autograd; timed on a sample of tiles and
extrapolated by per-tile work when the full image does not fit in memory), the dense torch reference
(every pair; small size only), gsplat's pure-torch projection (`gsplat.cuda._torch_impl`), and 1 vs 2
threads of our own compositing. Writes a Markdown section to benchmarks/results/raster.md.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import threading
import time
from pathlib import Path

import torch
import warp as wp

from splatbridge.nodes.render import autograd as A
from splatbridge.nodes.render import reference as R

ARGS = ("means", "log_scales", "quats", "logit_opacities", "sh")
SCALE_RANGE = (-5.2, -3.8)
RESULTS = Path(__file__).parent / "results" / "raster.md"


# --------------------------------------------------------------------------------------------------
# helpers


class PeakRSS:
    """Peak resident-set growth (bytes) over a block, sampled every 2 ms from /proc/self/statm."""

    def __enter__(self):
        self.page = os.sysconf("SC_PAGE_SIZE")
        self.base = self._rss()
        self.peak = self.base
        self._stop = False
        self._t = threading.Thread(target=self._poll, daemon=True)
        self._t.start()
        return self

    def _rss(self):
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * self.page

    def _poll(self):
        while not self._stop:
            self.peak = max(self.peak, self._rss())
            time.sleep(0.002)

    def __exit__(self, *exc):
        self._stop = True
        self._t.join()
        self.peak = max(self.peak, self._rss())
        self.delta = self.peak - self.base


def scene(n, res, seed=0):
    s = R.random_scene(n, sh_degree=3, seed=seed, scale_range=SCALE_RANGE)
    return s, torch.eye(4), R.intrinsics_from_fov(res, res, 60.0)


def cotangents(res, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(res, res, 3, generator=g), torch.randn(res, res, generator=g), torch.randn(res, res, generator=g)


def backward(out, cot):
    """Backpropagate random cotangents of rgb, alpha, depth (no loss ops of our own to time)."""
    torch.autograd.backward([out["rgb"], out["alpha"], out["depth"]], list(cot))


def time_warp(s, w2c, Kt, res, cot, threads, reps):
    """median wall and CPU seconds of forward and backward with ``threads`` compositing threads."""
    A.set_threads(threads)
    fw, bw, fc, bc, fe, be = [], [], [], [], [], []

    def balance(total):
        # speed-up an idle machine would give: total CPU / (serial CPU + Σ over concurrent sections of the
        # slowest worker); every concurrent section (projection, tile counting, compositing) is logged
        par_sum = sum(p[0] for p in A.parallel_log)
        par_max = sum(p[1] for p in A.parallel_log)
        A.parallel_log.clear()
        return total / (max(total - par_sum, 0.0) + par_max)

    for _ in range(reps):
        params = [s[k].clone().requires_grad_(True) for k in ARGS]
        A.parallel_log.clear()
        t0, c0 = time.perf_counter(), time.process_time()
        out = A.rasterize(*params, w2c, Kt, res, res)
        t1, c1 = time.perf_counter(), time.process_time()
        fe.append(balance(c1 - c0))
        backward(out, cot)
        t2, c2 = time.perf_counter(), time.process_time()
        be.append(balance(c2 - c1))
        fw.append(t1 - t0), bw.append(t2 - t1), fc.append(c1 - c0), bc.append(c2 - c1)
    A.set_threads(2)
    # minimum over repetitions: the least disturbed run on a shared machine
    return {"fwd": min(fw), "bwd": min(bw), "fwd_cpu": min(fc), "bwd_cpu": min(bc),
            "fwd_balance": statistics.median(fe), "bwd_balance": statistics.median(be)}


def warp_stages(s, w2c, Kt, res):
    """Single-thread CPU seconds of project and bin; pair counts."""
    A.set_threads(1)
    n = len(s["means"])
    proj = A._Projected(n)
    cam = A._camera_params(w2c, Kt, res, res, 3, 0.01)
    c0 = time.thread_time()
    A._launch_project(A._project_inputs(*(s[k].contiguous() for k in ARGS)), cam, proj.warp_outputs())
    c1 = time.thread_time()
    ids, starts, ends, total = A._bin(proj, res, res)
    c2 = time.thread_time()
    A.set_threads(2)
    conic = proj.conic.double()
    det = conic[:, 0] * conic[:, 2] - conic[:, 1] ** 2
    vis = proj.radii > 0
    inside = float((math.pi * 9.0 / det[vis].sqrt()).sum())         # 3σ-ellipse area per Gaussian
    r = proj.radii.double()
    m = proj.mean2d.double()
    tx = lambda lo, hi: (torch.clamp(torch.floor((hi - 0.5) / 16), max=res / 16 - 1)
                         - torch.clamp(torch.floor((lo - 0.5) / 16), min=0) + 1).clamp_min(0)
    box = float((tx(m[:, 0] - r, m[:, 0] + r) * tx(m[:, 1] - r, m[:, 1] + r))[vis].sum())
    return {"project_cpu": c1 - c0, "bin_cpu": c2 - c1, "pairs_listed": total, "pairs_box": box,
            "pairs_inside": inside, "visible": int(vis.sum())}


def _lean_composite(sel, xs, ys):
    """rgb, alpha, depth of one tile in plain torch (no early stop, no median/normal/part: the lean peer)."""
    dx = xs[None] - sel["mean2d"][:, :1]
    dy = ys[None] - sel["mean2d"][:, 1:]
    c = sel["conic"]
    maha = c[:, :1] * dx * dx + 2 * c[:, 1:2] * dx * dy + c[:, 2:] * dy * dy
    a = torch.clamp_max(sel["opacity"][:, None] * torch.exp(-0.5 * maha), R.ALPHA_MAX)
    a = torch.where(a >= R.ALPHA_MIN, a, torch.zeros_like(a))
    t = torch.cumprod(torch.cat([torch.ones_like(a[:1]), 1 - a[:-1]], 0), 0)
    w = a * t
    acc = w.sum(0)
    return {"rgb": w.T @ sel["colors"], "alpha": acc,
            "depth": (w * sel["depth"][:, None]).sum(0) / acc.clamp_min(1e-8)}


def time_tiled_torch(s, w2c, Kt, res, cot, sample_tiles, tile=64):
    """Tiled pure-torch rasteriser (64-px tiles, autograd): per-tile forward + backward on leaves of one
    projection, then one projection backward. Times a sample of tiles, extrapolated by per-tile work
    (Gaussians touching the tile × pixels). Returns seconds and the fraction of work measured."""
    params = [s[k].clone().requires_grad_(True) for k in ARGS]
    t0 = time.perf_counter()
    proj = R.project(*params, w2c, Kt, res, res, 3, 0.01)
    idx = R._sorted_visible(proj, None)
    sel = R._select(proj, idx)
    t_proj = time.perf_counter() - t0
    diff = ("mean2d", "conic", "depth", "opacity", "colors")
    leaves = {k: (sel[k].detach().clone().requires_grad_(True) if k in diff else sel[k]) for k in sel}
    r = sel["radii"].double()
    m2 = sel["mean2d"].detach().double()
    tiles = [(x0, y0) for y0 in range(0, res, tile) for x0 in range(0, res, tile)]

    def hits(x0, y0):
        x1, y1 = min(x0 + tile, res), min(y0 + tile, res)
        return torch.nonzero((m2[:, 0] + r > x0) & (m2[:, 0] - r < x1) & (m2[:, 1] + r > y0) & (m2[:, 1] - r < y1)).flatten()

    hit_lists = [hits(*t) for t in tiles]
    work = [len(h) * tile * tile for h in hit_lists]
    chosen = range(len(tiles)) if not sample_tiles or sample_tiles >= len(tiles) else \
        sorted({int(i) for i in torch.linspace(0, len(tiles) - 1, sample_tiles).round()})
    fwd = bwd = 0.0
    for i in chosen:
        x0, y0 = tiles[i]
        sub = R._select(leaves, hit_lists[i])
        ys, xs = torch.meshgrid(torch.arange(y0, y0 + tile, dtype=torch.float32) + 0.5,
                                torch.arange(x0, x0 + tile, dtype=torch.float32) + 0.5, indexing="ij")
        t0 = time.perf_counter()
        o = _lean_composite(sub, xs.reshape(-1), ys.reshape(-1))
        t1 = time.perf_counter()
        sl = (slice(y0, y0 + tile), slice(x0, x0 + tile))
        l = (o["rgb"].reshape(tile, tile, 3) * cot[0][sl]).sum() + (o["alpha"].reshape(tile, tile) * cot[1][sl]).sum() \
            + (o["depth"].reshape(tile, tile) * cot[2][sl]).sum()
        l.backward()
        t2 = time.perf_counter()
        fwd, bwd = fwd + (t1 - t0), bwd + (t2 - t1)
    frac = sum(work[i] for i in chosen) / max(sum(work), 1)
    t0 = time.perf_counter()
    torch.autograd.backward([sel[k] for k in diff], [leaves[k].grad if leaves[k].grad is not None
                                                     else torch.zeros_like(leaves[k]) for k in diff])
    t_proj_b = time.perf_counter() - t0
    return {"fwd": t_proj + fwd / frac, "bwd": t_proj_b + bwd / frac, "measured_fraction": frac}


def time_dense(s, w2c, Kt, res, cot):
    params = [s[k].clone().requires_grad_(True) for k in ARGS]
    t0 = time.perf_counter()
    out = R.rasterize_dense(*params, w2c, Kt, res, res)
    t1 = time.perf_counter()
    backward(out, cot)
    return {"fwd": t1 - t0, "bwd": time.perf_counter() - t1}


def time_gsplat_projection(s, w2c, Kt, res, reps):
    """gsplat's pure-torch projection (+ SH) forward/backward vs our Warp projection kernel and its adjoint."""
    try:
        from gsplat.cuda import _torch_impl as G
    except Exception as exc:  # not installed, or its import fails on this machine
        return {"error": f"gsplat.cuda._torch_impl unavailable: {type(exc).__name__}: {exc}"}
    n = len(s["means"])
    Km = torch.tensor([[Kt[0], 0, Kt[2]], [0, Kt[1], Kt[3]], [0, 0, 1.0]])
    gf, gb = [], []
    for _ in range(reps):
        p = [s[k].clone().requires_grad_(True) for k in ARGS]
        t0 = time.perf_counter()
        covars, _ = G._quat_scale_to_covar_preci(p[2], torch.exp(p[1]), compute_preci=False)
        radii, means2d, depths, conics, _ = G._fully_fused_projection(p[0], covars, w2c[None], Km[None], res, res)
        cam = torch.linalg.inv(w2c)[:3, 3]
        dirs = p[0] - cam
        colors = G._spherical_harmonics(3, dirs, p[4])
        t1 = time.perf_counter()
        l = means2d.sum() + conics.sum() + depths.sum() + colors.sum() + torch.sigmoid(p[3]).sum()
        l.backward()
        gf.append(t1 - t0), gb.append(time.perf_counter() - t1)
    out = {"gsplat_fwd": min(gf), "gsplat_bwd": min(gb)}
    # ours: the projection kernel and its Warp-generated adjoint
    wf, wb = [], []
    cam = A._camera_params(w2c, Kt, res, res, 3, 0.01)
    for _ in range(reps):
        proj = A._Projected(n)
        ins = A._project_inputs(*(s[k].contiguous() for k in ARGS))
        t0 = time.perf_counter()
        A._launch_project(ins, cam, proj.warp_outputs())
        t1 = time.perf_counter()
        grads = [torch.zeros_like(s[k]) for k in ARGS]
        adj_out = [A.buffers.wp_view(torch.ones(n, 2), wp.vec2), A.buffers.wp_view(torch.ones(n, 3), wp.vec3), A.buffers.wp_view(torch.ones(n)),
                   A.buffers.wp_view(torch.ones(n)), A.buffers.wp_view(torch.ones(n, 3), wp.vec3), A.buffers.wp_view(torch.zeros(n, 3), wp.vec3),
                   A.buffers.wp_view(torch.zeros(n, dtype=torch.int32)), A.buffers.wp_view(torch.zeros(n)),
                   A.buffers.wp_view(torch.zeros(n, A.K.REC), A.K.vec16), A.buffers.wp_view(torch.zeros(n, dtype=torch.int32))]
        t1b = time.perf_counter()
        A._launch_project(ins, cam, proj.warp_outputs(), A._project_inputs(*grads), adj_out)
        wf.append(t1 - t0), wb.append(time.perf_counter() - t1b)
    out.update({"warp_fwd": min(wf), "warp_bwd": min(wb)})
    # gsplat's pixel rasteriser: its torch path calls CUDA-only helpers; record what happens
    try:
        tw = math.ceil(res / 16)
        tiles_per, isect_ids, flatten_ids = G._isect_tiles(means2d.detach(), radii, depths.detach(), 16, tw, tw)
        offsets = G._isect_offset_encode(isect_ids, 1, tw, tw)
        G._rasterize_to_pixels(means2d.detach(), conics.detach(), colors.detach()[None],
                               torch.sigmoid(s["logit_opacities"])[None], res, res, 16, offsets, flatten_ids)
        out["gsplat_raster"] = "ran"
    except Exception as exc:
        out["gsplat_raster"] = f"does not run on CPU: {type(exc).__name__}: {str(exc).splitlines()[0][:120]}"
    return out


# --------------------------------------------------------------------------------------------------
# main


def run(configs, dense_cfg, sample_tiles, reps, gsplat_cfg):
    load0 = os.getloadavg()
    res_rows = []
    for n, res in configs:
        s, w2c, Kt = scene(n, res)
        cot = cotangents(res)
        A.rasterize(*(s[k] for k in ARGS), w2c, Kt, res, res)  # warm-up (kernel load)
        with PeakRSS() as mem:
            params = [s[k].clone().requires_grad_(True) for k in ARGS]
            backward(A.rasterize(*params, w2c, Kt, res, res), cot)
        st = warp_stages(s, w2c, Kt, res)
        t1 = time_warp(s, w2c, Kt, res, cot, 1, reps)
        t2 = time_warp(s, w2c, Kt, res, cot, 2, reps)
        tt = time_tiled_torch(s, w2c, Kt, res, cot, sample_tiles)
        row = {"n": n, "res": res, "mem": mem.delta, "t1": t1, "t2": t2, "stages": st, "tiled": tt}
        res_rows.append(row)
        print(row, flush=True)
        del s
    dn, dres = dense_cfg
    s, w2c, Kt = scene(dn, dres, seed=1)
    cot = cotangents(dres, seed=1)
    dense = time_dense(s, w2c, Kt, dres, cot)
    dwarp = time_warp(s, w2c, Kt, dres, cot, 2, reps)
    print("dense", dense, dwarp, flush=True)
    gn, gres = gsplat_cfg
    s, w2c, Kt = scene(gn, gres)
    gs = time_gsplat_projection(s, w2c, Kt, gres, reps)
    print("gsplat", gs, flush=True)
    load1 = os.getloadavg()
    return res_rows, (dn, dres, dense, dwarp), (gn, gs), (load0, load1)


def markdown(rows, dense, gs, loads, tiny):
    L = [f"## Rasteriser (benchmarks/raster.py{' --tiny' if tiny else ''})", ""]
    L.append(f"Machine: {os.cpu_count()} CPUs, torch {torch.__version__} ({torch.get_num_threads()} intra-op threads), "
             f"warp {wp.__version__} CPU. Load average at start / end: "
             f"{loads[0][0]:.1f} / {loads[1][0]:.1f} (shared machine: wall times are inflated by other jobs; "
             "CPU seconds are the process CPU time; our times are the best of the repetitions).")
    L.append("")
    L.append("| N / image | fwd 2 thr (wall) | bwd 2 thr (wall) | fwd 1 thr (wall) | bwd 1 thr (wall) | fwd / bwd CPU s (1 thr) | "
             "2-thr speed-up fwd / bwd | peak RSS growth | pairs inside 3σ | evals/s (fwd, 2 thr) |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        t1, t2, st = r["t1"], r["t2"], r["stages"]
        L.append(f"| {r['n']:,} / {r['res']}² | {t2['fwd'] * 1e3:.0f} ms | {t2['bwd'] * 1e3:.0f} ms | {t1['fwd'] * 1e3:.0f} ms | "
                 f"{t1['bwd'] * 1e3:.0f} ms | {t1['fwd_cpu']:.2f} / {t1['bwd_cpu']:.2f} | {t1['fwd'] / t2['fwd']:.2f}× / "
                 f"{t1['bwd'] / t2['bwd']:.2f}× | {r['mem'] / 2**20:.0f} MiB | ≈ {st['pairs_inside'] / 1e6:.1f} M | "
                 f"{st['pairs_inside'] / t2['fwd'] / 1e6:.0f} M/s |")
    L.append("")
    L.append("Second core: the wall-clock ratio above is measured under the load shown. The CPU-time balance of "
             "the concurrent sections (projection, tile counting/emission, compositing; 2 threads) predicts for an "
             "idle 2-core machine: "
             + "; ".join(f"{r['n']:,} / {r['res']}² fwd {r['t2']['fwd_balance']:.2f}×, bwd {r['t2']['bwd_balance']:.2f}×"
                         for r in rows) + " (CPU time of the serial code plus, for each concurrent section, its slowest worker; an estimate "
             "from measured CPU seconds, not a wall-clock measurement).")
    L.append("")
    L.append("Stages (1 thread, CPU s) and binning:")
    L.append("")
    for r in rows:
        st = r["stages"]
        L.append(f"- {r['n']:,} / {r['res']}²: project {st['project_cpu'] * 1e3:.0f} ms, bin (depth sort, ellipse-culled "
                 f"tile lists, radix sort by tile, ranges) {st['bin_cpu'] * 1e3:.0f} ms; {st['visible']:,} visible; "
                 f"Gaussian-tile pairs listed {st['pairs_listed']:,} vs {st['pairs_box']:,.0f} with the 3σ box "
                 f"({st['pairs_listed'] / max(st['pairs_box'], 1):.0%}).")
    L.append("")
    L.append("Peers (same process, same scene; ours = 2 threads, best of the repetitions; tiled torch = lean "
             "rgb/alpha/depth per 64-px tile with autograd, no early stop):")
    L.append("")
    L.append("| N / image | tiled torch fwd | tiled torch bwd | ours fwd | ours bwd | ratio fwd | ratio bwd | note |")
    L.append("|---|---|---|---|---|---|---|---|")
    for r in rows:
        tt, t2 = r["tiled"], r["t2"]
        note = "all tiles" if tt["measured_fraction"] > 0.999 else f"{tt['measured_fraction']:.0%} of the tile work timed, extrapolated"
        L.append(f"| {r['n']:,} / {r['res']}² | {tt['fwd']:.2f} s | {tt['bwd']:.2f} s | {t2['fwd']:.3f} s | {t2['bwd']:.3f} s | "
                 f"**{tt['fwd'] / t2['fwd']:.0f}×** | **{tt['bwd'] / t2['bwd']:.0f}×** | 64-px tiles, autograd; {note} |")
    dn, dres, d, dw = dense
    L.append(f"| {dn:,} / {dres}² | dense: {d['fwd']:.2f} s | dense: {d['bwd']:.2f} s | {dw['fwd']:.3f} s | {dw['bwd']:.3f} s | "
             f"**{d['fwd'] / dw['fwd']:.0f}×** | **{d['bwd'] / dw['bwd']:.0f}×** | dense reference, every pair |")
    gn, g = gs
    if "error" in g:
        L.append(f"\ngsplat: {g['error']}")
    else:
        L.append(f"| {gn:,} projection | gsplat torch: {g['gsplat_fwd'] * 1e3:.0f} ms | {g['gsplat_bwd'] * 1e3:.0f} ms | "
                 f"{g['warp_fwd'] * 1e3:.1f} ms | {g['warp_bwd'] * 1e3:.1f} ms | {g['gsplat_fwd'] / g['warp_fwd']:.1f}× | "
                 f"{g['gsplat_bwd'] / g['warp_bwd']:.1f}× | `gsplat.cuda._torch_impl` (1.5.3, --no-deps) quat/scale→cov, "
                 "fully-fused projection, SH deg 3 vs our `project` kernel and its adjoint |")
        L.append("")
        L.append(f"gsplat's torch pixel rasteriser (`_rasterize_to_pixels`): {g['gsplat_raster']}.")
    L.append("")
    return "\n".join(L)


LEGACY_MARK = "<!-- raster.py --versus-legacy -->"


def useful_pairs(s, w2c, Kt, res):
    """Flat per-pair arrays (dx, dy, conic a/b/c, opacity) of every (Gaussian, pixel) pair with α >= 1/255,
    from today's projection: the pairs a rasteriser must evaluate (the 1/255 rule, issue 19)."""
    import numpy as np

    n = len(s["means"])
    proj = A._Projected(n)
    cam = A._camera_params(w2c, Kt, res, res, 3, 0.01)
    A._launch_project(A._project_inputs(*(s[k].contiguous() for k in ARGS)), cam, proj.warp_outputs())
    r = proj.radii.numpy()
    m, c, o = proj.mean2d.numpy().astype(np.float64), proj.conic.numpy().astype(np.float64), proj.opacity.numpy()
    parts = []
    for rad in np.unique(r[r > 0]):
        g = np.flatnonzero(r == rad)
        off = np.arange(-rad, rad + 1)
        ox, oy = (a.reshape(1, -1) for a in np.meshgrid(off, off))
        px = np.floor(m[g, :1]) + ox
        py = np.floor(m[g, 1:]) + oy
        dx, dy = px + 0.5 - m[g, :1], py + 0.5 - m[g, 1:]
        maha = c[g, :1] * dx * dx + 2 * c[g, 1:2] * dx * dy + c[g, 2:] * dy * dy
        keep = (o[g, None] * np.exp(-0.5 * maha) >= R.ALPHA_MIN) & (px >= 0) & (px < res) & (py >= 0) & (py < res)
        gi = np.broadcast_to(g[:, None], keep.shape)[keep]
        parts.append((dx[keep], dy[keep], gi))
    dx, dy, gi = (np.concatenate([p[i] for p in parts]).astype(np.float32) if i < 2 else
                  np.concatenate([p[i] for p in parts]) for i in range(3))
    cf = c.astype(np.float32)
    return {"dx": dx, "dy": dy, "a": cf[gi, 0], "b": cf[gi, 1], "c": cf[gi, 2], "o": o[gi]}


def time_numpy_limit(pairs, reps, threads=2):
    """Best wall and best process-CPU seconds to evaluate α = min(0.99, o·exp(-½ dᵀQd)) once per useful pair
    with numpy, the pairs split over ``threads`` threads (ufuncs release the GIL): the element-wise limit, no
    compositing at all. On a shared machine compare per CPU-second (both sides' CPU time), not loaded wall
    time against a best wall time."""
    import numpy as np

    n = len(pairs["dx"])
    cuts = [round(n * j / threads) for j in range(threads + 1)]
    chunks = [{k: v[a:b] for k, v in pairs.items()} for a, b in zip(cuts[:-1], cuts[1:])]

    def ev(p):
        dx, dy = p["dx"], p["dy"]
        maha = p["a"] * dx * dx + 2.0 * p["b"] * dx * dy + p["c"] * dy * dy
        np.minimum(p["o"] * np.exp(-0.5 * maha), 0.99)

    best, best_cpu = float("inf"), float("inf")
    for _ in range(reps):
        ts = [threading.Thread(target=ev, args=(p,)) for p in chunks[1:]]
        t0, c0 = time.perf_counter(), time.process_time()
        for t in ts:
            t.start()
        ev(chunks[0])
        for t in ts:
            t.join()
        best, best_cpu = min(best, time.perf_counter() - t0), min(best_cpu, time.process_time() - c0)
    return best, best_cpu


def versus_legacy(n, res, reps, out_path):
    """Today's rasteriser vs the pre-issue-19 one (benchmarks/support/legacy_raster.py), forward and backward,
    2 threads, interleaved in one process; useful pairs per second vs the numpy element-wise limit."""
    sys.path.insert(0, str(Path(__file__).resolve().parent / "support"))
    import legacy_raster

    old = legacy_raster.load()
    A.set_threads(2)
    old.set_threads(2)
    load0 = os.getloadavg()[0]
    s, w2c, Kt = scene(n, res)
    cot = cotangents(res)
    fns = {"legacy": old.rasterize, "today": A.rasterize}
    for f in fns.values():  # warm-up (kernel loads)
        backward(f(*(s[k].clone().requires_grad_(True) for k in ARGS), w2c, Kt, res, res), cot)
    times = {k: {"fwd": [], "bwd": [], "fwd_cpu": [], "bwd_cpu": []} for k in fns}
    for i in range(reps):
        for k in (("legacy", "today") if i % 2 == 0 else ("today", "legacy")):
            params = [s[a].clone().requires_grad_(True) for a in ARGS]
            t0, c0 = time.perf_counter(), time.process_time()
            out = fns[k](*params, w2c, Kt, res, res)
            t1, c1 = time.perf_counter(), time.process_time()
            backward(out, cot)
            t2, c2 = time.perf_counter(), time.process_time()
            for name, v in (("fwd", t1 - t0), ("bwd", t2 - t1), ("fwd_cpu", c1 - c0), ("bwd_cpu", c2 - c1)):
                times[k][name].append(v)
    pairs = useful_pairs(s, w2c, Kt, res)
    n_pairs = len(pairs["dx"])
    t_np, c_np = time_numpy_limit(pairs, reps)
    load1 = os.getloadavg()[0]
    med = {k: {m: statistics.median(v) * 1e3 for m, v in d.items()} for k, d in times.items()}
    mn = {k: {m: min(v) * 1e3 for m, v in d.items()} for k, d in times.items()}
    L = [f"### {n // 1000} k Gaussians at {res}², today vs before issue 19 (benchmarks/raster.py --versus-legacy)", "",
         f"DESIGN §9 scene (SH degree 3), random cotangents on rgb, alpha, depth; 2 compositing threads; {reps} "
         f"repetitions each, interleaved ABBA in one process; legacy = `nodes/render` at {legacy_raster.LEGACY_COMMIT}. "
         f"Load average {load0:.1f} → {load1:.1f} on {os.cpu_count()} cores: **the machine was shared**, so wall "
         "times are inflated; the ratios and CPU times come from the same moments.", "",
         "| path | fwd median / best (ms) | bwd median / best (ms) | bwd / fwd | fwd CPU (ms) | bwd CPU (ms) |",
         "|---|---|---|---|---|---|"]
    for k in fns:
        d, b = med[k], mn[k]
        L.append(f"| {k} | {d['fwd']:.0f} / {b['fwd']:.0f} | {d['bwd']:.0f} / {b['bwd']:.0f} | "
                 f"{d['bwd'] / d['fwd']:.2f} | {d['fwd_cpu']:.0f} | {d['bwd_cpu']:.0f} |")
    L.append(f"| **ratio legacy / today** | {med['legacy']['fwd'] / med['today']['fwd']:.2f}× | "
             f"{med['legacy']['bwd'] / med['today']['bwd']:.2f}× | | "
             f"{med['legacy']['fwd_cpu'] / med['today']['fwd_cpu']:.2f}× | "
             f"{med['legacy']['bwd_cpu'] / med['today']['bwd_cpu']:.2f}× |")
    rate = n_pairs / (med["today"]["fwd"] / 1e3)
    L += ["", f"Useful pairs (α >= 1/255, inside the image): {n_pairs / 1e6:.2f} M. Today's forward (median) "
          f"composites **{rate / 1e6:.0f} M useful pairs/s**; numpy evaluating α once per useful pair (no "
          f"compositing, 2 threads, best of {reps}) takes {t_np * 1e3:.0f} ms = {n_pairs / t_np / 1e6:.0f} M pairs/s, "
          f"so the whole forward runs at {rate / (n_pairs / t_np):.2f}× the element-wise limit in wall time. "
          f"Per CPU-second (the reading that load does not skew): today's forward (CPU median, projection, "
          f"binning and compositing included) {n_pairs / (med['today']['fwd_cpu'] / 1e3) / 1e6:.0f} M useful "
          f"pairs per CPU-s, numpy's α alone (best CPU of {reps}) {n_pairs / c_np / 1e6:.0f} M per CPU-s: "
          f"{(n_pairs / (med['today']['fwd_cpu'] / 1e3)) / (n_pairs / c_np):.2f}× the element-wise limit.",
          f"Targets: forward <= 70 ms -> {'met' if med['today']['fwd'] <= 70 else 'NOT met'} "
          f"({med['today']['fwd']:.0f} ms median, {mn['today']['fwd']:.0f} ms best); backward <= 1.5× forward -> "
          f"{'met' if med['today']['bwd'] <= 1.5 * med['today']['fwd'] else 'NOT met'} "
          f"({med['today']['bwd'] / med['today']['fwd']:.2f}×).", ""]
    text = "\n".join(L)
    print(text)
    old_text = out_path.read_text() if out_path.exists() else ""
    block = f"{LEGACY_MARK}\n{text}\n{LEGACY_MARK}"
    if old_text.count(LEGACY_MARK) >= 2:
        a = old_text.index(LEGACY_MARK)
        b = old_text.index(LEGACY_MARK, a + 1) + len(LEGACY_MARK)
        new = old_text[:a] + block + old_text[b:]
    else:
        new = old_text.rstrip("\n") + "\n\n" + block + "\n"
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(new)
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--versus-legacy", action="store_true", help="today vs the pre-issue-19 rasteriser (section only)")
    ap.add_argument("--tiny", action="store_true", help="seconds-long smoke run")
    ap.add_argument("--skip-1m", action="store_true", help="skip the 1 M / 1024² case")
    ap.add_argument("--torch-tiles", type=int, default=6, help="64-px tiles timed for the tiled torch peer (0 = all)")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--out", type=Path, default=RESULTS, help="Markdown file to write")
    a = ap.parse_args(argv)
    if a.versus_legacy:
        n, res = (3000, 128) if a.tiny else (100_000, 512)
        return versus_legacy(n, res, max(a.reps, 2) if a.tiny else max(a.reps, 5),
                             a.out if (a.out != RESULTS or not a.tiny) else Path("/dev/null"))
    if a.tiny:
        configs, dense_cfg, gs_cfg, tiles, reps = [(800, 64)], (200, 32), (2000, 64), 0, 1
    else:
        configs = [(100_000, 512)] + ([] if a.skip_1m else [(1_000_000, 1024)])
        dense_cfg, gs_cfg, tiles, reps = (2000, 128), (100_000, 512), a.torch_tiles, a.reps
    rows, dense, gs, loads = run(configs, dense_cfg, tiles, reps, gs_cfg)
    md = markdown(rows, dense, gs, loads, a.tiny)
    print(md)
    if not a.tiny or a.out != RESULTS:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(md + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
