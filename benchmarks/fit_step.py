"""One fit step (forward + loss + backward + Adam) of the Warp rasteriser, today against the pre-issue-19 code
path, in one process; with a profile of where the step goes. Writes benchmarks/results/fit_step.md.

    python benchmarks/fit_step.py           # gearbox, 30k Gaussians, 128², 2 compositing threads (issue 19)
    python benchmarks/fit_step.py --mesh-attraction  # the demo's step: 20k Gaussians on the demo's gearbox mesh,
                                                     # mesh_attraction 1.0; writes fit_step_attraction.md
    python benchmarks/fit_step.py --tiny    # seconds (CI smoke test); writes fit_step_tiny.md

The scene is ``benchmarks/fit.py``'s ``_step_scene``; the step is ``_runner`` here (as ``trainer._fit``: rasterise
with absgrad, the 3DGS loss, backward, Adam; torch 1 thread). Legacy = ``nodes/render`` at
``benchmarks/support/legacy_raster.LEGACY_COMMIT`` with the step's torch side of then (autograd L1 + D-SSIM,
``losses._photometric_autograd``, and torch's per-op Adam); today = the trainer's (``losses.photometric_loss``'s
closed-form gradient, fused Adam). "before" = today's code with this wave's three step changes switched off (the
loss's blurs as one whole-matrix GEMM per axis, ``losses.BLUR_BLOCK = 0``; the mesh-attraction query inside the
loss instead of prefetched beside the render, ``attraction.PREFETCH``; the wave-6 bounded BVH search per point
instead of tracked faces, ``attraction.TRACK``): it is the wave-6 step (the first two keep the bytes; the third has
the unbounded BVH's answers except at ties between equally near faces, 0.1-0.4 % of the demo's answers).
All paths run interleaved on the same Gaussians and views. Reported per path: median wall ms of
forward / backward / Adam, CPU ms of all threads per step, and the wall time the step would take on an idle
2-core machine, estimated from the measured CPU seconds: serial CPU plus, for each concurrent section, its
slowest worker (``threads.parallel_log``). The profile (1 thread, CPU ms per step) times every Warp launch
by kernel, the radix sorts, the loss and Adam; the rest is Python and torch glue.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE / "support"))

import fit as fit_bench  # noqa: E402  (benchmarks/fit.py: the step scene and runner)
import legacy_raster  # noqa: E402
import warp as wp  # noqa: E402

from splatbridge.nodes.fit import attraction, losses  # noqa: E402
from splatbridge.nodes.fit.attraction import MeshDistance  # noqa: E402
from splatbridge.nodes.fit.model import GROUPS, SplatModel  # noqa: E402
from splatbridge.nodes.render import autograd as A  # noqa: E402
from splatbridge.nodes.render import threads  # noqa: E402

FULL = dict(n=30000, views=8, size=128, reps=16, warm=3, profile_steps=8)
TINY = dict(n=2000, views=2, size=48, reps=2, warm=1, profile_steps=2)
ATTRACTION = dict(n=20000, views=8, size=128, reps=16, warm=3, profile_steps=8)  # the demo's N and weight
MESH_ATTRACTION = 1.0  # graphs/bridge.yaml's fitted: mesh_attraction 1.0
PATHS = ("legacy", "before", "today")
TARGET_MS = 40.0  # issue 19: fwd + bwd + Adam at 128², 30k Gaussians, 2 threads


def _today(*args, **kw):
    """Today's rasteriser as the trainer calls it in 3DGS mode without depth-normal consistency: the normal,
    median-depth and part-id outputs, which the loss does not read, are skipped (``extra_outputs=False``)."""
    return A.rasterize(*args, extra_outputs=False, **kw)


LRS = {"means": 1.6e-4, "log_scales": 5e-3, "quats": 1e-3, "logit_opacities": 0.05, "sh_dc": 2.5e-3,
       "sh_rest": 1.25e-4}
LOSS = {"legacy": losses._photometric_autograd, "before": losses.photometric_loss,
        "today": losses.photometric_loss}  # looked up per step (profile)
BLOCK = losses.BLUR_BLOCK


def _attraction_scene(P):
    """The demo's fit inputs at step scale: the gearbox tessellated as graphs/bridge.yaml does (default
    tolerance), n Poisson samples -> Gaussians, orbit views and Lambert targets; returns the mesh too."""
    mesh = fit_bench.tessellate_node(fit_bench.template(template="planetary_gearbox"))
    init = fit_bench.from_samples(fit_bench.poisson_disk(mesh, n=P["n"], seed=0), sh_degree=0)
    cams = fit_bench.orbit(mesh, n_views=P["views"], width=P["size"], height=P["size"])
    gt = fit_bench.render_mesh(mesh, cams, light="fixed", supersample=1)
    return init, cams, gt, mesh


def _demo_lrs(init, mesh) -> dict:
    """The learning rates the trainer starts the demo's fit with (``trainer._start`` on FitConfig's defaults, the
    means' scaled by the scene extent): Adam moves each mean ~lr a step, 0.01-0.08 mm early in the demo's fit,
    which is what the attraction query's tracked faces see (LRS moves means ~100x less)."""
    from splatbridge.nodes.fit.trainer import FitConfig, _scene_extent

    cfg = FitConfig()
    return {"means": cfg.lr_means * _scene_extent(init, mesh), "log_scales": cfg.lr_log_scales,
            "quats": cfg.lr_quats, "logit_opacities": cfg.lr_opacity, "sh_dc": cfg.lr_sh, "sh_rest": cfg.lr_sh / 20.0}


