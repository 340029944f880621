"""Evaluation: image metrics, mesh metrics against CAD ground truth, primitive-fit metrics."""

from .._native import pymeshlab as _pymeshlab, warp as _warp

_warp()
_pymeshlab()

from . import image_metrics, mesh_metrics, primitive_metrics, sample_metrics  # noqa: F401  (importing registers the ops)
