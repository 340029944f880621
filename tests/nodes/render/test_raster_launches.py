"""render.launches: recorded chunk launches give the bytes of one plain ``wp.launch`` per chunk, and pack once
per worker."""

from __future__ import annotations

import torch
import warp as wp

import splatbridge.nodes.render.autograd as A
import splatbridge.nodes.render.reference as R
from splatbridge.nodes.render import launches

ARGS = ("means", "log_scales", "quats", "logit_opacities", "sh")
W, H = 160, 128


def _render_and_grads():
    s = R.random_scene(1500, sh_degree=1, seed=11, scale_range=(-3.5, -2.0))
    w2c = R.look_at_w2c((0.3, -0.2, -0.5), (0.0, 0.0, 4.0), up=(0, -1, 0))
    K = R.intrinsics_from_fov(W, H, 60.0)
    params = [s[k].clone().requires_grad_(True) for k in ARGS]
    acc = torch.zeros(len(s["means"]))
    o = A.rasterize(*params, w2c, K, W, H, absgrad_accum=acc)
    (o["rgb"].square().sum() + o["depth"].sum() + o["alpha"].sum()).backward()
    return [o[k] for k in ("rgb", "alpha", "depth", "median_depth", "normal", "part_id")] + \
        [p.grad for p in params] + [acc]


def test_recorded_chunk_launches_equal_plain_launches(monkeypatch):
    A.set_threads(2)
    monkeypatch.setattr(A, "_MIN_PARALLEL_PAIRS", 100)  # several chunks on a test-sized scene
    records, chunks = [], []
    launch, call = wp.launch, launches.Chunked.__call__

    def counting_launch(kernel, *a, **k):
        if k.get("record_cmd"):
            records.append(kernel.key)
        return launch(kernel, *a, **k)

    def counting_call(self, worker, first, dim):
        chunks.append(self.kernel.key)
        return call(self, worker, first, dim)

    monkeypatch.setattr(wp, "launch", counting_launch)
    monkeypatch.setattr(launches.Chunked, "__call__", counting_call)
    recorded = _render_and_grads()
    for key in ("composite", "composite_backward"):
        assert chunks.count(key) >= 4, f"{key}: the scene must split into several chunks ({chunks.count(key)})"
        assert records.count(key) <= 2, f"{key}: packed {records.count(key)} times, once per worker expected"

    def plain(self, worker, first, dim):  # what autograd did before: one full launch per chunk
        outs = self.outputs[worker] if self.per_worker else self.outputs
        launch(self.kernel, dim, [first] + self.rest, outs, device=self.device)

    monkeypatch.setattr(launches.Chunked, "__call__", plain)
    for got, want in zip(recorded, _render_and_grads()):
        assert torch.equal(got, want)
    assert float(recorded[1].detach().amax()) > 0.5  # the scene covers the image: the chunks had pixels to write