def _runner(init, cams, gt, rast, path: str, mesh=None):
    """A closure doing one fit step on its own SplatModel; returns (fwd, bwd, opt) wall seconds and the
    process CPU seconds of the step. ``path`` "legacy": torch's per-op Adam and the autograd loss; "before":
    today's code with whole-matrix blur GEMMs and no attraction prefetch; "today": the trainer's step. With
    ``mesh``: + MESH_ATTRACTION x the mean distance to it (its own MeshDistance per path), as the trainer."""
    lrs = _demo_lrs(init, mesh) if mesh is not None else LRS
    model = SplatModel(init, 0, lrs, True)
    attract = MeshDistance(mesh) if mesh is not None else None
    if path == "legacy":
        model.optimizer = torch.optim.Adam([{"params": [model.params[n]], "lr": lrs[n], "name": n} for n in GROUPS],
                                           lr=0.0, eps=1e-15)
    w2c = torch.tensor(cams.w2c, dtype=torch.float32)
    intr = torch.tensor(np.stack([cams.fx, cams.fy, cams.cx, cams.cy], 1), dtype=torch.float32)
    images = torch.from_numpy(np.ascontiguousarray(gt.rgb, np.float32))
    bg = torch.zeros(3)
    state = {"i": 0}

    def step():
        v = state["i"] % len(images)
        state["i"] += 1
        losses.BLUR_BLOCK = BLOCK if path == "today" else 0
        attraction.TRACK = path == "today"
        c0 = time.process_time()
        t0 = time.perf_counter()
        p = model.params
        if attract is not None and path == "today":
            attract.prefetch(p["means"])
        out = rast(p["means"], p["log_scales"], p["quats"], p["logit_opacities"], model.sh, w2c[v], intr[v],
                   cams.width, cams.height, sh_degree=0, background=bg, absgrad_accum=model.grad_accum)
        loss = LOSS[path](out["rgb"], images[v], 0.2)
        if attract is not None:
            loss = loss + MESH_ATTRACTION * attract.loss(p["means"])
        t1 = time.perf_counter()
        loss.backward()
        t2 = time.perf_counter()
        model.optimizer.step()
        model.optimizer.zero_grad(set_to_none=True)
        t3 = time.perf_counter()
        return t1 - t0, t2 - t1, t3 - t2, time.process_time() - c0

    return step


BACKGROUND_CPU: list[float] = []  # CPU seconds of prefetched attraction queries (their own thread)


def _count_background():
    """Record the thread CPU of every ``MeshDistance._closest`` run off the main thread (the prefetch)."""
    import threading

    closest = MeshDistance._closest

    def run(self, *a, **k):
        c = time.thread_time()
        try:
            return closest(self, *a, **k)
        finally:
            if threading.current_thread() is not threading.main_thread():
                BACKGROUND_CPU.append(time.thread_time() - c)

    MeshDistance._closest = run


