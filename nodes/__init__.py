"""Built-in methods. Each subpackage registers its ops through the `splatbridge.nodes` entry points."""

import os as _os

try:  # Warp prints a banner, and from C a 'no CUDA driver' line on CPU machines; keep the CLI's output clean
    import warp as _wp

    _wp.config.quiet = True
    _wp.config.log_level = _wp.LOG_ERROR
    _saved, _null = _os.dup(2), _os.open(_os.devnull, _os.O_WRONLY)  # init now, the native line muted
    try:
        _os.dup2(_null, 2)
        _wp.init()
    finally:
        _os.dup2(_saved, 2)
        _os.close(_saved)
        _os.close(_null)
except ImportError:  # pragma: no cover
    pass

# pymeshlab must be loaded in the main thread before any worker thread exists: when it is first
# imported inside a worker thread (nodes run on the runner's thread pool) after the rasteriser has run
# there, the process aborts at exit with heap corruption ("malloc_consolidate(): unaligned fastbin
# chunk"). Loading it here, at registry discovery, avoids that. tests/engine/test_native_threads.py guards it.
import pymeshlab as _pymeshlab  # noqa: E402,F401

# torch's intra-op thread count is process state: the runner sets it on the main thread for a run
# (splatbridge.runner.torch_threads, SPLATBRIDGE_TORCH_THREADS, default 1); importing nodes never changes it.
