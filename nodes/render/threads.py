"""The rasterisers' worker threads: one thread count, one long-lived pool, and the ways work is spread on it.

Warp CPU launches are single-threaded and release the GIL, so two Python threads launching kernels over
disjoint ranges run in parallel. Both rasterisers (``render.autograd`` and ``gsplat.autograd``) use this
module: the pool starts once per process (not per call) and is kept until ``set_threads`` changes the count.

- ``run_ranges(fn, ranges)``: ``fn(a, b)`` per range, the caller taking the first (per-Gaussian kernels).
- ``run_dynamic(fn, chunks, n)``: workers pull the next chunk (forward compositing: uneven tiles still end
  together; each pixel is written by one launch, so the order does not change any byte).
- ``run_static(fn, chunks, n)``: chunk i always on worker i mod n, in order (backward compositing: each
  worker's gradient buffer sums the same terms in the same order on every run: same seed and thread count
  give the same bytes).
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor

import numpy as np

_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()
_N_THREADS = max(1, min(int(os.environ.get("SPLATBRIDGE_RASTER_THREADS", os.cpu_count() or 1)), 64))

# below this many Gaussian-tile pairs one launch is cheaper than waking a second thread
MIN_PARALLEL_PAIRS = 20_000
CHUNKS_PER_THREAD = 8  # tile chunks per thread: tile cost varies more than its pair count

# CPU seconds each worker spent in the last forward/backward compositing (work balance, for benchmarks)
last_thread_cpu: dict[str, list[float]] = {"composite": [], "composite_backward": []}
# (Σ, max) of the workers' CPU seconds of the latest concurrent sections (benchmarks clear it, then read
# it); bounded, so a long-lived process that renders forever does not grow it
PARALLEL_LOG_MAX = 4096
parallel_log: deque[tuple[float, float]] = deque(maxlen=PARALLEL_LOG_MAX)


def set_threads(n: int) -> None:
    """Number of concurrent launches (default: CPU count, env SPLATBRIDGE_RASTER_THREADS), both rasterisers."""
    global _N_THREADS, _POOL
    with _POOL_LOCK:
        _N_THREADS = max(1, int(n))
        if _POOL is not None:
            _POOL.shutdown(wait=True)
            _POOL = None


def get_threads() -> int:
    return _N_THREADS


def pool() -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=_N_THREADS, thread_name_prefix="splat-raster")
        return _POOL


def split(n: int, parts: int) -> list[tuple[int, int]]:
    """[0, n) cut into up to ``parts`` contiguous, nearly equal ranges."""
    bounds = [round(n * j / parts) for j in range(parts + 1)]
    return [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def gaussian_ranges(n: int) -> list[tuple[int, int]]:
    """Ranges of a per-Gaussian kernel: one per thread, or one when n is too small to pay for a wake-up."""
    return split(n, _N_THREADS if n >= MIN_PARALLEL_PAIRS // 4 else 1)


def split_tiles(starts, ends, n: int) -> list[tuple[int, int]]:
    """Cut the tile sequence into up to ``n`` contiguous ranges of about equal listed work (numpy arrays or
    CPU tensors of per-tile range starts / ends)."""
    n_tiles = len(starts)
    if n <= 1 or n_tiles < 2:
        return [(0, n_tiles)]
    cum = np.cumsum((np.asarray(ends) - np.asarray(starts)).astype(np.float64) + 8.0)
    cuts = np.searchsorted(cum, cum[-1] * np.arange(1, n) / n).tolist()
    bounds = sorted({0, n_tiles, *[min(max(int(c), 0), n_tiles) for c in cuts]})
    return [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def _timed(fn):
    def run(*args):
        c0 = time.thread_time()
        fn(*args)
        return time.thread_time() - c0
    return run


def run_ranges(fn, ranges) -> None:
    """Run ``fn(a, b)`` for each range, concurrently on the pool when there are several."""
    if len(ranges) == 1:
        fn(*ranges[0])
        return
    futures = [pool().submit(_timed(fn), *r) for r in ranges[1:]]  # the calling thread takes the first range
    cpu = [_timed(fn)(*ranges[0])] + [f.result() for f in futures]
    parallel_log.append((sum(cpu), max(cpu)))


def _finish(futures, first, record):
    cpu = [first] + [f.result() for f in futures]
    if record:
        last_thread_cpu[record] = cpu
    if len(cpu) > 1:
        parallel_log.append((sum(cpu), max(cpu)))


def run_dynamic(fn, chunks, n_workers: int, record: str | None = None) -> None:
    """``fn(worker, a, b)`` over all chunks; ``n_workers`` threads (worker 0 = the caller) pull the next
    chunk from a shared iterator, so uneven tiles still finish together."""
    it = iter(chunks)
    lock = threading.Lock()

    def worker(j):
        c0 = time.thread_time()
        while True:
            with lock:
                r = next(it, None)
            if r is None:
                return time.thread_time() - c0
            fn(j, *r)

    futures = [pool().submit(worker, j) for j in range(1, n_workers)]
    _finish(futures, worker(0), record)


def run_static(fn, chunks, n_workers: int, record: str | None = None) -> None:
    """``fn(worker, a, b)`` with chunk i always on worker i mod n_workers, in chunk order: each worker's
    gradient buffer then sums the same terms in the same order on every run (same bytes for the same thread
    count), which a dynamic pull cannot promise. Chunks are interleaved, so the load still evens out."""

    def worker(j):
        c0 = time.thread_time()
        for r in chunks[j::n_workers]:
            fn(j, *r)
        return time.thread_time() - c0

    futures = [pool().submit(worker, j) for j in range(1, n_workers)]
    _finish(futures, worker(0), record)
