"""Same inputs and thread count give the same bytes through splatbridge.gsplat (issue 19 item 5): the
backward's (image, tile) chunks go to fixed workers (render.threads.run_static), whose gradient buffers then
sum the same terms in the same order on every run."""

from __future__ import annotations

import torch

from gsplatkit import random_scene

from splatbridge.gsplat import rasterization
from splatbridge.gsplat import autograd as SA
from splatbridge.nodes.render import threads


def test_two_threads_repeat_bit_for_bit():
    s = random_scene(n=6000, n_cameras=2, width=128, height=96, seed=3)
    before = threads.get_threads()
    threads.set_threads(2)
    try:
        assert SA.get_threads() == 2  # one thread count for both rasterisers
        runs = []
        threads.parallel_log.clear()
        for _ in range(3):
            p = {k: s[k].clone().requires_grad_(True) for k in ("means", "quats", "scales", "opacities", "colors")}
            colors, alphas, _meta = rasterization(p["means"], p["quats"], p["scales"], p["opacities"], p["colors"],
                                                 s["viewmats"], s["Ks"], s["width"], s["height"])
            (colors.square().sum() + alphas.sum()).backward()
            runs.append([colors, alphas] + [p[k].grad for k in p])
        assert len(threads.parallel_log) >= 3  # the work was split over the two threads
        for other in runs[1:]:
            for a, b in zip(runs[0], other):
                assert torch.equal(a, b)
        assert float(runs[0][2].abs().sum()) > 0  # gradients flowed
    finally:
        threads.set_threads(before)