def _timed_runner(step, log):
    """Wrap a step: also return the idle 2-core wall estimate from ``log`` (the module's parallel_log): serial
    CPU plus each concurrent section's slowest worker; a prefetched attraction query (its own thread) is
    taken as hidden in idle core time, so that estimate is bounded below by half the step's CPU."""
    def run():
        if log is not None:
            log.clear()
        BACKGROUND_CPU.clear()
        fwd, bwd, opt, cpu = step()
        idle = float("nan")
        if log is not None:
            par_sum = sum(p[0] for p in log)
            par_max = sum(p[1] for p in log)
            bg = sum(BACKGROUND_CPU)
            idle = max(max(cpu - bg - par_sum, 0.0) + par_max, cpu / 2 if bg else 0.0)
        return fwd, bwd, opt, cpu, idle
    return run


def _timeline(step, n_steps: int, path: str) -> dict[str, tuple[float, float]]:
    """Where the wall time of a step goes on the benchmark's thread count: (wall ms, CPU ms of all threads)
    per phase, medians over ``n_steps``; "other" is the step's remainder (autograd, Python glue, allocation)."""
    import threading

    rec = collections.defaultdict(float)
    phases = [(A, "_launch_project", "forward: project"),
              (A, "_bin", "forward: binning (depth sort, emit tiles, tile sort, ranges)"),
              (A, "_run_dynamic", "forward: composite"),
              (A, "_run_static", "backward: composite_backward"),
              (A, "_project_backward", "backward: project_backward"),
              (torch.optim.Adam, "step", "Adam"),
              (MeshDistance, "loss", "mesh attraction: loss (waits for its query)")]
    saved = [(obj, name, getattr(obj, name)) for obj, name, _ in phases]

    def timed(label, fn):
        def run(*a, **k):
            if threading.current_thread() is not threading.main_thread():
                return fn(*a, **k)
            t, c = time.perf_counter(), time.process_time()
            try:
                return fn(*a, **k)
            finally:
                rec[label + " wall"] += time.perf_counter() - t
                rec[label + " cpu"] += time.process_time() - c
        return run

    for (obj, name, label), (_, _, fn) in zip(phases, saved):
        setattr(obj, name, timed(label, fn))
    loss_fn = LOSS[path]
    LOSS[path] = timed("photometric loss (L1 + D-SSIM, value and gradient)", loss_fn)
    rows = collections.defaultdict(list)
    try:
        for _ in range(n_steps):
            rec.clear()
            t = time.perf_counter()
            fwd, bwd, opt, cpu = step()
            wall = time.perf_counter() - t
            rec["other wall"] = wall - sum(v for k, v in rec.items() if k.endswith(" wall"))
            rec["other cpu"] = cpu - sum(v for k, v in rec.items() if k.endswith(" cpu"))
            rec["**step** wall"], rec["**step** cpu"] = wall, cpu
            for k, v in rec.items():
                rows[k].append(v)
    finally:
        for obj, name, fn in saved:
            setattr(obj, name, fn)
        LOSS[path] = loss_fn
    labels = [k[:-5] for k in rows if k.endswith(" wall")]
    order = [lab for _, _, lab in phases[:3]] + ["photometric loss (L1 + D-SSIM, value and gradient)"] + [
        lab for _, _, lab in phases[6:]] + [lab for _, _, lab in phases[3:6]] + ["other", "**step**"]
    return {lab: (float(np.median(rows[lab + " wall"])) * 1e3, float(np.median(rows[lab + " cpu"])) * 1e3)
            for lab in order if lab in labels}


