"""fit.sdf (NeuS-style SDF on the CPU) vs TSDF-from-Gaussians on unseen CAD parts: Chamfer against time.

Parts (fixed, written here): ``part_families.generate_part(SEED_PARTS, i)`` for i in PARTS; fit.sdf was
developed on the analytic sphere of tests/nodes/fit/test_sdf_fit.py only, never on these parts.
Per part: cad.tessellate -> cameras.orbit (24 views, 128², fov 50°) -> render.mesh (rgb, alpha, depth) ->
fit.sdf (defaults, seed SEED, 2 threads); every CURVE_EVERY steps the SDF Volume (256³) goes through
extract.marching_cubes (keep the largest component) and evaluate.mesh's ``compare`` (N_METRIC samples a
side, seed SEED); time = training seconds only (extraction and scoring excluded). Beside it on the same
part: TSDF-from-Gaussians = sample.poisson_disk (100 k, seed SEED) -> gaussians.from_samples ->
extract.tsdf (defaults) with the same cameras. Target (issue 22): Chamfer-L1 <= 0.5 % of the bbox diagonal
within 15 min on 2 cores.

    python benchmarks/extract_sdf.py            # all parts, writes the "SDF (fit.sdf)" section of results/extract.md
    python benchmarks/extract_sdf.py --tiny     # seconds-scale smoke run (one part, 64², 8 views), writes nothing
    python benchmarks/extract_sdf.py --parts 1 --steps 600 --no-write
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "extract.md"
INDEX = Path(__file__).resolve().parent / "RESULTS.md"
MARKER = "## SDF (fit.sdf) (issue 22)"
SEED = 0
SEED_PARTS = 22
PARTS = [1, 2, 5]  # countersunk_plate, filleted_block, revolved_profile
VIEWS, SIZE = 24, 128
STEPS, CURVE_EVERY = 3000, 250
BUDGET_S = 15 * 60
N_METRIC = 100_000
TARGET_REL = 0.005


def _part_mesh(i: int):
    from splatbridge.artifacts import CadModel
    from splatbridge.nodes.cad.part_families import generate_part
    from splatbridge.nodes.cad.templates import TEST_PART_COLOR
    from splatbridge.nodes.cad.tessellate import tessellate

    name, solid, _ = generate_part(SEED_PARTS, i)
    return name, tessellate(CadModel([solid], [name], [TEST_PART_COLOR], name=name, params={}))


def _score(V, F, mesh, n_metric):
    from splatbridge.nodes.evaluate.mesh_metrics import compare

    m = compare(V, F, mesh.vertices, mesh.faces, n_samples=n_metric, seed=SEED, tau_fractions=[0.01, 0.005])
    return m


def run_part(i, *, views, size, steps, every, n_metric, budget_s, tsdf_samples):
    from splatbridge.nodes.cameras.orbit import orbit
    from splatbridge.nodes.extract.marching_cubes import marching_cubes
    from splatbridge.nodes.extract.tsdf import tsdf
    from splatbridge.nodes.fit.sdf_trainer import SdfConfig, fit_sdf
    from splatbridge.nodes.gaussians.initialize import from_samples
    from splatbridge.nodes.render.mesh_render import render_mesh
    from splatbridge.nodes.sample.poisson import poisson_disk

    name, mesh = _part_mesh(i)
    cams = orbit(mesh, n_views=views, width=size, height=size)
    target = render_mesh(mesh, cams)
    curve = []

    def on_curve(step, seconds, fitter):
        c = time.process_time()
        vol = fitter.volume(256)
        out = marching_cubes(vol, keep_components=1)
        m = _score(out.vertices, out.faces, mesh, n_metric)
        curve.append({"step": step, "seconds": seconds, "chamfer_rel": m["chamfer_l1_rel"],
                      "chamfer_rel_p2s": m["chamfer_l1_rel_p2s"], "f0p5_p2s": m["fscore_0p5pct_p2s"],
                      "score_cpu_s": time.process_time() - c})
        print(f"  {name} step {step} t={seconds:.0f}s chamfer {100 * m['chamfer_l1_rel']:.3f} % "
              f"(p2s {100 * m['chamfer_l1_rel_p2s']:.3f} %)", flush=True)

    cpu0 = time.process_time()
    res = fit_sdf(target, cams, None, SdfConfig(steps=steps, seed=SEED, threads=2, time_budget_s=budget_s),
                  callback=on_curve, callback_every=every)
    sdf_cpu = time.process_time() - cpu0 - sum(c["score_cpu_s"] for c in curve)
    n_done = res.history[-1]["step"] + 1
    if not curve or curve[-1]["step"] != n_done:
        on_curve(n_done, res.seconds, _Final(res))
    t0 = time.perf_counter()
    g = from_samples(poisson_disk(mesh, n=tsdf_samples, seed=SEED))
    t_mid = time.perf_counter()
    out = tsdf(g, cams)
    t_tsdf = time.perf_counter() - t_mid
    mt = _score(out.vertices, out.faces, mesh, n_metric)
    return {"name": name, "diag": float(np.linalg.norm(mesh.vertices.max(0) - mesh.vertices.min(0))), "curve": curve,
            "sdf_seconds": res.seconds, "sdf_cpu_s": sdf_cpu, "tsdf_seconds": t_tsdf,
            "tsdf_gaussians_seconds": t_mid - t0, "tsdf": mt}


class _Final:
    """The finished fit's Volume in the callback's shape (``volume(res)``)."""

    def __init__(self, res):
        self._v = res.volume

    def volume(self, resolution):
        return self._v


def _table(rows):
    head = ("| part | diag mm | method | train s (wall) | Chamfer-L1 % diag (s2s) | Chamfer-L1 % diag (p2s) | F@0.5 % (p2s) |\n"
            "|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        for c in r["curve"]:
            lines.append(f"| {r['name']} | {r['diag']:.1f} | fit.sdf step {c['step']} | {c['seconds']:.0f} | "
                         f"{100 * c['chamfer_rel']:.3f} | {100 * c['chamfer_rel_p2s']:.3f} | {c['f0p5_p2s']:.4f} |")
        t = r["tsdf"]
        lines.append(f"| {r['name']} | {r['diag']:.1f} | TSDF-from-Gaussians (100 k, extract.tsdf defaults) | "
                     f"{r['tsdf_seconds']:.0f} | {100 * t['chamfer_l1_rel']:.3f} | {100 * t['chamfer_l1_rel_p2s']:.3f} | "
                     f"{t['fscore_0p5pct_p2s']:.4f} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="*", type=int, default=None)
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args(argv)
    if a.tiny:
        kw = dict(views=8, size=64, steps=a.steps or 40, every=20, n_metric=20_000, budget_s=None, tsdf_samples=10_000)
        parts = a.parts or PARTS[:1]
    else:
        kw = dict(views=VIEWS, size=SIZE, steps=a.steps or STEPS, every=CURVE_EVERY, n_metric=N_METRIC,
                  budget_s=BUDGET_S, tsdf_samples=100_000)
        parts = a.parts if a.parts is not None else PARTS
    load0 = os.getloadavg()[0]
    rows = [run_part(i, **kw) for i in parts]
    table = _table(rows)
    print(table)
    ok = all(r["curve"] and min(c["chamfer_rel"] for c in r["curve"]) <= TARGET_REL for r in rows)
    print(f"every part reaches Chamfer-L1 <= {100 * TARGET_REL} % of the diagonal within the budget: {ok}")
    if a.tiny or a.no_write or a.steps is not None:
        return 0
    body = (f"{MARKER}\n\n`python benchmarks/extract_sdf.py` — parts `generate_part({SEED_PARTS}, i)` for i in {PARTS} "
            f"(never used while developing fit.sdf, which was tuned on an analytic sphere only); {VIEWS} views of "
            f"{SIZE}² (render.mesh: rgb, alpha, depth); fit.sdf defaults, seed {SEED}, 2 threads, at most {steps_text(kw)} "
            f"and {BUDGET_S // 60} min of training; Chamfer-L1 (DTU ½(acc+comp)) from {N_METRIC} samples a side, "
            f"seed {SEED}, s2s = sample to sample, p2s = sample to triangles. Load average at start {load0:.1f} on 2 "
            f"cores (shared machine: seconds are inflated by the load).\n\n" + table +
            f"\n\nTarget: Chamfer-L1 <= {100 * TARGET_REL} % of the diagonal within 15 min: {'met' if ok else 'not met'}.\n")
    text = RESULTS.read_text() if RESULTS.exists() else ""
    head, _, rest = text.partition(MARKER)
    tail = rest.split("\n## ", 1)[1] if "\n## " in rest else ""
    RESULTS.write_text(head.rstrip() + "\n\n" + body + ("\n## " + tail if tail else ""))
    return 0


def steps_text(kw):
    return f"{kw['steps']} steps"


if __name__ == "__main__":
    sys.exit(main())
