"""Warp launches packed once per call and replayed per chunk.

``wp.launch`` converts every argument to its ctypes form on each call: ~80–150 µs for the compositing kernels'
~25 arguments, in Python, so under the GIL (two workers' packing does not overlap). A render splits its
compositing into ~16 tile chunks whose launches differ only in the first argument (the chunk's first tile)
and the launch size. ``Chunked`` packs a kernel's arguments once per worker (Warp's ``record_cmd``) and, per
chunk, sets those two and calls the native entry point: the same kernel, arguments and order as a plain
``wp.launch`` per chunk, so the same bytes.
"""

from __future__ import annotations

import warp as wp


class Chunked:
    """``kernel`` launched over chunks as ``kernel(first, *rest)``; ``outputs`` is one list for all workers
    or a list per worker (per-worker gradient buffers). Call it as ``run(worker, first, dim)``; a worker's
    record is made on its first chunk and used only by that worker (a record is not shared across threads)."""

    def __init__(self, kernel, rest: list, outputs: list, per_worker_outputs: bool = False, device: str = "cpu"):
        self.kernel, self.rest, self.outputs = kernel, rest, outputs
        self.per_worker, self.device = per_worker_outputs, device
        self._cmds: dict[int, wp.Launch] = {}

    def __call__(self, worker: int, first: int, dim: int) -> None:
        cmd = self._cmds.get(worker)
        if cmd is None:
            outs = self.outputs[worker] if self.per_worker else self.outputs
            cmd = wp.launch(self.kernel, dim, [first] + self.rest, outs, device=self.device, record_cmd=True)
            self._cmds[worker] = cmd
        else:
            cmd.set_param_at_index(0, first)
            cmd.set_dim(dim)
        cmd.launch()