def _profile(step, n_steps: int) -> dict[str, float]:
    """CPU ms per step by Warp kernel, radix sort, loss and Adam (1 thread: every launch on this thread)."""
    acc = collections.defaultdict(float)
    launch, sort = wp.launch, wp.utils.radix_sort_pairs
    loss_fn, adam = LOSS["today"], torch.optim.Adam.step

    def timed(name, fn):
        def run(*a, **k):
            t = time.thread_time()
            try:
                return fn(*a, **k)
            finally:
                acc[name] += time.thread_time() - t
        return run

    def w_launch(kernel, *a, **k):
        if kernel.key.endswith(("closest_points", "tracked_closest")):  # the attraction's, timed as a whole below
            return launch(kernel, *a, **k)
        return timed(kernel.key + (" (adjoint)" if k.get("adjoint") else ""), launch)(kernel, *a, **k)

    def w_replay(cmd, *a, **k):  # a recorded launch (render.launches.Chunked) replayed per chunk
        return timed(cmd.kernel.key + (" (adjoint)" if cmd.adjoint else ""), replay)(cmd, *a, **k)

    replay = wp.Launch.launch
    total = 0.0
    fn_cls = A._RasterizeFn
    r_fwd, r_bwd = fn_cls.forward, fn_cls.backward
    wp.launch, wp.utils.radix_sort_pairs = w_launch, timed("radix sort (depth + tile)", sort)
    wp.Launch.launch = w_replay
    LOSS["today"] = timed("loss forward + its closed-form gradient (L1 + D-SSIM, torch)", loss_fn)
    torch.optim.Adam.step = timed("Adam (torch)", adam)
    fn_cls.forward = staticmethod(timed("rasteriser forward, all", r_fwd))
    fn_cls.backward = staticmethod(timed("rasteriser backward, all", r_bwd))
    closest = MeshDistance._closest
    label = "mesh attraction: closest-point query (tracked faces, Warp BVH where they lapse)"
    MeshDistance._closest = timed(label, closest)
    try:
        for _ in range(n_steps):
            total += step()[3]
    finally:
        wp.launch, wp.utils.radix_sort_pairs = launch, sort
        wp.Launch.launch = replay
        LOSS["today"], torch.optim.Adam.step = loss_fn, adam
        fn_cls.forward, fn_cls.backward = staticmethod(r_fwd), staticmethod(r_bwd)
        MeshDistance._closest = closest
    ms = {k: v / n_steps * 1e3 for k, v in acc.items()}
    r_all = ms.pop("rasteriser forward, all") + ms.pop("rasteriser backward, all")
    trainer = [k for k in ms if "torch" in k or k.startswith("mesh attraction")]
    kernels = {k: v for k, v in sorted(ms.items(), key=lambda kv: -kv[1]) if k not in trainer}
    out = {f"rasteriser: {k}": v for k, v in kernels.items()}
    out["rasteriser: Python glue, allocation, torch<->Warp views"] = r_all - sum(kernels.values())
    out["**rasteriser total**"] = r_all
    out.update({k: ms[k] for k in trainer})
    out["loss backward, autograd engine, step bookkeeping (rest)"] = total / n_steps * 1e3 - r_all - sum(
        ms[k] for k in trainer)
    out["**total CPU per step**"] = total / n_steps * 1e3
    return out


