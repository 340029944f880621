"""Native libraries that must be loaded on the main thread, each loaded by the op groups that use it.

Registry discovery (and a run's imports of its nodes) happens on the main thread, before any worker
thread exists; a group whose ops use a native library calls the loader here from its ``__init__``, so a
broken wheel marks only those groups as broken. tests/engine/test_native_threads.py guards the rule.
"""

from __future__ import annotations

import os

_warp_ready = False


def warp() -> None:
    """Import and initialise Warp now, quietly: it prints a banner, and from C a 'no CUDA driver' line on
    CPU machines; keep the CLI's output clean. Idempotent."""
    global _warp_ready
    import warp as wp

    if _warp_ready:
        return
    wp.config.quiet = True
    wp.config.log_level = wp.LOG_ERROR
    saved, null = os.dup(2), os.open(os.devnull, os.O_WRONLY)  # init now, the native line muted
    try:
        os.dup2(null, 2)
        wp.init()
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)
    _warp_ready = True


def pymeshlab() -> None:
    """Import pymeshlab. It must be loaded in the main thread before any worker thread exists: when it is
    first imported inside a worker thread (nodes run on the runner's thread pool) after the rasteriser has
    run there, the process aborts at exit with heap corruption ("malloc_consolidate(): unaligned fastbin
    chunk")."""
    import pymeshlab as _pymeshlab  # noqa: F401
