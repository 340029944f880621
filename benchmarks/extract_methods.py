"""All seven extractors on the same fitted Gaussians of three CAD parts: runs graphs/sweeps/extract_table.yaml
once per part (the sweep's params.part values) and writes one table to benchmarks/results/extract.md.

    python benchmarks/extract_methods.py            # 3 parts, the graph's own params
    python benchmarks/extract_methods.py --tiny     # seconds: the CI-sized params of tests/test_graphs.py

Time and peak RSS per extractor come from the run record (runner: seconds and peak RSS of the process
while the node ran; nodes run one at a time here, workers=1, so the peak is the node's own plus what the
process already held). Same as `splatbridge run graphs/sweeps/extract_table.yaml -m`.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results" / "extract.md"
GRAPH = Path(__file__).resolve().parents[1] / "graphs" / "sweeps" / "extract_table.yaml"
PARTS = ["block_with_hole", "flanged_shaft", "torus_ring"]
METHODS = ["tsdf", "poisson", "surfels", "opacity_levelset", "ball_pivoting", "delaunay", "dmtet"]
NODE = {"tsdf": "tsdf", "poisson": "poisson", "surfels": "surfels", "opacity_levelset": "levelset",
        "ball_pivoting": "pivoting", "delaunay": "delaunay", "dmtet": "dmtet"}
MARKER = "## All seven extractors on the same fitted Gaussians (issue 18)"
TINY = {"params": {"n": 2000, "views": 4, "size": 48, "iterations": 10, "metric_samples": 5000},
        "nodes": {"dmtet": {"params": {"resolution": 24, "iterations": 5}}, "levelset": {"params": {"resolution": 48}},
                  "poisson": {"params": {"depth": 6}}, "surfels": {"params": {"depth": 6}}}}


def run_part(part: str, cache_dir: str, tiny: bool):
    from splatbridge.cache import Cache
    from splatbridge.graph import load_graph
    from splatbridge.registry import get_registry
    from splatbridge.runner import run_graph

    ov = {"params": dict(TINY["params"]), "nodes": TINY["nodes"]} if tiny else {"params": {}}
    ov["params"]["part"] = part
    g = load_graph(GRAPH, overrides=ov, registry=get_registry())
    res = run_graph(g, cache=Cache(cache_dir), workers=1, keep_going=True)
    rows = {}
    table = res.artifact("table") if res.records["table"].status == "ok" else None
    for method in METHODS:
        rec = res.records[NODE[method]]
        score = res.records["s_" + NODE[method]]
        row = {"seconds": rec.seconds, "rss": rec.peak_rss_mb, "status": rec.status, "error": rec.error}
        if score.status == "ok":
            row.update(res.artifact("s_" + NODE[method]).values)
        rows[method] = row
    return rows, table


def _fmt(v, spec):
    try:
        return format(v, spec)
    except (TypeError, ValueError):
        return "—"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="*", default=PARTS)
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--cache", default=os.environ.get("SPLATBRIDGE_CACHE", str(Path(tempfile.gettempdir()) / "sb_extract_methods")))
    a = ap.parse_args(argv)
    lines = ["| part | method | Chamfer-L1 % diag (sample-to-sample) | Chamfer-L1 % diag (p2s) | Chamfer² sum (p2s) | "
             "F@0.5 % (p2s) | F@1 % (p2s) | F@1 % (s2s) | normal consistency | watertight | faces | s | peak RSS MB |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for part in a.parts:
        rows, _ = run_part(part, a.cache, a.tiny)
        for method, r in rows.items():
            if r["status"] != "ok" or "chamfer_l1_rel" not in r:
                lines.append(f"| {part} | {method} | failed: {(r['error'] or r['status'])[:80]} |" + " |" * 10)
                continue
            lines.append(
                f"| {part} | {method} | {_fmt(100 * r['chamfer_l1_rel'], '.3f')} | {_fmt(100 * r['chamfer_l1_rel_p2s'], '.3f')} | "
                f"{_fmt(r['chamfer_sq_sum_p2s'], '.4g')} | {_fmt(r['fscore_0p5pct_p2s'], '.4f')} | {_fmt(r['fscore_1pct_p2s'], '.4f')} | "
                f"{_fmt(r['fscore_1pct'], '.4f')} | {_fmt(r['normal_consistency'], '.4f')} | {bool(r['watertight'])} | "
                f"{int(r['n_faces'])} | {r['seconds']:.1f} | {r['rss']:.0f} |")
            print(lines[-1], flush=True)
    table = "\n".join(lines)
    print(table)
    if not a.no_write and not a.tiny:
        text = RESULTS.read_text() if RESULTS.exists() else ""
        head, _, rest = text.partition(MARKER)
        tail = rest.split("\n## ", 1)[1] if "\n## " in rest else ""
        body = (f"{MARKER}\n\n`python benchmarks/extract_methods.py` = `splatbridge run graphs/sweeps/extract_table.yaml -m` "
                f"(parts {', '.join(a.parts)}; 30 k Poisson-disk samples -> from_samples -> fit.gaussians 300 steps on "
                "24 views of 128², seed 0; every extractor at the graph's params, no repair; metrics: 200 k samples a "
                "side, both conventions). Seconds and peak RSS from the run record (one node at a time, shared machine).\n\n"
                + table + "\n")
        RESULTS.write_text(head.rstrip() + "\n\n" + body + ("\n## " + tail if tail else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
