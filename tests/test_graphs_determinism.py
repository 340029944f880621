"""Every shipped graph at its tiny params, run twice in two fresh processes and caches: same key and digest
for every node (issue 15), and the first run's outputs meet a quality bound (issue 16 item 7): one run
serves both checks. A file of its own so pytest-xdist's --dist loadfile can give it a worker."""

import json
import math

import pytest

from splatbridge.graph import load_graph
from splatbridge.registry import get_registry
from test_graphs import GRAPHS, TINY, _run_fresh

# Quality bounds at TINY size, loose enough for 4-6 views of 48 px and 10-20 fit iterations, tight enough
# that a black render, an empty or misplaced mesh or a NaN fails. Measured at TINY (2026-12-17):
# quickstart PSNR 13.2 dB, Chamfer-L1 p2s 0.8 % of the diagonal, 2000 Gaussians from n=2000.
# textured_asset: the crate's texture lost (grey, as before issue 23) scores 8.7 dB; measured at TINY: score
# 17.4 dB since mesh.load v3 (the crate's texture has no baseColorFactor: factor 1, not trimesh's 0.4 grey,
# so the crate is 2.5x brighter than before and every error 2.5x larger; v2 gave 27.5 dB)
PSNR_FLOOR_DB = {"quickstart": 12.0, "textured_asset": 15.0}  # evaluate.images "psnr"; others: DEFAULT_PSNR_FLOOR_DB
DEFAULT_PSNR_FLOOR_DB = 10.0  # a black image against these targets scores about 9-10 dB
CHAMFER_REL_CEILING = {"quickstart": 0.02, "bridge": 0.1, "sdf": 0.1}  # sdf: 30 NeuS steps at 32² give 7.3 %  # evaluate.mesh "chamfer_l1_rel_p2s"
DEFAULT_CHAMFER_REL_CEILING = 0.05  # of the reference bbox diagonal
FIT_IMPROVES: dict = {}  # graph -> (before, after) evaluate.images outputs on the same target: PSNR must rise
COUNTS = {"quickstart": {"splats": 2000}}  # Gaussians in a PLY output: one per sample


def _metrics(run_dir, out: str) -> dict:
    return json.loads((run_dir / "outputs" / out / "metrics.json").read_text())["values"]


def _quality_problems(name: str, run_dir) -> list[str]:
    g = load_graph(GRAPHS[name], overrides=TINY.get(name), registry=get_registry())
    problems = []
    for out in g.outputs:
        files = list((run_dir / "outputs" / out).iterdir())
        if not files:
            problems.append(f"output {out} wrote nothing")
            continue
        op = g.nodes[out].spec.op
        if not (run_dir / "outputs" / out / "metrics.json").exists():
            continue
        values = _metrics(run_dir, out)
        nan = [k for k, v in values.items() if isinstance(v, float) and math.isnan(v)]
        if nan:
            problems.append(f"{out} ({op}): NaN in {nan}")
        if op == "evaluate.images":
            floor = PSNR_FLOOR_DB.get(name, DEFAULT_PSNR_FLOOR_DB)
            if not values["psnr"] >= floor:
                problems.append(f"{out}: PSNR {values['psnr']:.2f} dB < {floor} dB")
        if op == "evaluate.mesh":
            ceiling = CHAMFER_REL_CEILING.get(name, DEFAULT_CHAMFER_REL_CEILING)
            if not values["chamfer_l1_rel_p2s"] <= ceiling:
                problems.append(f"{out}: Chamfer-L1 (p2s) {values['chamfer_l1_rel_p2s']:.4f} of the diagonal > {ceiling}")
    if name in FIT_IMPROVES:
        before, after = (_metrics(run_dir, o)["psnr"] for o in FIT_IMPROVES[name])
        if not after > before:
            problems.append(f"fitting did not improve PSNR: {before:.2f} -> {after:.2f} dB")
    for out, n in COUNTS.get(name, {}).items():
        from plyfile import PlyData

        got = len(PlyData.read(str(next((run_dir / "outputs" / out).glob("*.ply"))))["vertex"])
        if got != n:
            problems.append(f"{out}: {got} Gaussians, expected {n}")
    return problems


@pytest.mark.parametrize("name", sorted(GRAPHS))
def test_graph_runs_tiny_deterministically(name, tmp_path):
    """Same graph, same params, two fresh processes and caches: same key and same digest for every node;
    the first run's outputs meet the graph's quality bounds."""
    first = _run_fresh(name, tmp_path / "1")
    failed = {n: r[4] for n, r in first.items() if r[2] != "ok"}
    assert not failed, f"{name}: nodes failed: {failed}"
    assert not any(r[3] for r in first.values()), "a fresh cache gave a hit"
    problems = _quality_problems(name, tmp_path / "1" / "run")
    assert not problems, f"{name}: " + "; ".join(problems)
    second = _run_fresh(name, tmp_path / "2")
    assert list(second) == list(first)
    differ = {n: ("key" if first[n][0] != second[n][0] else "digest") for n in first
              if first[n][:2] != second[n][:2]}
    assert not differ, f"{name}: nodes whose result differs between two fresh processes: {differ}"
