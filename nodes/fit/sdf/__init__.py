"""fit.sdf: a neural SDF fitted by volume rendering (NeuS formulation, NeuS2's hash-grid encoding) on the
CPU: ``hashgrid`` (encoding + Warp kernels' autograd), ``kernels`` (Warp), ``neus`` (networks, rendering),
``trainer`` (rays, occupancy grid, losses, loop), ``nodes`` (the op)."""

from . import nodes  # noqa: F401  (importing registers the op)
from .trainer import SdfConfig, SdfResult, fit_sdf  # noqa: F401
