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
import json
import os
import sys
import time
from pathlib import Path

# torch's OpenMP threads spin while they wait: on a loaded machine that burns 10x the CPU of the work itself
# (fit.sdf's step at 2 threads: 0.58 s CPU spinning, 0.045 s passive). Must be set before torch loads.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402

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


class _Stop(Exception):
    pass


def run_part(i, *, views, size, steps, every, n_metric, budget_s, tsdf_samples, cpu_budget_s=None, cfg=None):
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
    cpu0 = time.process_time()

    def on_curve(step, seconds, fitter):
        c = time.process_time()
        train_cpu = c - cpu0 - sum(x["score_cpu_s"] for x in curve)
        vol = fitter.volume(256)
        out = marching_cubes(vol, keep_components=1)
        m = _score(out.vertices, out.faces, mesh, n_metric)
        curve.append({"step": step, "seconds": seconds, "cpu_s": train_cpu, "chamfer_rel": m["chamfer_l1_rel"],
                      "chamfer_rel_p2s": m["chamfer_l1_rel_p2s"], "f0p5_p2s": m["fscore_0p5pct_p2s"],
                      "score_cpu_s": time.process_time() - c})
        print(f"  {name} step {step} t={seconds:.0f}s cpu={train_cpu:.0f}s chamfer {100 * m['chamfer_l1_rel']:.3f} % "
              f"(p2s {100 * m['chamfer_l1_rel_p2s']:.3f} %)", flush=True)
        if cpu_budget_s is not None and train_cpu >= cpu_budget_s:
            raise _Stop

    try:
        res = fit_sdf(target, cams, None, SdfConfig(**{"steps": steps, "seed": SEED, "threads": 2,
                                                      "time_budget_s": budget_s, **(cfg or {})}),
                      callback=on_curve, callback_every=every)
        n_done = res.history[-1]["step"] + 1
        if not curve or curve[-1]["step"] != n_done:
            on_curve(n_done, res.seconds, _Final(res))
        sdf_seconds = res.seconds
    except _Stop:
        sdf_seconds = curve[-1]["seconds"]
    sdf_cpu = curve[-1]["cpu_s"]
    t0 = time.perf_counter()
    c_tsdf = time.process_time()
    g = from_samples(poisson_disk(mesh, n=tsdf_samples, seed=SEED))
    t_mid = time.perf_counter()
    out = tsdf(g, cams)
    t_tsdf = time.perf_counter() - t_mid
    tsdf_cpu = time.process_time() - c_tsdf
    mt = _score(out.vertices, out.faces, mesh, n_metric)
    return {"name": name, "diag": float(np.linalg.norm(mesh.vertices.max(0) - mesh.vertices.min(0))), "curve": curve,
            "sdf_seconds": sdf_seconds, "sdf_cpu_s": sdf_cpu, "tsdf_seconds": t_tsdf, "tsdf_cpu_s": tsdf_cpu,
            "tsdf_gaussians_seconds": t_mid - t0, "tsdf": mt}


class _Final:
    """The finished fit's Volume in the callback's shape (``volume(res)``)."""

    def __init__(self, res):
        self._v = res.volume

    def volume(self, resolution):
        return self._v


