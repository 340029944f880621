"""Benchmark of ``splatbridge.gsplat.rasterization`` (gsplat 1.5's API on the CPU) against the tiled
pure-torch peer, in one process.

    python benchmarks/gsplat_cpu.py          # 10 k / 256² and 100 k / 512², DESIGN §9 scene
    python benchmarks/gsplat_cpu.py --tiny   # seconds; CI smoke test

Scene and peer are benchmarks/raster.py's (N Gaussians, camera z in [2, 6], 60° fov, SH degree 3; tiled
torch = 64-px tiles with autograd, timed on a sample of tiles and extrapolated by per-tile work). Ours renders
gsplat's "RGB+ED" (rgb, alpha, expected depth: what the peer computes) with SH degree 3, ``packed=False``;
backward from random cotangents of all of them. Also timed: splatbridge's own ``render.gaussians`` entry point
(``rasterize``) on the same scene, so the cost of the gsplat layer (torch projection and SH) shows, and a
4-camera batched call. Threads: ours with 1 torch thread (the recommendation of docs/gsplat_on_cpu.md) and 2
Warp compositing threads; the peer with 2 torch threads. Writes benchmarks/results/gsplat_cpu.md and the
section between the gsplat-cpu markers of benchmarks/results/raster.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import raster as RB  # noqa: E402  (the same scene and tiled-torch peer as benchmarks/raster.py)

from splatbridge.gsplat import autograd as GA  # noqa: E402
from splatbridge.gsplat import rasterization  # noqa: E402
from splatbridge.nodes.render import autograd as A  # noqa: E402

RESULTS = HERE / "results" / "gsplat_cpu.md"
RASTER_MD = HERE / "results" / "raster.md"
BEGIN, END = "<!-- gsplat-cpu:begin (benchmarks/gsplat_cpu.py) -->", "<!-- gsplat-cpu:end -->"


def gsplat_args(s, w2c, Kt, n_cameras=1):
    """The raster.py scene in gsplat's parametrisation (activated scales/opacities, SH coefficients, 3×3 K)."""
    fx, fy, cx, cy = Kt.tolist()
    K = torch.tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    viewmats = w2c[None].repeat(n_cameras, 1, 1)
    for c in range(1, n_cameras):  # small sideways shifts: the same Gaussians, different pixels
        viewmats[c, 0, 3] = 0.05 * c
    return {"means": s["means"], "quats": s["quats"], "scales": s["log_scales"].exp(),
            "opacities": torch.sigmoid(s["logit_opacities"]), "colors": s["sh"], "viewmats": viewmats,
            "Ks": K[None].repeat(n_cameras, 1, 1), "sh_degree": 3}


def time_ours(g, res, cot, reps):
    """min wall seconds of forward and backward of rasterization(RGB+ED)."""
    fw, bw = [], []
    v = torch.cat([cot[0], cot[2][..., None]], -1)
    for _ in range(reps):
        leaves = {k: (t.clone().requires_grad_(True) if k in ("means", "quats", "scales", "opacities", "colors")
                      else t) for k, t in g.items()}
        t0 = time.perf_counter()
        rc, ra, meta = rasterization(**leaves, width=res, height=res, packed=False, render_mode="RGB+ED")
        t1 = time.perf_counter()
        ((rc * v).sum() + (ra[..., 0] * cot[1]).sum()).backward()
        t2 = time.perf_counter()
        fw.append(t1 - t0)
        bw.append(t2 - t1)
    return {"fwd": min(fw), "bwd": min(bw)}


def time_native(s, w2c, Kt, res, cot, reps):
    fw, bw = [], []
    for _ in range(reps):
        params = [s[k].clone().requires_grad_(True) for k in RB.ARGS]
        t0 = time.perf_counter()
        out = A.rasterize(*params, w2c, Kt, res, res)
        t1 = time.perf_counter()
        RB.backward(out, cot)
        t2 = time.perf_counter()
        fw.append(t1 - t0)
        bw.append(t2 - t1)
    return {"fwd": min(fw), "bwd": min(bw)}


def time_fit_step(n, res, steps):
    """Median seconds of one training step (rasterization, L1 loss, backward, Adam over 5 tensors; 1 camera)."""
    s, w2c, Kt = RB.scene(n, res, seed=2)
    g = gsplat_args(s, w2c, Kt)
    params = {"means": g["means"], "quats": g["quats"], "scales": s["log_scales"], "opacities": s["logit_opacities"],
              "colors": g["colors"]}
    params = {k: torch.nn.Parameter(v.clone()) for k, v in params.items()}
    opt = torch.optim.Adam(params.values(), lr=1e-3)
    target = torch.rand(1, res, res, 3, generator=torch.Generator().manual_seed(0))
    times = []
    for _ in range(steps + 2):
        t0 = time.perf_counter()
        rc, _, _ = rasterization(params["means"], params["quats"], params["scales"].exp(),
                                 torch.sigmoid(params["opacities"]), params["colors"], g["viewmats"], g["Ks"], res,
                                 res, sh_degree=3, packed=False)
        (rc - target).abs().mean().backward()
        opt.step()
        opt.zero_grad(set_to_none=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times[2:])


