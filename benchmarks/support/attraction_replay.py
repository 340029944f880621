"""The mesh-attraction query on the demo's own point motion, three query paths in one process (issue 19).

Records the means the demo's fit asks about (graphs/bridge.yaml's ``fitted`` node with its own params, through
``benchmarks/fit.py``'s ``_demo_inputs``: 20 k Gaussians on the gearbox's 34 k faces, Adam at lr 5e-4 of the
extent, so means move 0.01–0.08 mm a step early and ~1e-4 mm late) in three windows of steps, then replays each
window through a fresh MeshDistance per path, timing each call's thread CPU (1 thread) and checking every 10th
call against the unbounded BVH query:

- ``bounded``: the wave-6 query, a BVH search per point bounded by its last distance plus its move (TRACK off);
- ``one face``: wave 7's tracked query, the nearest face alone, lapsed points refreshed by a BVH descent;
- ``today``: the runner-up face tracked too, lapsed points refreshed from one box query.

    python benchmarks/support/attraction_replay.py [--iterations 1000]

Before this replay existed in this form, it recorded ``fit_step.py``'s scene, whose learning rate (1.6e-4 mm, not
scaled by the extent) moved means ~100x less than the demo's fit does: it reported 145 BVH points a call where the
demo's fit sends 1 600–8 300 with one tracked face.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import fit as fit_bench  # noqa: E402  (benchmarks/fit.py: the demo's fit inputs)

from splatbridge.nodes.fit import attraction  # noqa: E402
from splatbridge.nodes.fit.attraction import MeshDistance  # noqa: E402
from splatbridge.nodes.fit.trainer import fit_gaussians  # noqa: E402
from splatbridge.nodes.render import autograd as A  # noqa: E402

WINDOWS = ((0, 100), (500, 560), (900, 960))  # calls replayed (fit steps - 1); the first 5 of each are warm-up
PATHS = {"bounded": dict(TRACK=False, SECOND=False, BOX_REFRESH=False),
         "one face": dict(TRACK=True, SECOND=False, BOX_REFRESH=False),
         "today": dict(TRACK=True, SECOND=True, BOX_REFRESH=True)}
WARM = 5


def _record(iterations: int):
    """The points of every attraction query of the demo's fit (its first ``iterations`` steps)."""
    torch.set_num_threads(1)
    A.set_threads(2)
    init, cams, gt, mesh, cfg, _ = fit_bench._demo_inputs(None)
    recorded = []
    closest = MeshDistance._closest

    def record(self, points, split):
        recorded.append(np.array(points, np.float32).reshape(-1, 3).copy())
        return closest(self, points, split)

    MeshDistance._closest = record
    try:
        fit_gaussians(init, cams, gt, mesh, cfg.model_copy(update={"iterations": iterations}))
    finally:
        MeshDistance._closest = closest
    return recorded, mesh


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--iterations", type=int, default=WINDOWS[-1][1])
    args = ap.parse_args(argv)
    recorded, mesh = _record(args.iterations)
    A.set_threads(1)
    saved = {k: getattr(attraction, k) for k in PATHS["today"]}
    reference = MeshDistance(mesh)
    print(f"{len(recorded)} queries recorded, {len(mesh.faces)} faces; 1 thread, CPU ms per call (mean after "
          f"{WARM} warm-up calls), points sent to the BVH / refreshed per call, answers off the unbounded query")
    try:
        for a, b in WINDOWS:
            seq = recorded[a:b]
            if len(seq) <= WARM:
                continue
            for name, flags in PATHS.items():
                for k, v in flags.items():
                    setattr(attraction, k, v)
                md = MeshDistance(mesh)
                cpu, asked, faces_off, d_off = [], [], 0, 0.0
                for i, X in enumerate(seq):
                    t = time.thread_time()
                    q, f = md.closest(X)
                    if i >= WARM:
                        cpu.append(time.thread_time() - t)
                        asked.append(md.asked)
                    if i % 10 == 0:
                        q0, f0 = reference._query(X, np.full(len(X), reference.max_dist, np.float32))
                        faces_off += int((f0 != f).sum())
                        d_off = max(d_off, float(np.abs(np.linalg.norm(X - q, axis=1)
                                                        - np.linalg.norm(X - q0, axis=1)).max()))
                print(f"  steps {a + 1}-{b} ({len(X)} means), {name:8s}: {1e3 * np.mean(cpu):6.2f} ms, "
                      f"{np.mean(asked):6.0f} points to the BVH, {faces_off} of {len(seq[::10]) * len(X)} checked "
                      f"answers on another face, max |d - d_BVH| {d_off:.1e}", flush=True)
    finally:
        for k, v in saved.items():
            setattr(attraction, k, v)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
