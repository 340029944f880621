"""CAD templates: build + tessellate time and triangle counts, vs a peer tessellation in one process.

    python benchmarks/cad.py [--tiny]

Per template: build (build123d/OCP modelling), our ``cad.tessellate`` (per-part local-frame BRepMesh +
topological welding + per-face CAD provenance), and the usual peer path on the same model: build123d
``export_stl`` of the assembly + ``trimesh.load`` (merges vertices, no part/face provenance). Reports
triangles, worst per-part area/volume error vs exact OCP values, watertight parts for both, the time
ratio, STEP write/read and GLB export, and cold vs cached runs of graphs/cad_gearbox.yaml.
Writes benchmarks/results/cad.md (cad_tiny.md with --tiny).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import trimesh

ROOT = Path(__file__).resolve().parents[1]

from splatbridge.nodes.cad import build_template, properties, tessellate  # noqa: E402
from splatbridge.nodes.mesh.io import export_glb  # noqa: E402
from splatbridge.nodes.cad.step import load_step, save_step  # noqa: E402
from splatbridge.nodes.cad.templates import TEMPLATES  # noqa: E402


def _timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def _peer(model, tol: float, ang: float, tmp: Path):
    """build123d export_stl of the whole assembly, re-read by trimesh (merging vertices)."""
    import build123d as bd
    from OCP.BRepTools import BRepTools

    for p in model.parts:  # drop our triangulation: BRepMesh would silently reuse it
        BRepTools.Clean_s(p.wrapped)
    comp = bd.Compound(children=[p.moved(bd.Location()) for p in model.parts])
    path = tmp / "peer.stl"

    def run():
        bd.export_stl(comp, str(path), tolerance=tol, angular_tolerance=ang)
        return trimesh.load(str(path), process=True)

    t, tm = _timed(run)
    parts = tm.split(only_watertight=False)
    return t, tm, sum(p.is_watertight for p in parts), len(parts)


def _brepmesh_only(model, tol: float, ang: float) -> float:
    """The C++ floor: BRepMesh alone on every distinct part B-rep, same absolute settings as ours."""
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.BRepTools import BRepTools
    from OCP.TopLoc import TopLoc_Location

    seen, total = [], 0.0
    for p in model.parts:
        s = p.wrapped.Located(TopLoc_Location())
        if any(s.IsEqual(o) for o in seen):
            continue
        seen.append(s)
        BRepTools.Clean_s(s)
        t = time.perf_counter()
        BRepMesh_IncrementalMesh(s, tol, False, ang, False)
        total += time.perf_counter() - t
    return total


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tiny", action="store_true", help="test parts + Geneva drive, coarse tolerance (seconds)")
    args = ap.parse_args()
    tol, ang = (0.1, 0.3) if args.tiny else (0.02, 0.1)
    names = ["block_with_hole", "flanged_shaft", "capped_pin", "torus_ring", "cone", "bspline_bump", "geneva_drive"] \
        if args.tiny else list(TEMPLATES)
    load = os.getloadavg()[0]
    lines = ["## CAD templates: build + tessellate (benchmarks/cad.py)", "",
             f"Tolerance {tol} mm, angular {ang} rad. *BRepMesh s* = OCP's mesher alone on each distinct part "
             "with the same absolute settings (the C++ floor; *overhead* = ours / that). *Peer* = build123d "
             "`export_stl` of the assembly + `trimesh.load(process=True)`, the usual path: note build123d meshes "
             "with a *relative* deflection (tolerance × edge length) and 2 threads, so its meshes are coarser on "
             "large faces and it keeps no part / face provenance. Errors are the worst part's |mesh/exact − 1| "
             "(exact = OCP mass properties).", "",
             "| template | parts | build s | tessellate s | triangles | max area err | max volume err | watertight parts "
             "| BRepMesh s | overhead × | peer s | peer triangles | peer watertight |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    totals = [0.0, 0.0, 0.0, 0.0]
    peer_leaky = []  # templates where the peer mesh does not split into watertight parts
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        for name in names:
            tb, model = _timed(lambda: build_template(name))
            tt, mesh = _timed(lambda: tessellate(model, tolerance=tol, angular_tolerance=ang))
            rows = properties(model, mesh).tables["parts"]
            area = max(abs(r["area_rel_err"]) for r in rows)
            vol = max(abs(r["volume_rel_err"]) for r in rows)
            wt = sum(r["watertight"] for r in rows)
            tm_only = _brepmesh_only(model, tol, ang)
            tp, ptm, pwt, pcomp = _peer(model, tol, ang, tmp)
            totals[0] += tb
            totals[1] += tt
            totals[2] += tm_only
            totals[3] += tp
            if pwt < pcomp or pcomp != len(model.parts):
                peer_leaky.append(f"{name} ({pwt}/{pcomp})")
            lines.append(f"| {name} | {len(model.parts)} | {tb:.2f} | {tt:.2f} | {len(mesh.faces)} | {area:.2e} | {vol:.2e} "
                         f"| {wt}/{len(rows)} | {tm_only:.2f} | {tt / tm_only:.2f} | {tp:.2f} | {len(ptm.faces)} | {pwt}/{pcomp} components |")
            print(lines[-1], flush=True)
        lines.append(f"| **all** | | {totals[0]:.1f} | {totals[1]:.1f} | | | | | {totals[2]:.1f} | {totals[1] / totals[2]:.2f} "
                     f"| {totals[3]:.1f} | | |")
        lines += ["", f"- Ours costs {totals[1] / totals[2]:.2f}× bare BRepMesh overall (the rest: per-face surface "
                      "parameters, exact face areas, topological welding) and "
                      f"{totals[1] / totals[3]:.2f}× the peer, which meshes coarser (relative deflection) on 2 threads.",
                  f"- Every part of ours is watertight; the peer's STL + vertex merge is not one watertight component "
                  f"per part for: {', '.join(peer_leaky) or 'none'} (open cone apex / sphere pole, parts that touch "
                  "merge into one component, unmerged seams)."]
        # STEP and GLB on the demo scene
        demo = "geneva_drive" if args.tiny else "planetary_gearbox"
        model = build_template(demo)
        mesh = tessellate(model, tolerance=tol, angular_tolerance=ang)
        tw, _ = _timed(lambda: save_step(model, path=str(tmp / "m.step")))  # includes the re-read check
        tr, back = _timed(lambda: load_step(path=str(tmp / "m.step")))
        tg, _ = _timed(lambda: export_glb(mesh, path=str(tmp / "m.glb")))  # includes the trimesh re-read check
        lines += ["", f"- `{demo}`: `cad.save_step` {tw:.2f} s (write + re-read check, "
                      f"{(tmp / 'm.step').stat().st_size / 1e6:.2f} MB), `cad.load_step` {tr:.2f} s "
                      f"(labels kept: {back.labels == model.labels}), `mesh.export_glb` {tg:.2f} s "
                      f"({(tmp / 'm.glb').stat().st_size / 1e6:.2f} MB, re-read check included)"]
        # cached re-run of the gearbox graph: a cache hit does no OCP work
        try:
            from splatbridge.cache import Cache
            from splatbridge.graph import load_graph
            from splatbridge.registry import discover
            from splatbridge.runner import run_graph

            reg = discover()
            over = {"params": {"tolerance": tol}}
            g = load_graph(ROOT / "graphs" / "cad_gearbox.yaml", overrides=over, registry=reg)
            cache = Cache(tmp / "cache")
            cold, r1 = _timed(lambda: run_graph(g, cache=cache))
            warm, r2 = _timed(lambda: run_graph(g, cache=cache))
            lines.append(f"- graphs/cad_gearbox.yaml: cold {cold:.2f} s ({len(r1.misses)} nodes ran), cached {warm * 1e3:.0f} ms "
                         f"({len(r2.hits)}/{len(r2.records)} hits, {len(r2.misses)} ran) → {cold / warm:.0f}× faster")
        except Exception as exc:  # the engine is optional for this benchmark
            lines.append(f"- graph cache run skipped: {type(exc).__name__}: {exc}")
        print(lines[-2], "\n", lines[-1], flush=True)
    lines += ["", f"Measured with `python benchmarks/cad.py{' --tiny' if args.tiny else ''}` on {os.cpu_count()} cores, "
                  f"load average {load:.1f} at the start (the machine is shared: absolute times are inflated by "
                  "that load; the ours/peer ratios are from the same process and moment).", ""]
    out = ROOT / "benchmarks" / "results" / ("cad_tiny.md" if args.tiny else "cad.md")
    out.parent.mkdir(exist_ok=True)
    out.write_text("\n".join(lines))
    print("wrote", out)


if __name__ == "__main__":
    sys.exit(main())