def run(configs, sample_tiles, reps, batch_cfg, fit_cfg):
    rows = []
    load0 = os.getloadavg()
    for n, res, tiles in configs:
        s, w2c, Kt = RB.scene(n, res)
        cot = RB.cotangents(res)
        g = gsplat_args(s, w2c, Kt)
        torch.set_num_threads(1)
        GA.set_threads(2)
        A.set_threads(2)
        time_ours(g, res, cot, 1)  # warm-up: kernel load
        time_native(s, w2c, Kt, res, cot, 1)
        ours = time_ours(g, res, cot, reps)
        native = time_native(s, w2c, Kt, res, cot, reps)
        torch.set_num_threads(2)
        peer = RB.time_tiled_torch(s, w2c, Kt, res, cot, tiles if sample_tiles is None else sample_tiles)
        torch.set_num_threads(1)
        row = {"n": n, "res": res, "ours": ours, "native": native, "peer": peer}
        print(row, flush=True)
        rows.append(row)
    n, res, C = batch_cfg
    s, w2c, Kt = RB.scene(n, res)
    cot = RB.cotangents(res)
    cot_c = tuple(c[None].repeat(C, *([1] * c.dim())) for c in cot)
    one = time_ours(gsplat_args(s, w2c, Kt, 1), res, cot, reps)
    many = time_ours(gsplat_args(s, w2c, Kt, C), res, cot_c, reps)
    batch = {"n": n, "res": res, "C": C, "one": one, "many": many}
    print(batch, flush=True)
    fn, fres, fsteps = fit_cfg
    batch["fit"] = (fn, fres, time_fit_step(fn, fres, fsteps))
    print("fit step", batch["fit"], flush=True)
    return rows, batch, (load0, os.getloadavg())


def markdown(rows, batch, loads, tiny):
    L = [f"## gsplat's API on the CPU (benchmarks/gsplat_cpu.py{' --tiny' if tiny else ''})", ""]
    L.append(f"`splatbridge.gsplat.rasterization` (gsplat 1.5 signature; SH degree 3, "
             "render_mode RGB+ED, packed=False, 1 camera) vs the tiled pure-torch peer of benchmarks/raster.py "
             "(64-px tiles, autograd), same scene, same process. Machine: "
             f"{os.cpu_count()} CPUs, torch {torch.__version__}; ours: 1 torch thread + 2 Warp threads; peer: 2 "
             f"torch threads. Load average at start / end: {loads[0][0]:.1f} / {loads[1][0]:.1f} (shared machine: "
             "wall times are inflated by other jobs; ours = best of the repetitions).")
    L += ["", "| N / image | tiled torch fwd | tiled torch bwd | ours fwd | ours bwd | ratio fwd | ratio bwd | "
          "splatbridge `rasterize` fwd / bwd | note |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        o, p, nat = r["ours"], r["peer"], r["native"]
        frac = p["measured_fraction"]
        L.append(f"| {r['n']:,} / {r['res']}² | {p['fwd']:.2f} s | {p['bwd']:.2f} s | {o['fwd'] * 1e3:.0f} ms | "
                 f"{o['bwd'] * 1e3:.0f} ms | **{p['fwd'] / o['fwd']:.0f}×** | **{p['bwd'] / o['bwd']:.0f}×** | "
                 f"{nat['fwd'] * 1e3:.0f} / {nat['bwd'] * 1e3:.0f} ms | "
                 f"peer timed on {100 * frac:.0f}% of its tile work, extrapolated |")
    b = batch
    L += ["", f"Batched cameras: {b['C']} cameras in one call at {b['n']:,} / {b['res']}²: fwd "
          f"{b['many']['fwd'] * 1e3:.0f} ms, bwd {b['many']['bwd'] * 1e3:.0f} ms vs one camera "
          f"{b['one']['fwd'] * 1e3:.0f} / {b['one']['bwd'] * 1e3:.0f} ms "
          f"({b['many']['fwd'] / (b['C'] * b['one']['fwd']):.2f}× / "
          f"{b['many']['bwd'] / (b['C'] * b['one']['bwd']):.2f}× of {b['C']} separate calls)."]
    fn, fres, ft = b["fit"]
    L += ["", f"Training step (rasterization + L1 loss + backward + Adam, SH degree 3, 1 camera) at {fn:,} Gaussians / "
          f"{fres}²: {ft * 1e3:.0f} ms (median)."]
    return "\n".join(L)


def write_raster_section(md: str) -> None:
    """Replace (or append) the marked section of results/raster.md, leaving the rest as raster.py wrote it."""
    text = RASTER_MD.read_text() if RASTER_MD.exists() else ""
    block = f"{BEGIN}\n{md.replace('## ', '### ', 1)}\n{END}"
    if BEGIN in text and END in text:
        text = text[:text.index(BEGIN)] + block + text[text.index(END) + len(END):]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    RASTER_MD.write_text(text)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tiny", action="store_true", help="seconds-long smoke run")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--torch-tiles", type=int, default=None, help="64-px tiles timed for the peer (0 = all)")
    a = ap.parse_args(argv)
    if a.tiny:
        configs, batch, fit, reps = [(800, 64, 0)], (800, 64, 2), (800, 32, 2), 1
    else:
        configs, batch, fit, reps = [(10_000, 256, 0), (100_000, 512, 6)], (30_000, 256, 4), (30_000, 128, 20), a.reps
    rows, b, loads = run(configs, a.torch_tiles, reps, batch, fit)
    md = markdown(rows, b, loads, a.tiny)
    print(md)
    if not a.tiny:
        RESULTS.write_text(md + "\n")
        write_raster_section(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
