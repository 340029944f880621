"""Fitting: optimise Gaussians to multi-view renders (losses, regularisers, mesh attraction, density
control, the training loop) and the ``fit.gaussians`` node."""

from .._native import warp as _warp

_warp()

from . import nodes  # noqa: F401  (importing registers the ops)
from . import sdf  # noqa: F401  (fit.sdf)
from .trainer import FitConfig, FitResult, fit_gaussians, held_out_mask  # noqa: F401
