"""Reverse engineering: Efficient RANSAC primitives, B-spline patches, B-rep assembly from oriented points."""

from . import brep, nurbs, prefilter, primitives, prisms  # noqa: F401  (importing registers the ops)
