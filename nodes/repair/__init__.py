"""Repair: explicit mesh clean-up ops (components, non-manifold, holes, orientation, watertight, simplify).

Extraction nodes never clean their output silently; graphs chain these ops where wanted.
"""

from .._native import pymeshlab as _pymeshlab

_pymeshlab()

from . import cleanup, simplify, watertight  # noqa: F401  (importing registers the ops)
