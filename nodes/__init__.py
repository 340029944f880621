"""Built-in methods. Each subpackage registers its ops through the `splatbridge.nodes` entry points.

Importing this package loads no native library: the groups that use Warp or pymeshlab load them from
their own ``__init__`` (``_native.py``), on the main thread at discovery.
"""

# torch's intra-op thread count is process state: the runner sets it on the main thread for a run
# (splatbridge.runner.torch_threads, SPLATBRIDGE_TORCH_THREADS, default 1); importing nodes never changes it.
