"""The bridge demo (graphs/bridge.yaml) end to end, cold, with CPU and wall time of every node (issue 18).

One process, one worker, a fresh cache: every node runs once, in order, so ``time.process_time()`` taken at
each node's start and end events is that node's CPU time (all threads of the process). Reads the evaluate
nodes' metrics: both Chamfer conventions (sample-to-sample, point-to-surface ``_p2s``), F@0.5 % / F@1 % with
precision and recall, held-out PSNR. Target (issue 18): Chamfer-L1 p2s <= 0.3 % of the diagonal and
F@0.5 % >= 0.95.

    python benchmarks/extract_bridge.py                       # the shipped graph at its own params
    python benchmarks/extract_bridge.py --graph my.yaml nodes.fitted.params.mesh_attraction=1.0   # a variant
    python benchmarks/extract_bridge.py --tiny                # seconds: the tests' TINY bridge config

Prints a markdown table and writes the record as JSON (``--json``). Nothing is tuned here: the graph's
params are the experiment.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as the CLI (a67f824): idle OpenMP workers must not spin
ROOT = Path(__file__).resolve().parents[1]
TARGET_CHAMFER_REL = 0.003
TARGET_F0P5 = 0.95
# tests/test_graphs.py TINY["bridge"], stopped at the metrics this script reads (a smoke run, not a result)
TINY = {"params": {"n": 3000, "views": 6, "size": 48, "iterations": 20, "test_every": 3, "resolution": 64, "rn": 4000},
        "nodes": {"geometry": {"params": {"n_samples": 5000, "quality": False}}}, "outputs": ["geometry", "images"]}


def _overrides(items: list[str]) -> dict:
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.from_dotlist(items)) if items else {}


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def run(graph_path: Path, overrides: dict, cache_dir: Path, run_dir: Path) -> dict:
    from splatbridge.cache import Cache
    from splatbridge.graph import load_graph
    from splatbridge.manifest import registry
    from splatbridge.runner import run_graph

    g = load_graph(graph_path, overrides, registry=registry())
    cpu: dict[str, float] = {}
    wall: dict[str, float] = {}
    start: dict[str, tuple[float, float]] = {}

    def hook(kind: str, **kw):
        if kind == "node_start":
            start[kw["node"]] = (time.process_time(), time.perf_counter())
        elif kind == "node_end" and kw["node"] in start:
            c0, w0 = start[kw["node"]]
            cpu[kw["node"]] = time.process_time() - c0
            wall[kw["node"]] = time.perf_counter() - w0

    c0, w0 = time.process_time(), time.perf_counter()
    res = run_graph(g, cache=Cache(cache_dir), run_dir=run_dir, workers=1, on_event=hook)
    total_cpu, total_wall = time.process_time() - c0, time.perf_counter() - w0
    metrics = {}
    for name, rec in res.records.items():
        f = run_dir / "outputs" / name / "metrics.json"
        if f.exists():
            metrics[name] = json.loads(f.read_text()).get("values", {})
    return {"graph": str(graph_path), "overrides": overrides, "nodes": list(res.records),
            "ops": {n: r.op if hasattr(r, "op") else None for n, r in res.records.items()},
            "cpu_s": cpu, "wall_s": wall, "total_cpu_s": total_cpu, "total_wall_s": total_wall, "metrics": metrics}


def table(rec: dict) -> str:
    geo = rec["metrics"].get("geometry", {})
    img = rec["metrics"].get("images", {})

    def pct(k):
        v = geo.get(k)
        return "—" if v is None else f"{100 * v:.3f} %"

    def num(d, k, fmt="{:.3f}"):
        v = d.get(k)
        return "—" if v is None else fmt.format(v)

    lines = ["| metric | value |", "|---|---|",
             f"| Chamfer-L1 p2s (point-to-surface) / diag | {pct('chamfer_l1_rel_p2s')} |",
             f"| Chamfer-L1 s2s (sample-to-sample) / diag | {pct('chamfer_l1_rel')} |",
             f"| F@0.5 % p2s (precision / recall) | {num(geo, 'fscore_0p5pct_p2s')} ({num(geo, 'precision_0p5pct_p2s')} / {num(geo, 'recall_0p5pct_p2s')}) |",
             f"| F@1 % p2s / s2s | {num(geo, 'fscore_1pct_p2s')} / {num(geo, 'fscore_1pct')} |",
             f"| held-out PSNR / masked | {num(img, 'psnr', '{:.2f}')} / {num(img, 'psnr_masked', '{:.2f} dB')} |",
             "", "| node | CPU s | wall s |", "|---|---|---|"]
    for n in rec["nodes"]:
        if n in rec["cpu_s"]:
            lines.append(f"| {n} | {rec['cpu_s'][n]:.1f} | {rec['wall_s'][n]:.1f} |")
    lines.append(f"| **total** | **{rec['total_cpu_s']:.1f}** | **{rec['total_wall_s']:.1f}** |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--graph", default=str(ROOT / "graphs" / "bridge.yaml"))
    ap.add_argument("--tiny", action="store_true", help="the tests' TINY bridge params (seconds, not a result)")
    ap.add_argument("--cache-dir", default=None, help="default: a fresh temporary folder (a cold run)")
    ap.add_argument("--run-dir", default=None, help="default: a temporary folder")
    ap.add_argument("--json", default=None, help="write the record here")
    ap.add_argument("overrides", nargs="*", help="params.n=5000 nodes.fitted.params.x=y")
    args = ap.parse_args(argv)
    ov = _merge(TINY if args.tiny else {}, _overrides(args.overrides))
    with tempfile.TemporaryDirectory(prefix="sb-bridge-") as tmp:
        cache = Path(args.cache_dir or Path(tmp) / "cache")
        run_dir = Path(args.run_dir or Path(tmp) / "run")
        rec = run(Path(args.graph), ov, cache, run_dir)
    print(table(rec))
    geo = rec["metrics"].get("geometry", {})
    if "chamfer_l1_rel_p2s" in geo and "fscore_0p5pct_p2s" in geo:
        ok = geo["chamfer_l1_rel_p2s"] <= TARGET_CHAMFER_REL and geo["fscore_0p5pct_p2s"] >= TARGET_F0P5
        print(f"\ntarget (Chamfer p2s <= 0.3 %, F@0.5 % >= 0.95): {'met' if ok else 'MISSED'}")
    if args.json:
        Path(args.json).write_text(json.dumps(rec, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
