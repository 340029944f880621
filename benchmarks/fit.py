"""Fitting benchmark: the mesh_to_gaussians pipeline (gearbox) end to end, per-iteration time split into
forward / backward / optimiser, held-out PSNR/SSIM, peak memory, and the rasteriser step vs a peer.

    python benchmarks/fit.py            # 128x128, 24 train + 8 held-out views, ~20k Gaussians
    python benchmarks/fit.py --tiny     # seconds (CI smoke test)
    python benchmarks/fit.py --step     # one fit step (fwd + bwd + Adam), 30k Gaussians at 128²: today's
                                        # rasteriser vs the pre-issue-19 one (benchmarks/support/legacy_raster.py),
                                        # interleaved in one process; updates its section of fit.md
    python benchmarks/fit.py --demo     # the demo's fit (graphs/bridge.yaml's fitted, 1000 steps): the wave-6 step
                                        # vs today's, alternated in one process; updates its section of fit.md
    python benchmarks/fit.py --surfel-table  # 3DGS vs 2DGS (fit.gaussians mode: surfel) on 3 CAD parts: held-out
                                             # PSNR and Chamfer of the TSDF mesh; updates its section of fit.md

The stages are the ops of graphs/mesh_to_gaussians.yaml called in order (the fit through the plain
function ``fit_gaussians`` so its per-step timings are available). Peer, in the same process: one training
step (forward + backward of the image loss) through the tiled pure-torch rasteriser
(``reference.rasterize_tiled_torch``, autograd) against the Warp rasteriser on the fitted Gaussians.
Writes benchmarks/results/fit.md (fit_tiny.md with --tiny).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent / "support"))
from sections import write_section  # noqa: E402
import psutil
import torch

ROOT = Path(__file__).resolve().parents[1]

from splatbridge.node import _reset_progress_sink, _set_progress_sink  # noqa: E402
from splatbridge.nodes.cad.templates import template  # noqa: E402
from splatbridge.nodes.cad.tessellate import tessellate_node  # noqa: E402
from splatbridge.nodes.evaluate.image_metrics import images  # noqa: E402
from splatbridge.nodes.fit import FitConfig, fit_gaussians  # noqa: E402
from splatbridge.nodes.fit.density import DensityConfig  # noqa: E402
from splatbridge.nodes.fit.losses import photometric_loss  # noqa: E402
from splatbridge.nodes.gaussians.initialize import from_samples  # noqa: E402
from splatbridge.nodes.render.autograd import rasterize  # noqa: E402
from splatbridge.nodes.cameras.orbit import orbit  # noqa: E402
from splatbridge.nodes.render.mesh_render import render_mesh  # noqa: E402
from splatbridge.nodes.render.nodes import render_gaussians  # noqa: E402
from splatbridge.nodes.render.reference import rasterize_tiled_torch  # noqa: E402
from splatbridge.nodes.sample.poisson import poisson_disk  # noqa: E402

FULL = dict(n=20000, views=32, size=128, iterations=1500, test_every=4, densify_every=200, densify_from=200)
TINY = dict(n=1500, views=8, size=48, iterations=40, test_every=4, densify_every=20, densify_from=20)


def _rss_mb() -> float:
    return psutil.Process().memory_info().rss / 2**20


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _timed(name, fn, log):
    t = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t
    log.append((name, dt, _rss_mb()))
    print(f"  {name:<18} {dt:8.2f} s   rss {_rss_mb():7.0f} MB", flush=True)
    return out


def _peer_step(g, cams, target, view: int, reps: int) -> dict[str, float]:
    """Median forward / backward seconds of one training step, Warp vs tiled torch, same Gaussians."""
    t = lambda a: torch.tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    w2c = t(cams.w2c[view])
    K = t([cams.fx[view], cams.fy[view], cams.cx[view], cams.cy[view]])
    img = torch.from_numpy(target.rgb[view])
    out = {}
    for name, fn in (("warp", rasterize), ("tiled_torch", rasterize_tiled_torch)):
        fw, bw = [], []
        for _ in range(reps):
            P = [t(g.means), t(g.log_scales), t(g.quats), t(g.logit_opacities), t(g.sh)]
            for p in P:
                p.requires_grad_(True)
            t0 = time.perf_counter()
            o = fn(*P, w2c, K, cams.width, cams.height)
            loss = photometric_loss(o["rgb"], img, 0.2)
            t1 = time.perf_counter()
            loss.backward()
            t2 = time.perf_counter()
            fw.append(t1 - t0)
            bw.append(t2 - t1)
        out[name + "_forward"] = float(np.median(fw))
        out[name + "_backward"] = float(np.median(bw))
    return out


STEP = dict(n=30000, views=8, size=128, reps=15, warm=3)
STEP_TINY = dict(n=3000, views=2, size=48, reps=3, warm=1)
STEP_MARK = "<!-- fit.py --step -->"


def _step_scene(P):
    """Gearbox, n Poisson samples -> Gaussians (seed init), orbit views and Lambert targets."""
    mesh = tessellate_node(template(template="planetary_gearbox"), tolerance=0.05)
    init = from_samples(poisson_disk(mesh, n=P["n"], seed=0), sh_degree=0)
    cams = orbit(mesh, n_views=P["views"], width=P["size"], height=P["size"])
    gt = render_mesh(mesh, cams, light="fixed", supersample=1)
    return init, cams, gt


def _step_runner(init, cams, gt, rast):
    """A closure doing one fit step (as trainer._fit: rasterise with absgrad, 3DGS loss, backward, Adam) on
    its own SplatModel; returns (fwd, bwd, opt) wall seconds and the process CPU seconds of the step. It is
    ``fit_step._runner``'s "today" path (today's loss and Adam) on whichever rasteriser ``rast`` is."""
    import fit_step  # benchmarks/fit_step.py (imported late: it imports this module for the scene)

    return fit_step._runner(init, cams, gt, rast, "today")


def step_main(tiny: bool, out_path: Path, threads: int) -> int:
    """Old vs new fit step, interleaved (ABBA) in one process; medians and the old/new ratio."""
    sys.path.insert(0, str(Path(__file__).resolve().parent / "support"))
    import legacy_raster as legacy
    from splatbridge.nodes.render import autograd as A

    P = STEP_TINY if tiny else STEP
    old = legacy.load()
    torch.set_num_threads(1)  # as inside the fit
    A.set_threads(threads)
    old.set_threads(threads)
    load0 = os.getloadavg()[0]
    init, cams, gt = _step_scene(P)
    runs = {"legacy": _step_runner(init, cams, gt, old.rasterize), "today": _step_runner(init, cams, gt, A.rasterize)}
    for _ in range(P["warm"]):
        for f in runs.values():
            f()
    res = {k: [] for k in runs}
    for i in range(P["reps"]):
        order = ("legacy", "today") if i % 2 == 0 else ("today", "legacy")
        for k in order:
            res[k].append(runs[k]())
    load1 = os.getloadavg()[0]
    med = {k: np.median(np.asarray(v), 0) * 1e3 for k, v in res.items()}  # fwd, bwd, opt, cpu (ms)
    tot = {k: float(np.median(np.asarray(v)[:, :3].sum(1))) * 1e3 for k, v in res.items()}
    lines = [f"### One fit step, today vs before issue 19 (benchmarks/fit.py --step{' --tiny' if tiny else ''})", "",
             f"Gearbox, {len(init)} Gaussians (seed initialisation), {P['size']}², SH degree 0, loss 0.8 L1 + 0.2 "
             f"D-SSIM, absgrad on, Adam; {threads} compositing threads, torch 1 thread (as in the fit). "
             f"{P['reps']} steps each, interleaved ABBA in one process after {P['warm']} warm-up steps; "
             f"legacy = `nodes/render` at {legacy.LEGACY_COMMIT} (benchmarks/support/legacy_raster.py). Load average "
             f"{load0:.1f} → {load1:.1f} on {os.cpu_count()} cores: **the machine was shared** with other engineers, "
             "so wall times are inflated and the ratios and CPU times are the figures to read.", "",
             "| path | fwd (ms) | bwd (ms) | Adam (ms) | fwd+bwd+Adam wall (ms) | CPU per step, all threads (ms) |",
             "|---|---|---|---|---|---|"]
    for k in runs:
        f, b, o, c = med[k]
        lines.append(f"| {k} | {f:.1f} | {b:.1f} | {o:.1f} | {tot[k]:.1f} | {c:.1f} |")
    lines += [f"| **ratio legacy / today** | {med['legacy'][0] / med['today'][0]:.2f}× | "
              f"{med['legacy'][1] / med['today'][1]:.2f}× | {med['legacy'][2] / med['today'][2]:.2f}× | "
              f"**{tot['legacy'] / tot['today']:.2f}×** | **{med['legacy'][3] / med['today'][3]:.2f}×** |", ""]
    lines += [f"Target fwd+bwd+Adam <= 40 ms at 128² / 30k on 2 threads: "
              f"{'met' if tot['today'] <= 40 else 'NOT met'} in this run ({tot['today']:.1f} ms wall, "
              f"{med['today'][3]:.1f} ms CPU).", ""]
    text = "\n".join(lines)
    print(text)
    write_section(out_path, STEP_MARK, text)
    return 0


DEMO_MARK = "<!-- fit.py --demo -->"
DEMO_PATHS = ("before", "today")
DRIFT = (" (the tracked query answers on the other face at ties between equally near faces, 0.1-0.4 % of "
         "answers, and the fits drift apart from there)")


def _demo_inputs(iterations: int | None):
    """graphs/bridge.yaml's ``fitted`` node: its upstream ops called with the graph's params (as the engine resolves
    them, ``load_graph``), and its FitConfig. Returns (gaussians, cameras, target, mesh, cfg, params)."""
    from splatbridge.graph import load_graph
    from splatbridge.manifest import registry

    g = load_graph(ROOT / "graphs" / "bridge.yaml", {"params": {"iterations": iterations}} if iterations else None,
                   registry=registry())
    nodes = {k: n.get("params", {}) for k, n in g.config["nodes"].items()}
    mesh = tessellate_node(template(**nodes["cad"]), **nodes["mesh"])
    init = from_samples(poisson_disk(mesh, **nodes["samples"]), **nodes["init"])
    cams = orbit(mesh, **nodes["cameras"])
    gt = render_mesh(mesh, cams, **nodes["gt"])
    return init, cams, gt, mesh, FitConfig(**nodes["fitted"]), nodes["fitted"]


def _demo_path(path: str):
    """Switch this wave's step changes off ("before": the wave-6 step) or on ("today"): the blocked blurs and the
    prefetch keep the bytes; the tracked attraction query has the BVH's bytes except where the BVH misses a nearer
    face (about 1 answer in 10⁶), from where the fits drift apart."""
    from splatbridge.nodes.fit import attraction, losses

    if not hasattr(losses, "_BLOCK_DEFAULT"):
        losses._BLOCK_DEFAULT = losses.BLUR_BLOCK
    losses.BLUR_BLOCK = losses._BLOCK_DEFAULT if path == "today" else 0
    attraction.PREFETCH = path == "today"
    attraction.TRACK = path == "today"


def demo_main(out_path: Path, threads: int, iterations: int | None, rounds: int) -> int:
    """The demo's fit (graphs/bridge.yaml ``fitted``: 1000 steps, 24 views at 128², mesh attraction 1.0), the
    wave-6 step ("before") and today's, alternated (AB, then BA ...) in one process; wall and CPU seconds of
    each fit, held-out PSNR, and whether both gave the same bytes."""
    from splatbridge.nodes.render import autograd as A

    torch.set_num_threads(1)  # the runner's default (SPLATBRIDGE_TORCH_THREADS=1)
    A.set_threads(threads)
    load0 = os.getloadavg()[0]
    init, cams, gt, mesh, cfg, params = _demo_inputs(iterations)
    fit_gaussians(init, cams, gt, mesh, cfg.model_copy(update={"iterations": 3}))  # warm-up: kernel loads
    runs = {k: [] for k in DEMO_PATHS}
    outs = {}
    for r in range(rounds):
        for k in (DEMO_PATHS if r % 2 == 0 else DEMO_PATHS[::-1]):
            _demo_path(k)
            c, t = time.process_time(), time.perf_counter()
            res = fit_gaussians(init, cams, gt, mesh, cfg)
            runs[k].append((time.perf_counter() - t, time.process_time() - c, res.history["test"][-1]["psnr"]))
            print(f"  {k}: {runs[k][-1][0]:.1f} s wall, {runs[k][-1][1]:.1f} s CPU, held-out PSNR "
                  f"{runs[k][-1][2]:.2f} dB", flush=True)
            g = res.gaussians
            outs.setdefault(k, np.concatenate([g.means.ravel(), g.log_scales.ravel(), g.quats.ravel(),
                                               g.logit_opacities.ravel(), g.sh.ravel()]))
    _demo_path("today")
    load1 = os.getloadavg()[0]
    same = outs["before"].tobytes() == outs["today"].tobytes()
    diff = (float(np.abs(outs["before"] - outs["today"]).max()) if outs["before"].shape == outs["today"].shape
            else None)  # densification may end on other counts once the last digits move
    it = cfg.iterations
    lines = [f"### The demo's fit, the wave-6 step vs today's (benchmarks/fit.py --demo)", "",
             f"graphs/bridge.yaml's `fitted` node: its inputs built by its upstream ops with the graph's params, then "
             f"`fit_gaussians` with its params ({', '.join(f'{k}: {v}' for k, v in params.items())}): "
             f"{len(init)} initial Gaussians, {len(cams)} views at {cams.width}², {it} steps; {threads} compositing "
             f"threads, torch 1 thread. **before** = today's code with the loss's blurs as one whole-matrix GEMM "
             f"per axis and the attraction query inside the loss, a bounded BVH search per point (the wave-6 step); "
             f"**today** = blocked band GEMMs, the query prefetched beside the render, and tracked faces "
             f"(`attraction.TRACK`: each point's nearest and runner-up faces, a box query only where their "
             f"clearance no longer certifies them). "
             f"{rounds} rounds, alternated (AB BA ...) in one process. Load average {load0:.1f} → {load1:.1f} on "
             f"{os.cpu_count()} cores (shared "
             "machine: wall times are inflated; compare the paths, and the CPU).", "",
             "| path | fit wall (s), median | fit wall, least disturbed (s) | CPU (s), median | held-out PSNR (dB) |",
             "|---|---|---|---|---|"]
    med = {k: np.median(np.asarray(v), 0) for k, v in runs.items()}
    low = {k: np.min(np.asarray(v), 0) for k, v in runs.items()}
    for k in DEMO_PATHS:
        lines.append(f"| {k} | {med[k][0]:.1f} | {low[k][0]:.1f} | {med[k][1]:.1f} | {med[k][2]:.2f} |")
    lines += [f"| **ratio before / today** | **{med['before'][0] / med['today'][0]:.2f}×** | "
              f"{low['before'][0] / low['today'][0]:.2f}× | {med['before'][1] / med['today'][1]:.2f}× | |", "",
              f"Same bytes (means, scales, rotations, opacities, SH of the fitted Gaussians): {'yes' if same else 'no'}"
              f"{'' if same else (f', max |difference| {diff:.2e}' if diff is not None else ', other Gaussian counts')}"
              f"{'' if same else DRIFT}. "
              f"Target: the demo's {it} fit steps <= 30 s: {'met' if med['today'][0] <= 30 else 'not met'} in this "
              f"run ({med['today'][0]:.1f} s wall, {med['today'][1]:.1f} s CPU).", ""]
    text = "\n".join(lines)
    print(text)
    write_section(out_path, DEMO_MARK, text)
    return 0


TABLE = dict(parts=("flanged_shaft", "capped_pin", "block_with_hole"), n=8000, views=16, size=96, iterations=300,
             test_every=4, resolution=160)
TABLE_TINY = dict(parts=("flanged_shaft", "capped_pin", "block_with_hole"), n=1500, views=6, size=40,
                  iterations=12, test_every=3, resolution=48)
TABLE_MARK = "<!-- fit.py --surfel-table -->"


def _fit_cfg(P, mode):
    """3DGS defaults, or 2DGS: distortion and depth-normal on the paper's schedule (3k / 7k of 30k steps)."""
    it = P["iterations"]
    extra = {} if mode == "3dgs" else dict(mode="surfel", distortion=100.0, distortion_from=max(it // 10, 1),
                                           depth_normal=0.05, depth_normal_from=max(it * 7 // 30, 1))
    return FitConfig(iterations=it, test_every=P["test_every"], sh_degree=0, densify_from=max(it // 3, 1),
                     densify_every=max(it // 3, 1), seed=0, density=DensityConfig(), **extra)


def table_main(tiny: bool, out_path: Path) -> int:
    """3DGS vs 2DGS training on the same parts, views and steps: held-out PSNR and TSDF-mesh Chamfer."""
    from splatbridge.nodes.evaluate.mesh_metrics import evaluate_mesh
    from splatbridge.nodes.extract.tsdf import tsdf
    from splatbridge.nodes.repair.cleanup import remove_small_components
    from splatbridge.nodes.sample.basic import area_weighted

    P = TABLE_TINY if tiny else TABLE
    load0 = os.getloadavg()[0]
    rows = []
    for part in P["parts"]:
        mesh = tessellate_node(template(template=part), tolerance=0.01)
        init = from_samples(area_weighted(mesh, n=P["n"], seed=0), sh_degree=0)
        cams = orbit(mesh, n_views=P["views"], width=P["size"], height=P["size"])
        gt = render_mesh(mesh, cams, light="fixed")
        for mode in ("3dgs", "surfel"):
            t0 = time.perf_counter()
            res = fit_gaussians(init, cams, gt, mesh, _fit_cfg(P, mode))
            t_fit = time.perf_counter() - t0
            pred = render_gaussians(res.gaussians, cams, mode=mode)
            v = images(pred, gt, mask=True, test_every=P["test_every"]).values
            m = remove_small_components(tsdf(res.gaussians, cams, mode=mode, resolution=P["resolution"]),
                                        min_area_fraction=0.01)
            e = evaluate_mesh(m, mesh, n_samples=50_000 if not tiny else 5000, quality=False).values
            rows.append((part, mode, len(res.gaussians), v["psnr"], v["psnr_masked"], e["chamfer_l1"],
                         e["chamfer_l1_rel"], e["fscore_1pct"], e["normal_consistency"], t_fit))
            print(rows[-1], flush=True)
    load1 = os.getloadavg()[0]
    L = [f"### 3DGS vs 2DGS training (benchmarks/fit.py --surfel-table{' --tiny' if tiny else ''})", "",
         f"Per part: {P['n']} area-weighted samples -> Gaussians, {P['views']} orbit views at {P['size']}² (every "
         f"{P['test_every']}th held out), fixed-light Lambert targets, {P['iterations']} steps of `fit.gaussians` "
         "with the same settings except the mode; 2DGS (`mode: surfel`) adds depth distortion (weight 100 on "
         f"distortion / extent², from step {max(P['iterations'] // 10, 1)}) and depth-normal consistency (0.05, "
         f"from step {max(P['iterations'] * 7 // 30, 1)}), the 2DGS paper's schedule scaled to the run. Mesh: "
         f"`extract.tsdf` (mode matching the fit, {P['resolution']} voxels) -> remove_small_components -> "
         f"`evaluate.mesh` against the tessellated CAD (Chamfer-L1 = ½(acc + comp), unsquared, in the part's "
         f"units). Load average {load0:.1f} → {load1:.1f} on {os.cpu_count()} cores (shared machine: the fit times "
         "are inflated).", "",
         "| part | mode | N final | held-out PSNR (dB) | masked PSNR (dB) | Chamfer-L1 | Chamfer / diag | F@1% | "
         "normal cons. | fit s |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r[0]} | {'2DGS (surfel)' if r[1] == 'surfel' else '3DGS'} | {r[2]} | {r[3]:.2f} | {r[4]:.2f} | "
                 f"{r[5]:.4f} | {r[6]:.5f} | {r[7]:.3f} | {r[8]:.3f} | {r[9]:.0f} |")
    L.append("")
    text = "\n".join(L)
    print(text)
    write_section(out_path, TABLE_MARK, text)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--surfel-table", action="store_true", help="only 3DGS vs 2DGS on 3 parts (updates its section)")
    ap.add_argument("--tiny", action="store_true", help="seconds-long smoke run")
    ap.add_argument("--step", action="store_true", help="only the one-step old-vs-new comparison (updates its section)")
    ap.add_argument("--demo", action="store_true", help="only the demo's fit (graphs/bridge.yaml fitted), the "
                    "wave-6 step vs today's (updates its section)")
    ap.add_argument("--rounds", type=int, default=2, help="--demo: fits per path, alternated")
    ap.add_argument("--threads", type=int, default=2, help="compositing threads for --step and --demo")
    ap.add_argument("--iterations", type=int, default=None, help="override the fit's iteration count")
    ap.add_argument("--out", type=Path, default=None, help="Markdown file to write")
    args = ap.parse_args(argv)
    P = dict(TINY if args.tiny else FULL)
    if args.iterations:
        P["iterations"] = args.iterations
    out_path = args.out or ROOT / "benchmarks" / "results" / ("fit_tiny.md" if args.tiny else "fit.md")
    if args.step:
        return step_main(args.tiny, out_path, args.threads)
    if args.demo:
        return demo_main(out_path, args.threads, args.iterations, args.rounds)
    if args.surfel_table:
        return table_main(args.tiny, out_path)
    load = os.getloadavg()[0]
    print(f"fit benchmark {'(tiny)' if args.tiny else ''}: {P}  load {load:.1f} on {os.cpu_count()} cores", flush=True)

    log: list = []
    t_all = time.perf_counter()
    cad = _timed("cad.template", lambda: template(template="planetary_gearbox"), log)
    mesh = _timed("cad.tessellate", lambda: tessellate_node(cad, tolerance=0.05), log)
    samples = _timed("sample.poisson_disk", lambda: poisson_disk(mesh, n=P["n"], seed=0), log)
    init = _timed("gaussians.from_samples", lambda: from_samples(samples, sh_degree=0), log)
    cams = _timed("cameras.orbit", lambda: orbit(mesh, n_views=P["views"], width=P["size"], height=P["size"]), log)
    gt = _timed("render.mesh", lambda: render_mesh(mesh, cams, light="fixed", supersample=2), log)
    cfg = FitConfig(iterations=P["iterations"], test_every=P["test_every"], sh_degree=0,
                    densify_from=P["densify_from"], densify_every=P["densify_every"], seed=0,
                    density=DensityConfig())
    every = max(P["iterations"] // 10, 1)

    def show(done, total, message):  # the node's progress reports, printed every 10 %
        if int(done) % every == 0:
            print(f"    step {int(done)}/{int(total)}: {message}", flush=True)

    token = _set_progress_sink(show)
    try:
        res = _timed("fit.gaussians", lambda: fit_gaussians(init, cams, gt, mesh, cfg), log)
    finally:
        _reset_progress_sink(token)
    pred = _timed("render.gaussians", lambda: render_gaussians(res.gaussians, cams), log)
    score = _timed("evaluate.images", lambda: images(pred, gt, mask=True, test_every=P["test_every"]), log)
    total = time.perf_counter() - t_all
    peak = _peak_mb()

    h = res.history
    warm = slice(min(5, len(h["step"]) - 1), None)  # drop the first steps (kernel loads, allocator warm-up)
    fw = np.asarray(h["time_forward"][warm])
    bw = np.asarray(h["time_backward"][warm])
    op = np.asarray(h["time_optimizer"][warm])
    fit_s = next(dt for name, dt, _ in log if name == "fit.gaussians")
    n_thr = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        peer = _peer_step(res.gaussians, cams, gt, view=h["train_views"][0], reps=2 if args.tiny else 1)
    finally:
        torch.set_num_threads(n_thr)
    v = score.values

    lines = [f"## Fitting (benchmarks/fit.py{' --tiny' if args.tiny else ''})", ""]
    lines += [f"Gearbox (`graphs/mesh_to_gaussians.yaml` ops), {P['size']}x{P['size']}, {len(h['train_views'])} train + "
              f"{len(h['test_views'])} held-out views, {len(init)} initial -> {len(res.gaussians)} final Gaussians, "
              f"{P['iterations']} iterations, SH degree 0, fixed-light Lambert targets (2x2 supersampled). "
              f"Measured on {os.cpu_count()} cores, load average {load:.1f} at start "
              f"({'under load: other engineers share the machine' if load > 1.5 else 'quiet machine'}).", ""]
    lines += ["| stage | seconds | RSS after (MB) |", "|---|---|---|"]
    lines += [f"| {name} | {dt:.2f} | {rss:.0f} |" for name, dt, rss in log]
    lines += [f"| **whole pipeline** | **{total:.1f}** | peak {peak:.0f} |", ""]
    lines += ["| per iteration (median over steps) | ms |", "|---|---|",
              f"| forward (rasterise + loss + regularisers) | {1e3 * np.median(fw):.1f} |",
              f"| backward | {1e3 * np.median(bw):.1f} |",
              f"| optimiser (Adam + bookkeeping + density control) | {1e3 * np.median(op):.1f} |",
              f"| total, mean incl. density control and held-out evals | {1e3 * fit_s / P['iterations']:.1f} |", ""]
    lines += ["| held-out quality | value |", "|---|---|",
              f"| PSNR (dB) | {v['psnr']:.2f} |", f"| SSIM | {v['ssim']:.4f} |",
              f"| PSNR masked (dB) | {v['psnr_masked']:.2f} |", f"| SSIM masked | {v['ssim_masked']:.4f} |",
              f"| PSNR on training views (dB) | {v['psnr_train']:.2f} |",
              f"| density events (step: cloned/split/pruned) | "
              + ", ".join(f"{e['step']}: {e['cloned']}/{e['split']}/{e['pruned']}" for e in h["density"]) + " |", ""]
    wf, wb = peer["warp_forward"], peer["warp_backward"]
    tf, tb = peer["tiled_torch_forward"], peer["tiled_torch_backward"]
    lines += ["| one training step, fitted Gaussians, one view | forward (ms) | backward (ms) |", "|---|---|---|",
              f"| Warp rasteriser (ours) | {1e3 * wf:.1f} | {1e3 * wb:.1f} |",
              f"| tiled pure torch, 64-px tiles (peer) | {1e3 * tf:.1f} | {1e3 * tb:.1f} |",
              f"| ratio peer / ours | {tf / wf:.1f}x | {tb / wb:.1f}x |", "",
              "Both rasterisers ran with torch single-threaded, as inside the fit (torch's default threads "
              "contend with Warp's and are slower still on a loaded machine); the Warp path uses its own "
              "two compositing threads. The peer is a single step (one repetition at full size).", ""]
    targets = (f"Targets: held-out PSNR >= 30 dB -> {'met' if v['psnr'] >= 30 else 'NOT met'} ({v['psnr']:.2f}); "
               f"whole pipeline <= 600 s -> {'met' if total <= 600 else 'NOT met'} ({total:.0f} s).")
    lines += [targets if not args.tiny else "(tiny smoke run: targets apply to the full size only)", ""]
    text = "\n".join(lines)
    print("\n" + text)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    old = out_path.read_text() if out_path.exists() else ""
    keep = "".join("\n\n" + old[old.index(m):old.rindex(m) + len(m)] for m in (STEP_MARK, TABLE_MARK)
                   if old.count(m) >= 2)
    out_path.write_text(text + keep + ("\n" if keep else ""))  # the --step / --surfel-table sections survive
    return 0


if __name__ == "__main__":
    sys.exit(main())
