"""Engine overhead: per-node cost of a fully cached 20-node chain, of a fully cached real graph, of the
cache key alone on the shipped bridge (code identity: ~100 module closures, dependency versions), and cold
vs cached demo-graph runs; with --startup only the start-up of the CLI commands that need no method
(validate / nodes / describe / graphs, read from the op manifest), each in a fresh process.

    python benchmarks/engine.py [--tiny]
    python benchmarks/engine.py --startup [--repeat 5]
Writes benchmarks/results/engine.md (or startup.md).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "engine"))
os.environ.setdefault("SPLATBRIDGE_PLUGINS", "chain_nodes")

from splatbridge.cache import Cache  # noqa: E402
from splatbridge.graph import load_graph, validate  # noqa: E402
from splatbridge.registry import discover  # noqa: E402
from splatbridge.runner import run_graph  # noqa: E402


def chain(n: int) -> dict:
    nodes = {"n0": {"op": "test.const", "params": {"value": 0.0}}}
    for i in range(1, n):
        nodes[f"n{i}"] = {"op": "test.add", "inputs": {"a": f"n{i - 1}"}, "params": {"k": 1.0}}
    return {"name": "chain", "nodes": nodes, "outputs": [f"n{n - 1}"]}


def best_of(fn, repeat: int, clock=time.perf_counter) -> float:
    times = []
    for _ in range(repeat):
        t = clock()
        fn()
        times.append(clock() - t)
    return min(times)


def _key_cost(reg, repeat: int) -> list[str]:
    """ms per node to compute every key of the bridge graph, as the runner does before dispatch: first in
    a process (sources parsed, distributions read), then steady state (stat checks, memo hits)."""
    from splatbridge.cache import key_of, reset_dependency_memo
    from splatbridge.graph import find_graph
    from splatbridge.runner import code_identity_of, node_material

    g = load_graph(find_graph("bridge"), registry=reg)

    def keys():
        idents = {n: code_identity_of(g.nodes[n].spec) for n in g.order}
        for n in g.order:
            b = g.nodes[n]
            key_of(node_material(b, {i.name: "0" * 64 for i in b.spec.inputs}, idents[n])[0])

    reset_dependency_memo()
    first = best_of(keys, 1)
    steady = best_of(keys, repeat)
    mods = len(set().union(*(code_identity_of(g.nodes[n].spec).modules for n in g.order)))
    print(f"bridge keys: first {first / len(g.order) * 1e3:.2f} ms/node, steady {steady / len(g.order) * 1e3:.2f} ms/node")
    return [f"- cache keys of the {len(g.order)}-node bridge ({mods} project modules in the closures): "
            f"{steady / len(g.order) * 1e3:.2f} ms per node steady state, {first / len(g.order) * 1e3:.1f} ms per node "
            f"on the first run of a process (parsing every source, reading distribution metadata)"]


STARTUP = [["validate", "bridge"], ["explain", "bridge"], ["nodes"], ["describe", "fit.gaussians"], ["graphs"]]
_IMPORTED = ("import sys; from splatbridge.cli import main; main({argv!r}); "
             "print('heavy:', sorted(m for m in ('torch', 'warp', 'OCP', 'pymeshlab', 'build123d') if m in sys.modules))")


def _startup(repeat: int) -> None:
    """Wall and CPU seconds (user + sys of the child) of `splatbridge CMD` in a fresh process: the first
    call with an empty cache root builds the op manifest (imports every plugin), later calls read it."""
    import resource
    import subprocess

    exe = [sys.executable, "-c", "import sys; from splatbridge.cli import main; sys.exit(main())"]
    env = {k: v for k, v in os.environ.items() if k != "SPLATBRIDGE_PLUGINS"}

    def once(argv: list[str]) -> tuple[float, float]:
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        subprocess.run(exe + argv, env=env, cwd=ROOT, check=True, capture_output=True)
        wall = time.perf_counter() - t
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)

    with tempfile.TemporaryDirectory() as tmp:
        env["SPLATBRIDGE_CACHE"] = str(Path(tmp) / "cache")
        cold = once(["validate", "bridge"])
        rows = ["| command | wall s (best of %d) | CPU s (best of %d) | heavy modules imported |" % (repeat, repeat),
                "|---|---|---|---|",
                f"| `validate bridge`, first use (builds the manifest) | {cold[0]:.2f} | {cold[1]:.2f} | all |"]
        base = [once(["--version"]) for _ in range(repeat)]
        rows.append(f"| `--version` (interpreter + CLI, the floor) | {min(b[0] for b in base):.2f} | "
                    f"{min(b[1] for b in base):.2f} | none |")
        for argv in STARTUP:
            runs = [once(argv) for _ in range(repeat)]
            heavy = subprocess.run([sys.executable, "-c", _IMPORTED.format(argv=argv)], env=env, cwd=ROOT,
                                   capture_output=True, text=True).stdout.strip().splitlines()[-1]
            rows.append(f"| `{' '.join(argv)}` | {min(r[0] for r in runs):.2f} | {min(r[1] for r in runs):.2f} | "
                        f"{heavy.removeprefix('heavy: ')} |")
            print(rows[-1])
    load = os.getloadavg()[0]
    lines = ["## CLI start-up (benchmarks/engine.py --startup)", ""] + rows + [
        "", f"Measured with `python benchmarks/engine.py --startup --repeat {repeat}` on {os.cpu_count()} cores, "
        f"1-min load average {load:.1f} at the end (wall time is inflated by the load; CPU time much less).", ""]
    out = ROOT / "benchmarks" / "results" / "startup.md"
    out.parent.mkdir(exist_ok=True)
    out.write_text("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--graph", default=None, help="demo graph for cold vs cached (default: quickstart)")
    ap.add_argument("--startup", action="store_true", help="only the CLI start-up table (results/startup.md)")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    if args.startup:
        return _startup(args.repeat)
    reg = discover()
    n = 20
    lines = ["## Engine overhead (benchmarks/engine.py)", ""]
    with tempfile.TemporaryDirectory() as tmp:
        cache = Cache(Path(tmp) / "cache")
        g = validate(chain(n), reg)
        cold = best_of(lambda: run_graph(g, cache=cache, force=True), 1)
        warm = best_of(lambda: run_graph(g, cache=cache), 3 if args.tiny else 10)
        warm_cpu = best_of(lambda: run_graph(g, cache=cache), 3 if args.tiny else 10, clock=time.process_time)
        per_node_ms = warm / n * 1e3
        lines += [f"- {n}-node chain, all hits: {warm * 1e3:.1f} ms total, **{per_node_ms:.2f} ms per cached node** "
                  f"(target < 5 ms; CPU time of all threads {warm_cpu / n * 1e3:.2f} ms per node, which load from "
                  f"other jobs inflates less); cold (every node runs and stores): {cold * 1e3:.1f} ms"]
        print(f"cached chain: {per_node_ms:.2f} ms/node wall, {warm_cpu / n * 1e3:.2f} ms/node CPU")
        lines += _key_cost(reg, 3 if args.tiny else 20)
        demo = args.graph or str(ROOT / "graphs" / "quickstart.yaml")
        if Path(demo).exists():
            from splatbridge.graph import find_graph

            dg = load_graph(find_graph(demo), registry=reg)
            if args.tiny:
                dg = load_graph(find_graph(demo), overrides={"params": {"n": 2000}}, registry=reg)
            t = time.perf_counter()
            run_graph(dg, cache=cache)
            cold_demo = time.perf_counter() - t
            warm_demo = best_of(lambda: run_graph(dg, cache=cache), 3)
            lines += [f"- demo graph `{Path(demo).name}`: cold {cold_demo:.2f} s, fully cached {warm_demo * 1e3:.1f} ms "
                      f"→ **{cold_demo / warm_demo:.0f}× faster cached**; {warm_demo / len(dg.order) * 1e3:.2f} ms per "
                      f"cached node over its {len(dg.order)} nodes (lookups verify every blob's sha256)"]
            print(f"demo cold/cached: {cold_demo:.2f}s / {warm_demo * 1e3:.1f}ms")
    load = os.getloadavg()[0]
    lines += ["", f"Measured with `python benchmarks/engine.py{' --tiny' if args.tiny else ''}` on {os.cpu_count()} cores, "
              f"1-min load average {load:.1f} at the end.", ""]
    out = ROOT / "benchmarks" / "results" / ("engine_tiny.md" if args.tiny else "engine.md")
    out.parent.mkdir(exist_ok=True)
    out.write_text("\n".join(lines))


if __name__ == "__main__":
    main()