def _torch_side(init, gt, reps: int) -> dict[str, tuple[float, float]]:
    """(legacy, today) CPU ms of the step's torch side alone, interleaved in this process: loss forward +
    backward on a target image of the scene (the prediction: a blurred, shifted copy), and one Adam step
    over the scene's parameters with random gradients."""
    img = torch.from_numpy(np.ascontiguousarray(gt.rgb[0], np.float32))
    pred0 = (0.8 * torch.roll(img, (1, 2), (0, 1)) + 0.1).contiguous()
    models = {k: SplatModel(init, 0, LRS, True) for k in ("legacy", "today")}
    m = models["legacy"]
    m.optimizer = torch.optim.Adam([{"params": [m.params[n]], "lr": LRS[n], "name": n} for n in GROUPS], lr=0.0,
                                   eps=1e-15)
    gen = torch.Generator().manual_seed(0)
    for m in models.values():
        for p in m.params.values():
            p.grad = torch.randn(p.shape, generator=gen)

    losses.BLUR_BLOCK = BLOCK

    def loss_once(k):
        p = pred0.clone().requires_grad_(True)
        LOSS[k](p, img, 0.2).backward()

    lk, ak = f"loss fwd + bwd ({img.shape[0]}²)", f"Adam step ({len(init)} Gaussians)"
    out = {lk: {}, ak: {}}
    for k in ("legacy", "today"):
        loss_once(k)
        models[k].optimizer.step()
    t = {key: {k: [] for k in models} for key in out}
    for i in range(reps):
        for k in (("legacy", "today") if i % 2 == 0 else ("today", "legacy")):
            c = time.process_time()
            loss_once(k)
            t[lk][k].append(time.process_time() - c)
            c = time.process_time()
            models[k].optimizer.step()
            t[ak][k].append(time.process_time() - c)
    return {key: (float(np.median(v["legacy"])) * 1e3, float(np.median(v["today"])) * 1e3) for key, v in t.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tiny", action="store_true", help="seconds-long smoke run")
    ap.add_argument("--mesh-attraction", action="store_true",
                    help="the demo's step: 20k Gaussians, + mesh_attraction 1.0 to the demo's gearbox mesh")
    ap.add_argument("--threads", type=int, default=2, help="compositing threads")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    P = TINY if args.tiny else ATTRACTION if args.mesh_attraction else FULL
    name = "fit_step" + ("_attraction" if args.mesh_attraction else "") + ("_tiny" if args.tiny else "")
    out_path = args.out or HERE / "results" / (name + ".md")
    torch.set_num_threads(1)  # as inside the fit
    old = legacy_raster.load()
    A.set_threads(args.threads)
    old.set_threads(args.threads)
    _count_background()
    load0 = os.getloadavg()[0]
    if args.mesh_attraction:
        init, cams, gt, mesh = _attraction_scene(dict(P))
    else:
        (init, cams, gt), mesh = fit_bench._step_scene(dict(P)), None
    logs = {"legacy": getattr(old, "parallel_log", None), "before": threads.parallel_log, "today": threads.parallel_log}
    rasts = {"legacy": old.rasterize, "before": _today, "today": _today}
    runs = {k: _timed_runner(_runner(init, cams, gt, rasts[k], k, mesh), logs[k]) for k in PATHS}
    for _ in range(P["warm"]):
        for f in runs.values():
            f()
    res = {k: [] for k in runs}
    c0 = time.process_time()
    for i in range(P["reps"]):
        for k in (PATHS if i % 2 == 0 else PATHS[::-1]):
            res[k].append(runs[k]())
    load1 = os.getloadavg()[0]
    med = {k: np.median(np.asarray(v), 0) * 1e3 for k, v in res.items()}  # fwd, bwd, opt, cpu, idle (ms)
    tot = {k: float(np.median(np.asarray(v)[:, :3].sum(1))) * 1e3 for k, v in res.items()}
    low = {k: float(np.min(np.asarray(v)[:, :3].sum(1))) * 1e3 for k, v in res.items()}  # least disturbed wall
    best = {k: float(np.min(np.asarray(v)[:, 3])) * 1e3 for k, v in res.items()}  # least disturbed step, CPU ms

    line = _timeline(_runner(init, cams, gt, _today, "today", mesh), max(P["profile_steps"], 4), "today")
    A.set_threads(1)
    prof = _profile(_runner(init, cams, gt, _today, "today", mesh), P["profile_steps"])
    side = _torch_side(init, gt, 4 * P["reps"])
    A.set_threads(args.threads)

    scene = (f"the demo's gearbox mesh (`cad.tessellate` default tolerance), {len(init)} Gaussians, + "
             f"{MESH_ATTRACTION} × the mean distance of the means to it (`fit.attraction`, as graphs/bridge.yaml's "
             "`fitted`; legacy and before: the wave-6 bounded BVH search per point, queried inside the loss; today: "
             "tracked faces, the nearest and the runner-up (`attraction.TRACK`, `SECOND`), prefetched); Adam at the "
             "trainer's learning rates (means 5e-4 of the scene extent, as the demo's fit starts: means move "
             "0.01-0.08 mm a step, the attraction query's hardest phase)" if mesh is not None
             else f"{len(init)} Gaussians (seed initialisation)")
    L = [f"## One fit step (benchmarks/fit_step.py{' --tiny' if args.tiny else ''}"
         f"{' --mesh-attraction' if args.mesh_attraction else ''})", "",
         f"Gearbox (`planetary_gearbox`), {scene}, {P['size']}², {P['views']} "
         f"orbit views, SH degree 0, the trainer's 3DGS loss (0.8 L1 + 0.2 D-SSIM), absgrad on, Adam; "
         f"{args.threads} compositing threads, torch 1 intra-op thread (as in the fit). Paths: **legacy** = "
         f"`nodes/render` at {legacy_raster.LEGACY_COMMIT} (benchmarks/support/legacy_raster.py) with the autograd "
         "loss and torch's per-op Adam; **before** = today's code with this wave's step changes off (photometric "
         "loss's blurs as one whole-matrix GEMM per axis; attraction query inside the loss, a bounded BVH search "
         "per point), i.e. the wave-6 step; **today** = blocked band GEMMs (`losses.BLUR_BLOCK`) and the attraction "
         "query prefetched beside the render, answered from tracked faces (`attraction.TRACK`). "
         f"{P['reps']} steps per path, interleaved (ABC CBA ...) after {P['warm']} warm-up steps. Load average "
         f"{load0:.1f} → {load1:.1f} on {os.cpu_count()} cores: other engineers "
         "share the machine, so wall times are inflated; compare paths within this table (same process, "
         "interleaved), the CPU times and the idle estimate.", "",
         "| path | fwd wall (ms) | bwd wall (ms) | Adam wall (ms) | fwd+bwd+Adam wall, median (ms) | least "
         "disturbed wall (ms) | CPU per step, all threads (ms) | best CPU per step (ms) | idle 2-core estimate (ms) |",
         "|---|---|---|---|---|---|---|---|---|"]
    for k in runs:
        f, b, o, c, e = med[k]
        L.append(f"| {k} | {f:.1f} | {b:.1f} | {o:.1f} | {tot[k]:.1f} | {low[k]:.1f} | {c:.1f} | {best[k]:.1f} | "
                 f"{'-' if np.isnan(e) else f'{e:.1f}'} |")
    for base in ("legacy", "before"):
        re = med[base][4] / med["today"][4] if not np.isnan(med[base][4]) else float("nan")
        L.append(f"| **ratio {base} / today** | {med[base][0] / med['today'][0]:.2f}× | "
                 f"{med[base][1] / med['today'][1]:.2f}× | {med[base][2] / med['today'][2]:.2f}× | "
                 f"**{tot[base] / tot['today']:.2f}×** | {low[base] / low['today']:.2f}× | "
                 f"**{med[base][3] / med['today'][3]:.2f}×** | {best[base] / best['today']:.2f}× | "
                 f"{'-' if np.isnan(re) else f'{re:.2f}×'} |")
    L += ["", "CPU per step: median over the steps; best: the least disturbed step (the minimum). Idle 2-core "
          "estimate: serial CPU plus each concurrent section's slowest worker (`threads.parallel_log`); a "
          "prefetched attraction query, on its own thread, is counted as hidden in idle core time, with half the "
          f"step's CPU as the floor. {'(Tiny scene, not the demo.) ' if args.tiny else ''}", ""]
    L += [f"Where the wall time of today's step goes ({args.threads} threads, median of "
          f"{max(P['profile_steps'], 4)} steps; CPU of all threads during each phase, so a phase with CPU ≈ wall "
          "left one core idle, and the prefetched attraction query's CPU lands in whichever phases it overlapped):",
          "", "| phase | wall ms | CPU ms |", "|---|---|---|"]
    L += [f"| {k} | {w:.2f} | {c:.2f} |" for k, (w, c) in line.items()]
    L += ["", "The torch side alone (CPU ms, 1 thread, median of interleaved calls in this process; legacy: autograd "
          "through the conv2d blurs and torch's per-op Adam; today: `losses.photometric_loss`'s closed-form "
          "gradient with banded-matrix blurs and the fused Adam):", "", "| part | legacy | today | ratio |",
          "|---|---|---|---|"]
    L += [f"| {k} | {a:.2f} | {b:.2f} | {a / b:.2f}× |" for k, (a, b) in side.items()]
    L += ["", "Where a step goes (today, 1 thread, CPU ms per step, "
          f"mean of {P['profile_steps']} steps):", "", "| part | CPU ms |", "|---|---|"]
    L += [f"| {k} | {v:.2f} |" for k, v in prof.items()]
    idle = med["today"][4]
    if mesh is not None:
        L += ["", "The issue's <= 40 ms target is for the 30k step without attraction (`fit_step.md`); this is the "
              f"demo's step. Today: median wall {tot['today']:.1f} ms under the load above, least disturbed "
              f"{low['today']:.1f} ms, idle 2-core estimate {idle:.1f} ms (the prefetched query taken as hidden: a "
              f"lower bound); 1000 steps at that estimate: {idle:.1f} s, at half the CPU per step "
              f"{med['today'][3] / 2:.1f} s (the demo's fit adds density control, evaluations and I/O).", ""]
    else:
        L += ["", f"Target fwd+bwd+Adam <= {TARGET_MS:.0f} ms on 2 threads (issue 19, the 30k step): today's "
              f"median wall {tot['today']:.1f} ms under the load above, least disturbed {low['today']:.1f} ms; idle "
              f"2-core estimate {idle:.1f} ms ({'met' if idle <= TARGET_MS else 'not met'}). Ratio against legacy "
              f"(target 3×): {tot['legacy'] / tot['today']:.2f}× wall, {med['legacy'][3] / med['today'][3]:.2f}× "
              f"CPU. 1000 steps at the idle estimate: {idle:.1f} s (the demo's fit adds density control, evaluations "
              "and I/O).", ""]
    text = "\n".join(L)
    print(text)
    out_path.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
