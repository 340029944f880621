"""Warnings a node raises while it runs: kept with the node (run.json, its cache manifest) and still logged.

Readers that drop or repair an element warn with counts (docs/errors.md); this makes those warnings part
of the node's record, so a cache hit replays them instead of hiding them. Capture is per thread: nodes
run in worker threads, and `warnings.catch_warnings` swaps process-wide state, so it is not used.
Python's warning filters still apply: a warning the filters suppress (for example the "default" action's
once-per-location rule) is neither logged nor captured.
"""
from __future__ import annotations

import contextlib
import threading
import warnings

_local = threading.local()
_lock = threading.Lock()
_original = None


def _show(message, category, filename, lineno, file=None, line=None):
    sink = getattr(_local, "sink", None)
    if sink is not None:
        sink.append(f"{category.__name__}: {message}")
    _original(message, category, filename, lineno, file, line)


def install() -> None:
    """Route `warnings.showwarning` through the per-thread sink (idempotent; call from the main thread)."""
    global _original
    with _lock:
        if warnings.showwarning is not _show:  # not yet, or replaced since (warnings.catch_warnings restores it)
            _original = warnings.showwarning
            warnings.showwarning = _show


@contextlib.contextmanager
def capture():
    """Collect, as 'Category: message' strings, the warnings shown on this thread inside the block
    (after `install()`, which `run_graph` calls on its own thread)."""
    caught: list[str] = []
    previous = getattr(_local, "sink", None)
    _local.sink = caught
    try:
        yield caught
    finally:
        _local.sink = previous
