"""Rendering: the Warp splat rasteriser (render.gaussians) and the ground-truth mesh renderer."""

from .._native import warp as _warp

_warp()

from . import images, mesh_render, nodes, parts  # noqa: F401  (importing registers the ops)
