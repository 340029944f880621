"""Run every benchmark (or `--tiny` smoke versions) and merge benchmarks/results/*.md into RESULTS.md.

    python benchmarks/run_all.py [--tiny] [--only raster,fit]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHES = ["engine", "cad", "sampling", "raster", "gsplat_cpu", "mesh_render", "modes", "fit", "fit_step", "extract", "extract_defaults",
           "extract_methods", "extract_delaunay_memory", "extract_coverage", "extract_sdf", "extract_bridge", "repair", "reverse",
           "diagnostics", "textured", "photos", "photos_sfm"]
RESULTS_ONLY = ["demo"]  # measured by hand (`make demo` twice), no script


def merge_results() -> Path:
    """RESULTS.md = a header + every full-size results/<name>.md, in BENCHES order (tiny runs are not merged)."""
    parts = ["# Benchmark results\n",
             "Figures measured on the 2-core reference machine class; each file in `results/` is written by the "
             "benchmark of the same name (`python benchmarks/<name>.py`). Ratios compare against peers run in "
             "the same process. Where a section says it was measured under load, absolute times are pessimistic.\n"]
    for name in ["engine"] + RESULTS_ONLY + BENCHES[1:]:
        p = HERE / "results" / f"{name}.md"
        if p.exists():
            parts.append(p.read_text().strip() + "\n")
    out = HERE / "RESULTS.md"
    out.write_text("\n".join(parts))
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tiny", action="store_true", help="smoke-size runs (seconds each)")
    ap.add_argument("--only", default="", help="comma-separated subset")
    args = ap.parse_args()
    names = [n for n in BENCHES if not args.only or n in args.only.split(",")]
    failed = []
    for name in names:
        script = HERE / f"{name}.py"
        if not script.exists():
            continue
        t = time.perf_counter()
        rc = subprocess.call([sys.executable, str(script)] + (["--tiny"] if args.tiny else []))
        print(f"{name}: rc={rc} in {time.perf_counter() - t:.1f} s", flush=True)
        if rc:
            failed.append(name)
    if not args.tiny:
        print(f"wrote {merge_results()}")
    if failed:
        print(f"failed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
