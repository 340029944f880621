"""The mesh-attraction query on the demo's own point motion: the tracked query against the wave-6 bounded BVH search,
in one process (issue 19). Records the means of ``--steps`` fit steps of ``fit_step.py``'s demo scene (20 k
Gaussians on the gearbox, attraction 1.0), then replays them through two MeshDistance objects, one per path,
timing each call's thread CPU (1 thread) and checking the answers against the unbounded BVH query.

    python benchmarks/support/attraction_replay.py [--steps 100]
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

import fit_step  # noqa: E402  (benchmarks/fit_step.py: the demo scene and its step)

from splatbridge.nodes.fit import attraction  # noqa: E402
from splatbridge.nodes.fit.attraction import MeshDistance  # noqa: E402
from splatbridge.nodes.render import autograd as A  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=100)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    A.set_threads(1)
    init, cams, gt, mesh = fit_step._attraction_scene(dict(fit_step.ATTRACTION))
    recorded = []
    closest = MeshDistance._closest

    def record(self, points, split):
        recorded.append(np.array(points, np.float32).reshape(-1, 3).copy())
        return closest(self, points, split)

    MeshDistance._closest = record
    attraction.PREFETCH = False
    step = fit_step._runner(init, cams, gt, fit_step._today, "before", mesh)
    for _ in range(args.steps):
        step()
    MeshDistance._closest = closest
    tracked, bounded = MeshDistance(mesh), MeshDistance(mesh)
    cpu = {"tracked": [], "bounded": []}
    asked, faces_off, bytes_off = [], 0, 0
    for i, X in enumerate(recorded):
        for name, md, on in (("tracked", tracked, True), ("bounded", bounded, False)):
            attraction.TRACK = on
            t = time.thread_time()
            q, f = md.closest(X)
            cpu[name].append(time.thread_time() - t)
            if on:
                qt, ft = q, f
                asked.append(md.asked)
        attraction.TRACK = True
        qu, fu = bounded._query(X, np.full(len(X), bounded.max_dist, np.float32))
        faces_off += int((ft != fu).sum())
        bytes_off += int((qt != qu).any(1).sum())
    warm = slice(5, None)  # the first calls query every point on both paths
    t_tr, t_bd = (1e3 * float(np.mean(cpu[k][warm])) for k in ("tracked", "bounded"))
    print(f"{args.steps} steps x {len(recorded[0])} means, {len(mesh.faces)} faces, 1 thread: tracked {t_tr:.2f} ms "
          f"CPU a call, bounded BVH (wave 6) {t_bd:.2f} ms ({t_bd / t_tr:.1f}x); points sent to the BVH a call "
          f"(median) {np.median(asked[warm]):.0f}; answers off the unbounded query: {faces_off} faces, {bytes_off} "
          f"points' bytes, of {len(recorded) * len(recorded[0])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
