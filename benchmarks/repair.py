"""Benchmark: repair.watertight on the bridge demo's TSDF mesh vs its baselines and a peer, same process.

Input: the `cleaned` node of graphs/bridge.yaml (TSDF of the fitted Gaussians, ~240 k faces, small components
removed): computed through the engine into $SPLATBRIDGE_CACHE (minutes when cold: the fit), or read from a
Mesh artifact folder with --mesh (e.g. a run's outputs/cleaned). --tiny uses a marching-cubes mesh of a
perforated gear-like solid with an open cut and stray triangles instead (seconds).

Methods, each checked afterwards by the same checks (manifold3d, trimesh, one fan per vertex):
  ours (auto)          repair.watertight, default params
  ours (voxel)         repair.watertight method=voxel: the fallback path forced
  pymeshlab surgery    the surgery alone (v1's first step, passed on when manifold3d accepted it)
  trimesh repair       peer: trimesh.repair fill_holes + fix_winding + fix_inversion on a merged copy
  fTetWild boundary    v1's fallback (--tetwild; 132 s on the demo mesh in issue 14)

    python benchmarks/repair.py [--mesh runs/<run>/outputs/cleaned] [--tetwild]
    python benchmarks/repair.py --tiny
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path

import numpy as np

from splatbridge.artifacts import Mesh
from splatbridge.nodes.repair.checks import watertight_problems
from splatbridge.nodes.repair.watertight import _pymeshlab_path, tet_boundary, watertight

HERE = Path(__file__).resolve().parent
TARGET_S = 20.0  # issue 14: on the demo's TSDF mesh


def _tiny_mesh() -> Mesh:
    """Marching cubes of a toothed disc with holes, cut open at the top, plus three stray triangles."""
    from skimage.measure import marching_cubes

    n = 72
    x, y, z = np.meshgrid(*(np.linspace(-1.2, 1.2, n),) * 3, indexing="ij")
    r, th = np.hypot(x, y), np.arctan2(y, x)
    outer = 1.0 + 0.08 * np.sign(np.sin(12 * th))
    sdf = np.maximum(np.maximum(r - outer, np.abs(z) - 0.25), 0.2 - r)
    for a in np.arange(4) * np.pi / 2:
        sdf = np.maximum(sdf, 0.12 - np.hypot(x - 0.6 * np.cos(a), y - 0.6 * np.sin(a)))
    V, F, _, _ = marching_cubes(sdf, 0.0, spacing=(2.4 / (n - 1),) * 3)
    V -= 1.2
    keep = ~((V[F].mean(1)[:, 2] > 0.2) & (V[F].mean(1)[:, 0] > 0.5))  # an open cut in the top face
    F = F[keep][:, ::-1]
    stray = np.array([[2, 0, 0], [2.05, 0, 0], [2, 0.05, 0], [0, 2, 0], [0.04, 2, 0], [0, 2.04, 0.01],
                      [-2, 0, 0], [-2.03, 0, 0], [-2, 0.03, 0.02]], float)
    F = np.vstack([F, len(V) + np.arange(9).reshape(3, 3)])
    return Mesh(np.vstack([V, stray]), F)


def _demo_mesh() -> Mesh:
    from splatbridge.cache import Cache
    from splatbridge.graph import load_graph, shipped_graphs
    from splatbridge.registry import get_registry
    from splatbridge.runner import run_graph

    g = load_graph(shipped_graphs()["bridge"], overrides={"outputs": ["cleaned"]}, registry=get_registry())
    t = time.perf_counter()
    res = run_graph(g, cache=Cache())
    print(f"bridge up to 'cleaned': {time.perf_counter() - t:.1f} s ({len(res.hits)} cached)", flush=True)
    return res.artifact("cleaned")


def _trimesh_repair(mesh: Mesh):
    import trimesh

    t = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)  # merges vertices, drops degenerate faces
    trimesh.repair.fill_holes(t)
    trimesh.repair.fix_winding(t)
    trimesh.repair.fix_inversion(t)
    return np.asarray(t.vertices), np.asarray(t.faces)


def _run(name, fn):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        t, c = time.perf_counter(), time.process_time()
        try:
            V, F = fn()
            err = None
        except Exception as exc:  # a method that fails is a row, not the end of the benchmark
            V, F, err = None, None, f"{type(exc).__name__}: {str(exc)[:160]}"
        secs, cpu = time.perf_counter() - t, time.process_time() - c
    if err:
        return {"name": name, "s": secs, "cpu": cpu, "faces": 0, "verdict": f"raised {err}", "volume": float("nan"),
                "warnings": len(w)}
    import trimesh

    problems = watertight_problems(V, F)
    vol = float(trimesh.Trimesh(V, F, process=False).volume) if len(F) else float("nan")
    return {"name": name, "s": secs, "cpu": cpu, "faces": len(F), "verdict": "pass" if not problems else "; ".join(problems),
            "volume": vol, "warnings": len(w)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tiny", action="store_true", help="seconds-long smoke run (CI)")
    ap.add_argument("--mesh", help="a Mesh artifact folder (mesh.ply + meta.json) instead of running the bridge")
    ap.add_argument("--tetwild", action="store_true", help="also time v1's fTetWild fallback (minutes)")
    ap.add_argument("--no-write", action="store_true", help="do not write benchmarks/results/repair.md")
    a = ap.parse_args()
    mesh = _tiny_mesh() if a.tiny else Mesh.load(Path(a.mesh)) if a.mesh else _demo_mesh()
    src = "tiny synthetic" if a.tiny else (a.mesh or "bridge `cleaned`")
    print(f"input: {src}: {mesh.summary()}; problems: {watertight_problems(mesh.vertices, mesh.faces)}", flush=True)
    rows = []

    def node(**kw):
        out = watertight(mesh, **kw)
        return out.vertices, out.faces

    rows.append(_run("ours (auto)", node))
    rows.append(_run("ours (voxel)", lambda: node(method="voxel")))
    rows.append(_run("pymeshlab surgery (v1 step 1)", lambda: _pymeshlab_path(mesh, 100_000)))
    rows.append(_run("trimesh repair (peer)", lambda: _trimesh_repair(mesh)))
    if a.tetwild:
        rows.append(_run("fTetWild boundary (v1 fallback)", lambda: tet_boundary(mesh.vertices, mesh.faces, 1e-3, 0.02)))
    ours = rows[0]
    load = os.getloadavg()[0]
    lines = [f"## Repair: repair.watertight ({'tiny' if a.tiny else 'full'} run)", "",
             f"Input: {src}, {mesh.summary()}; 1-min load average {load:.1f} on {os.cpu_count()} cores at the end. "
             "Every result checked by `nodes/repair/checks.py` (manifold3d, trimesh closed / winding / volume, one "
             f"fan per vertex). Target: ours (auto) <= {TARGET_S:g} s on the demo mesh. CPU s = this process's CPU "
             "time (all threads): the load-independent figure on a shared machine.", "",
             "| method | wall s | CPU s | × ours (auto), CPU | faces | volume / ours | watertight checks | warnings |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['name']} | {r['s']:.2f} | {r['cpu']:.2f} | {r['cpu'] / ours['cpu']:.2f} | {r['faces']} | "
                     f"{r['volume'] / ours['volume']:.4f} | {r['verdict']} | {r['warnings']} |")
    lines.append("")
    text = "\n".join(lines)
    print(text)
    if not a.no_write and not a.tiny:
        (HERE / "results" / "repair.md").write_text(text + "\n")
    return 0 if ours["verdict"] == "pass" else 1


if __name__ == "__main__":
    raise SystemExit(main())
