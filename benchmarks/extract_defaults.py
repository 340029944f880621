"""Defaults of cameras.orbit + extract.tsdf on CAD parts: tuned on some parts, reported on parts never tuned on.

Pipeline per part (issue 18): cad.template / a build123d solid -> cad.tessellate -> sample.poisson_disk
(100 k, seed 0) -> gaussians.from_samples -> cameras.orbit (defaults) -> extract.tsdf (defaults), scored
by evaluate.mesh's compare (200 k samples a side, seed 0) in both conventions: sample-to-sample and
point-to-surface (_p2s). Target: Chamfer-L1 <= 0.3 % of the bbox diagonal and F@0.5 % >= 0.95.

Split (fixed, written here): TUNE parts were used to choose the defaults; HELD parts were never run
before the defaults were frozen.

    python benchmarks/extract_defaults.py                 # defaults, all parts, writes the table
    python benchmarks/extract_defaults.py --parts cone --tsdf mode=3dgs --orbit width=256   # one experiment
    python benchmarks/extract_defaults.py --tiny          # seconds: 10 k samples, 8 views, 1 part
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "extract.md"
SEED = 0
TUNE = ["block_with_hole", "flanged_shaft", "torus_ring"]
HELD = ["pipe_elbow", "ball_joint", "cone", "bspline_bump", "capped_pin"]
N_SAMPLES = 100_000
N_METRIC = 200_000
TARGET_CHAMFER_REL = 0.003
TARGET_F0P5 = 0.95


def _pipe_elbow():
    """A 90° pipe elbow (outer r 10, inner r 7, bend radius 30) with two 30 mm straight legs, mm, Z-up."""
    import build123d as bd

    outer = bd.Torus(30, 10, major_angle=90) + bd.Pos(30, -15, 0) * bd.Rot(90, 0, 0) * bd.Cylinder(10, 30) \
        + bd.Pos(-15, 30, 0) * bd.Rot(0, 90, 0) * bd.Cylinder(10, 30)
    inner = bd.Torus(30, 7, major_angle=90) + bd.Pos(30, -15, 0) * bd.Rot(90, 0, 0) * bd.Cylinder(7, 30.2) \
        + bd.Pos(-15, 30, 0) * bd.Rot(0, 90, 0) * bd.Cylinder(7, 30.2)
    return outer - inner


def _ball_joint():
    """A ball (r 15) on a neck (r 6) on a round base plate (r 22, 6 thick), mm, Z-up."""
    import build123d as bd

    al = (bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN)
    return bd.Pos(0, 0, 40) * bd.Sphere(15) + bd.Cylinder(6, 40, align=al) + bd.Cylinder(22, 6, align=al)


CUSTOM = {"pipe_elbow": _pipe_elbow, "ball_joint": _ball_joint}


def part_mesh(name: str):
    from splatbridge.artifacts import CadModel
    from splatbridge.nodes.cad.tessellate import tessellate
    from splatbridge.nodes.cad.templates import TEST_PART_COLOR, build_template

    if name in CUSTOM:
        import build123d as bd

        shape = CUSTOM[name]()
        if not isinstance(shape, bd.Solid):
            solids = shape.solids()
            shape = solids[0] if len(solids) == 1 else bd.Compound(solids)
        cad = CadModel([shape], [name], [TEST_PART_COLOR], name=name, params={})
    else:
        cad = build_template(name)
    return tessellate(cad)


def part_gaussians(name: str, cache: Path, n_samples: int):
    """(mesh, gaussians) of a part, cached as PLY/NPZ under ``cache`` (same seed, same result)."""
    from splatbridge.artifacts import Gaussians, Mesh
    from splatbridge.nodes.gaussians.initialize import from_samples
    from splatbridge.nodes.sample.poisson import poisson_disk

    d = cache / f"{name}_{n_samples}"
    if (d / "done").exists():
        return Mesh.load(d / "mesh"), Gaussians.load(d / "gaussians")
    mesh = part_mesh(name)
    g = from_samples(poisson_disk(mesh, n=n_samples, seed=SEED))
    (d / "mesh").mkdir(parents=True, exist_ok=True)
    (d / "gaussians").mkdir(parents=True, exist_ok=True)
    mesh.save(d / "mesh")
    g.save(d / "gaussians")
    (d / "done").write_text("ok")
    return mesh, g


def _parse_kv(items):
    out = {}
    for it in items or []:
        k, v = it.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def run_part(name, cache, *, orbit_params, tsdf_params, n_samples, n_metric):
    from splatbridge.nodes.evaluate.mesh_metrics import compare
    from splatbridge.nodes.extract.tsdf import tsdf
    from splatbridge.nodes.cameras.orbit import orbit

    mesh, g = part_gaussians(name, cache, n_samples)
    cams = orbit(mesh, **orbit_params)
    t0 = time.perf_counter()
    out = tsdf(g, cams, **tsdf_params)
    secs = time.perf_counter() - t0
    m = compare(out.vertices, out.faces, mesh.vertices, mesh.faces, n_samples=n_metric, seed=SEED,
                tau_fractions=[0.01, 0.005])
    m.update(seconds=secs, faces=len(out.faces))
    return m


def _row(name, split, m):
    return (f"| {name} | {split} | {100 * m['chamfer_l1_rel']:.3f} | {100 * m['chamfer_l1_rel_p2s']:.3f} | "
            f"{m['fscore_0p5pct']:.4f} | {m['fscore_0p5pct_p2s']:.4f} | {m['fscore_1pct_p2s']:.4f} | "
            f"{m['normal_consistency']:.4f} | {m['faces']} | {m['seconds']:.1f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="*", default=None)
    ap.add_argument("--orbit", nargs="*", help="cameras.orbit params key=value (JSON values)")
    ap.add_argument("--tsdf", nargs="*", help="extract.tsdf params key=value (JSON values)")
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--cache", default=os.environ.get("SPLATBRIDGE_BENCH_CACHE", str(Path(tempfile.gettempdir()) / "sb_extract_defaults")))
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args(argv)
    orbit_params, tsdf_params = _parse_kv(a.orbit), _parse_kv(a.tsdf)
    n_samples, n_metric = (10_000, 20_000) if a.tiny else (N_SAMPLES, N_METRIC)
    if a.tiny:
        orbit_params.setdefault("n_views", 8)
        orbit_params.setdefault("width", 96)
        orbit_params.setdefault("height", 96)
    parts = a.parts if a.parts is not None else (["torus_ring"] if a.tiny else TUNE + HELD)
    cache = Path(a.cache)
    rows, ok = [], True
    for name in parts:
        m = run_part(name, cache, orbit_params=orbit_params, tsdf_params=tsdf_params, n_samples=n_samples,
                     n_metric=n_metric)
        split = "tune" if name in TUNE else "held-out" if name in HELD else "other"
        rows.append(_row(name, split, m))
        print(rows[-1], flush=True)
        if split == "held-out":
            ok &= m["chamfer_l1_rel_p2s"] <= TARGET_CHAMFER_REL and m["fscore_0p5pct_p2s"] >= TARGET_F0P5
    head = ("| part | split | Chamfer-L1 % diag (sample-to-sample) | Chamfer-L1 % diag (p2s) | F@0.5 % (s2s) | "
            "F@0.5 % (p2s) | F@1 % (p2s) | normal consistency | faces | extract.tsdf s |\n|---|---|---|---|---|---|---|---|---|---|")
    table = head + "\n" + "\n".join(rows)
    print(table)
    print(f"held-out parts meet the target (p2s Chamfer <= {100 * TARGET_CHAMFER_REL} %, F@0.5 % >= {TARGET_F0P5}): {ok}")
    if not a.no_write and not a.tiny and not a.orbit and not a.tsdf and a.parts is None:
        text = RESULTS.read_text() if RESULTS.exists() else ""
        marker = "## Defaults on unseen parts (issue 18)"
        head, _, rest = text.partition(marker)
        tail = rest.split("\n## ", 1)[1] if "\n## " in rest else ""
        body = (marker + "\n\n" + f"`python benchmarks/extract_defaults.py` — cameras.orbit and extract.tsdf at their "
                f"defaults; {n_samples} Poisson-disk samples -> gaussians.from_samples (seed {SEED}); metric: {n_metric} "
                f"samples a side, seed {SEED}. Tuned on {', '.join(TUNE)}; held out (never run while tuning): "
                f"{', '.join(HELD)}.\n\n" + table + "\n")
        RESULTS.write_text(head.rstrip() + "\n\n" + body + ("\n## " + tail if tail else ""))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