def _table(rows):
    head = ("| part | diag mm | method | CPU s | wall s | Chamfer-L1 % diag (s2s) | Chamfer-L1 % diag (p2s) | F@0.5 % (p2s) |\n"
            "|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        for c in r["curve"]:
            lines.append(f"| {r['name']} | {r['diag']:.1f} | fit.sdf step {c['step']} | {c.get('cpu_s', float('nan')):.0f} | {c['seconds']:.0f} | "
                         f"{100 * c['chamfer_rel']:.3f} | {100 * c['chamfer_rel_p2s']:.3f} | {c['f0p5_p2s']:.4f} |")
        t = r["tsdf"]
        lines.append(f"| {r['name']} | {r['diag']:.1f} | TSDF-from-Gaussians (100 k, extract.tsdf defaults) | "
                     f"{r.get('tsdf_cpu_s', float('nan')):.0f} | {r['tsdf_seconds']:.0f} | {100 * t['chamfer_l1_rel']:.3f} | {100 * t['chamfer_l1_rel_p2s']:.3f} | "
                     f"{t['fscore_0p5pct_p2s']:.4f} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="*", type=int, default=None)
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--cpu-budget", type=float, default=None,
                    help="stop a part's fit once its training CPU seconds (process_time, 2 threads) reach this")
    ap.add_argument("--every", type=int, default=None, help="steps between curve points")
    ap.add_argument("--save", default=None, help="write each part's row to this JSON file (list)")
    ap.add_argument("--from-json", nargs="*", default=None, help="write the results table from saved rows; runs nothing")
    ap.add_argument("--cfg", default=None, help="JSON dict of SdfConfig overrides")
    a = ap.parse_args(argv)
    if a.tiny:
        kw = dict(views=8, size=64, steps=a.steps or 40, every=20, n_metric=20_000, budget_s=None, tsdf_samples=10_000)
        parts = a.parts or PARTS[:1]
    else:
        kw = dict(views=VIEWS, size=SIZE, steps=a.steps or STEPS, every=CURVE_EVERY, n_metric=N_METRIC,
                  budget_s=BUDGET_S, tsdf_samples=100_000)
        parts = a.parts if a.parts is not None else PARTS
    load0 = os.getloadavg()[0]
    kw["cpu_budget_s"] = a.cpu_budget
    kw["cfg"] = json.loads(a.cfg) if a.cfg else None
    if a.every:
        kw["every"] = a.every
    if a.from_json is not None:
        rows = [r for f in a.from_json for r in json.loads(Path(f).read_text())]
        load0 = max(r.get("load0", 0.0) for r in rows)
    else:
        rows = []
        for i in parts:
            rows.append({**run_part(i, **kw), "load0": load0})
            if a.save:
                Path(a.save).write_text(json.dumps(rows, indent=1, default=float))
    table = _table(rows)
    print(table)
    ok = all(r["curve"] and min(c["chamfer_rel"] for c in r["curve"]) <= TARGET_REL for r in rows)
    print(f"every part reaches Chamfer-L1 <= {100 * TARGET_REL} % of the diagonal within the budget: {ok}")
    if a.tiny or a.no_write or a.parts is not None:
        return 0
    budget = (f"{a.cpu_budget:.0f} s of training CPU time (process_time, both threads; checked at each curve point)"
              if a.cpu_budget else f"{BUDGET_S // 60} min of training (wall)")
    body = (f"{MARKER}\n\n`python benchmarks/extract_sdf.py{' ' + ' '.join(argv_text(a))}` — parts "
            f"`generate_part({SEED_PARTS}, i)` for i in {parts} (never used while developing fit.sdf, which was tuned "
            f"on an analytic sphere only); {VIEWS} views of {SIZE}² (render.mesh: rgb, alpha, depth); fit.sdf "
            f"defaults{' + ' + a.cfg if a.cfg else ''}, seed {SEED}, 2 threads, `OMP_WAIT_POLICY=PASSIVE`, "
            f"{kw['steps']} steps (the learning-rate schedule's length), stopped at {budget}; Chamfer-L1 (DTU "
            f"½(acc+comp)) from {N_METRIC} samples a side, seed {SEED}, s2s = sample to sample, p2s = sample to "
            f"triangles; each curve point extracts the 256³ Volume (extraction and scoring not counted). Load "
            f"average at start {load0:.1f} on 2 cores (shared machine: wall seconds are inflated by the load; "
            f"CPU seconds are close to what an idle 2-core machine gives).\n\n" + table +
            f"\n\nTarget: Chamfer-L1 <= {100 * TARGET_REL} % of the diagonal within 15 min: {'met' if ok else 'not met'}.\n")
    text = RESULTS.read_text() if RESULTS.exists() else ""
    head, _, rest = text.partition(MARKER)
    tail = rest.split("\n## ", 1)[1] if "\n## " in rest else ""
    RESULTS.write_text(head.rstrip() + "\n\n" + body + ("\n## " + tail if tail else ""))
    return 0


def argv_text(a):
    out = []
    if a.steps:
        out.append(f"--steps {a.steps}")
    if a.cpu_budget:
        out.append(f"--cpu-budget {a.cpu_budget:.0f}")
    if a.every:
        out.append(f"--every {a.every}")
    if a.cfg:
        out.append(f"--cfg '{a.cfg}'")
    return out


if __name__ == "__main__":
    sys.exit(main())
