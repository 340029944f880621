"""Cheap nodes for engine tests (registered through SPLATBRIDGE_PLUGINS=chain_nodes)."""

import os
import time
from typing import Annotated

from pydantic import Field

from splatbridge import InputPath, node
from splatbridge.artifacts import Mesh, Metrics

CALLS_FILE = os.environ.get("CHAIN_CALLS_FILE")


def _log(name):
    if CALLS_FILE:
        with open(CALLS_FILE, "a") as f:
            f.write(name + "\n")


@node("test.const", version="1")
def const(*, value: float = 1.0) -> Metrics:
    """A constant."""
    _log("const")
    return Metrics({"value": value})


@node("test.add", version="1")
def add(a: Metrics, *, k: Annotated[float, Field(description="added")] = 1.0, tag: str = "") -> Metrics:
    """a + k."""
    _log(f"add{tag}")
    return Metrics({"value": a["value"] + k})


@node("test.sum", version="1")
def sum_(a: Metrics, b: Metrics | None = None) -> Metrics:
    """a + b."""
    _log("sum")
    return Metrics({"value": a["value"] + (b["value"] if b is not None else 0.0)})


@node("test.clamp", version="1")
def clamp(a: Metrics, *, hi: float = 100.0) -> Metrics:
    """min(a, hi): changing hi above a re-runs this node but gives an identical output (early cutoff)."""
    _log("clamp")
    return Metrics({"value": min(a["value"], hi)})


@node("test.sleep", version="1")
def sleep(a: Metrics, *, seconds: Annotated[float, Field(ge=0)] = 0.2, tag: str = "") -> Metrics:
    """Sleeps (to show parallel execution)."""
    _log(f"sleep{tag}")
    time.sleep(seconds)
    return a


@node("test.fail", version="1")
def fail(a: Metrics, *, message: str = "boom") -> Metrics:
    """Always raises."""
    raise RuntimeError(message)


@node("test.count", version="1")
def count(*, n: Annotated[int, Field(gt=0)] = 3) -> Mesh:
    """A mesh with n triangles (for a type-mismatch fixture)."""
    import numpy as np

    v = np.random.default_rng(0).random((n + 2, 3))
    f = np.stack([np.zeros(n, int), np.arange(1, n + 1), np.arange(2, n + 2)], 1)
    return Mesh(v, f)


@node("test.read_value", version="1")
def read_value(*, path: InputPath) -> Metrics:
    """A number read from a text file (its content enters the cache key)."""
    _log("read_value")
    return Metrics({"value": float(open(path).read())})


@node("test.export", version="1", always_run=True)
def export(a: Metrics, *, path: str) -> Metrics:
    """Writes a to path (a side effect: runs every time)."""
    _log("export")
    open(path, "w").write(str(a["value"]))
    return a


@node("test.warn", version="1")
def warn(a: Metrics, *, dropped: int = 3) -> Metrics:
    """Drops `dropped` elements and says so, as the readers do (a warning with counts)."""
    import warnings

    warnings.warn(f"test.warn: dropped {dropped} elements", UserWarning, stacklevel=2)
    return Metrics({"value": a["value"] - dropped})
