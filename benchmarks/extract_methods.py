"""All seven extractors on the same fitted Gaussians of three CAD parts, one table in benchmarks/results/extract.md.

The upstream of graphs/sweeps/extract_table.yaml (cad -> mesh -> samples -> init -> cameras -> gt -> fitted) runs
through the runner and its cache; each extractor node of that graph then runs, with the graph's own params, in
a fresh child process that loads the fitted Gaussians and cameras, imports torch + Warp, and measures:

- seconds of the node call (perf_counter);
- peak RSS added by the call: psutil RSS sampled every 5 ms during the call, max minus the RSS just before it
  (the interpreter, torch, Warp and the inputs are in the baseline, not in the figure);

then scores the mesh with evaluate.mesh (the graph's s_<method> params) in the same child.

    python benchmarks/extract_methods.py            # 3 parts, the graph's own params, writes the table
    python benchmarks/extract_methods.py --tiny     # seconds: CI-sized params, in one process, nothing written
    python benchmarks/extract_methods.py --parts torus_ring --methods dmtet --no-write
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results" / "extract.md"
GRAPH = Path(__file__).resolve().parents[1] / "graphs" / "sweeps" / "extract_table.yaml"
PARTS = ["block_with_hole", "flanged_shaft", "torus_ring"]
METHODS = ["tsdf", "poisson", "surfels", "opacity_levelset", "ball_pivoting", "delaunay", "dmtet"]
NODE = {"tsdf": "tsdf", "poisson": "poisson", "surfels": "surfels", "opacity_levelset": "levelset",
        "ball_pivoting": "pivoting", "delaunay": "delaunay", "dmtet": "dmtet"}
UPSTREAM = ["cad", "mesh", "samples", "init", "cameras", "gt", "fitted"]
MARKER = "## All seven extractors on the same fitted Gaussians (issue 18)"
TINY = {"params": {"n": 2000, "views": 4, "size": 48, "iterations": 10, "metric_samples": 5000},
        "nodes": {"dmtet": {"params": {"resolution": 24, "iterations": 5}}, "levelset": {"params": {"resolution": 48}},
                  "poisson": {"params": {"depth": 6}}, "surfels": {"params": {"depth": 6}}}}


def _graph(part: str, tiny: bool):
    """The resolved sweep graph for one part (an omegaconf-free nested dict + the validated Graph)."""
    from splatbridge.graph import load_graph
    from splatbridge.registry import get_registry

    ov = {"params": dict(TINY["params"]), "nodes": copy.deepcopy(TINY["nodes"])} if tiny else {"params": {}}
    ov["params"]["part"] = part
    return load_graph(GRAPH, overrides=ov, registry=get_registry())


def upstream(part: str, cache_dir: str, tiny: bool, out: Path) -> dict:
    """Run cad..fitted through the runner (cached), save fitted / cameras / mesh under ``out``; node params per method."""
    from splatbridge.cache import Cache
    from splatbridge.graph import read_graph_file, validate
    from splatbridge.registry import get_registry
    from splatbridge.runner import run_graph

    full = _graph(part, tiny)
    data, lines = read_graph_file(GRAPH)
    ov = {"params": dict(TINY["params"])} if tiny else {"params": {}}
    ov["params"]["part"] = part
    from omegaconf import OmegaConf

    data = OmegaConf.to_container(OmegaConf.merge(OmegaConf.create(data), OmegaConf.create(ov)))
    data["nodes"] = {k: v for k, v in data["nodes"].items() if k in UPSTREAM}
    data["outputs"] = ["fitted", "cameras", "mesh"]
    data.pop("hydra", None)
    g = validate(data, get_registry(), str(GRAPH), lines)
    res = run_graph(g, cache=Cache(cache_dir), workers=1)
    for name in ("fitted", "cameras", "mesh"):
        (out / name).mkdir(parents=True, exist_ok=True)
        res.artifact(name).save(out / name)
    params = {}
    for method, nd in NODE.items():
        b = full.nodes[nd]
        params[method] = {"op": b.spec.op, "params": dict(b.params), "inputs": list(b.inputs),
                          "score": dict(full.nodes["s_" + nd].params)}
    return params


class _Peak:
    """Max process RSS (psutil) sampled every 5 ms between start() and stop()."""

    def __init__(self):
        import psutil

        self._p = psutil.Process()
        self.base = self.peak = self._p.memory_info().rss
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._loop, daemon=True)

    def _loop(self):
        while not self._stop.wait(0.005):
            self.peak = max(self.peak, self._p.memory_info().rss)

    def __enter__(self):
        self.base = self.peak = self._p.memory_info().rss
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, self._p.memory_info().rss)


def measure(method: str, spec: dict, inputs: Path) -> dict:
    """Run one extractor node function on the saved inputs; seconds, RSS added, evaluate.mesh metrics."""
    import torch  # noqa: F401  (baseline includes torch and Warp)
    import warp as wp

    from splatbridge.artifacts import Cameras, Gaussians, Mesh
    from splatbridge.nodes.evaluate.mesh_metrics import evaluate_mesh
    from splatbridge.registry import get_registry

    wp.init()
    fn = get_registry().get(spec["op"]).fn
    given = {"gaussians": Gaussians.load(inputs / "fitted"), "cameras": Cameras.load(inputs / "cameras")}
    ref = Mesh.load(inputs / "mesh")
    kwargs = {k: given[k] for k in spec["inputs"]}
    t0 = time.perf_counter()
    with _Peak() as pk:
        mesh = fn(**kwargs, **spec["params"])
    secs = time.perf_counter() - t0
    vals = dict(evaluate_mesh(mesh, ref, **spec["score"]).values)
    vals.update(seconds=secs, rss_added_mb=(pk.peak - pk.base) / 2**20, rss_base_mb=pk.base / 2**20)
    return vals


def _fmt(v, spec):
    try:
        return format(v, spec)
    except (TypeError, ValueError):
        return "—"


def _row(part, method, r):
    if "error" in r:
        return f"| {part} | {method} | failed: {r['error'][:80]} |" + " |" * 11
    return (f"| {part} | {method} | {_fmt(100 * r['chamfer_l1_rel'], '.3f')} | {_fmt(100 * r['chamfer_l1_rel_p2s'], '.3f')} | "
            f"{_fmt(r['chamfer_sq_sum_p2s'], '.4g')} | {_fmt(r['fscore_0p5pct_p2s'], '.4f')} | {_fmt(r['fscore_1pct_p2s'], '.4f')} | "
            f"{_fmt(r['fscore_1pct'], '.4f')} | {_fmt(r['normal_consistency'], '.4f')} | {bool(r['watertight'])} | "
            f"{int(r['n_faces'])} | {r['seconds']:.1f} | {r['rss_added_mb']:.0f} | {r['rss_base_mb']:.0f} |")


HEAD = ("| part | method | Chamfer-L1 % diag (sample-to-sample) | Chamfer-L1 % diag (p2s) | Chamfer² sum (p2s) | "
        "F@0.5 % (p2s) | F@1 % (p2s) | F@1 % (s2s) | normal consistency | watertight | faces | s | "
        "peak RSS added MB | RSS before MB |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="*", default=PARTS)
    ap.add_argument("--methods", nargs="*", default=METHODS, choices=METHODS)
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--child", nargs=2, metavar=("METHOD", "DIR"), help=argparse.SUPPRESS)
    ap.add_argument("--cache", default=os.environ.get("SPLATBRIDGE_CACHE", str(Path(tempfile.gettempdir()) / "sb_extract_methods")))
    a = ap.parse_args(argv)
    if a.child:
        d = Path(a.child[1])
        spec = json.loads((d / "params.json").read_text())[a.child[0]]
        print("RESULT " + json.dumps(measure(a.child[0], spec, d)))
        return 0
    rows = []
    with tempfile.TemporaryDirectory(prefix="sb_em_") as tmp:
        for part in a.parts:
            d = Path(tmp) / part
            params = upstream(part, a.cache, a.tiny, d)
            (d / "params.json").write_text(json.dumps(params))
            for method in a.methods:
                if a.tiny:  # CI smoke: one process, the same code path
                    try:
                        r = measure(method, params[method], d)
                    except Exception as exc:  # noqa: BLE001  a failing extractor is a row, not a crash
                        r = {"error": f"{type(exc).__name__}: {exc}"}
                else:
                    p = subprocess.run([sys.executable, __file__, "--child", method, str(d)], capture_output=True, text=True)
                    res = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
                    r = json.loads(res[-1][7:]) if p.returncode == 0 and res else {"error": (p.stderr.strip().splitlines() or ["?"])[-1]}
                rows.append(_row(part, method, r))
                print(rows[-1], flush=True)
    table = HEAD + "\n" + "\n".join(rows)
    print(table)
    if not a.no_write and not a.tiny:
        text = RESULTS.read_text() if RESULTS.exists() else ""
        head, _, rest = text.partition(MARKER)
        tail = rest.split("\n## ", 1)[1] if "\n## " in rest else ""
        body = (f"{MARKER}\n\n`python benchmarks/extract_methods.py` (parts {', '.join(a.parts)}; graphs/sweeps/extract_table.yaml: "
                "30 k Poisson-disk samples -> from_samples -> fit.gaussians 300 steps on 24 views of 128², seed 0; every "
                "extractor at the graph's params, no repair; evaluate.mesh 200 k samples a side, both conventions). "
                "Each extractor in a fresh process: s = the node call; peak RSS added = max psutil RSS sampled every "
                "5 ms during the call minus the RSS just before it (interpreter + torch + Warp + inputs, last column).\n\n"
                + table + "\n")
        RESULTS.write_text(head.rstrip() + "\n\n" + body + ("\n## " + tail if tail else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
