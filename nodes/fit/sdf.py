"""The ``fit.sdf`` node: a neural SDF fitted by volume rendering (NeuS formulation, NeuS2's hash-grid
encoding) on the CPU. Modules: ``sdf_hashgrid`` (encoding + the Warp kernels' autograd), ``sdf_kernels``
(Warp), ``sdf_neus`` (networks, rendering), ``sdf_trainer`` (rays, occupancy grid, losses, loop).

This module is the graph face of ``sdf_trainer.fit_sdf``; it returns the SDF as a dense ``Volume``
(quantity ``sdf``, world units, negative inside) for ``extract.marching_cubes``."""

from __future__ import annotations

from splatbridge import InputError, node
from splatbridge.artifacts import Cameras, Gaussians, RenderSet, Volume

from .sdf_trainer import SdfConfig, SdfResult, fit_sdf  # noqa: F401


@node("fit.sdf", version="3", params=SdfConfig, requires=("torch", "warp-lang", "scipy"))
def sdf(target: RenderSet, cameras: Cameras | None = None, gaussians: Gaussians | None = None, **params) -> Volume:
    """Fit a neural SDF to multi-view renders by NeuS volume rendering (logistic density of the SDF,
    unbiased weights), with an Eikonal loss, a multiresolution hash grid + small MLP and occupancy-grid
    sampling; masks (alpha) and depth are used when the RenderSet has them. Init: a sphere, or the
    Gaussians' opacity field (``init=gaussians``). Deterministic for a given seed and thread count.
    ``cameras`` defaults to the target's own cameras (``images.load`` keeps them in the RenderSet).
    The params are the fields of ``SdfConfig`` (``splatbridge describe fit.sdf`` lists them).
    """
    if cameras is None:
        if target.cameras is None:
            raise InputError("fit.sdf: no cameras: connect the 'cameras' input or give a target RenderSet that "
                             "carries its cameras (render.mesh, images.load)")
        cameras = target.cameras
    return fit_sdf(target, cameras, gaussians, SdfConfig(**params)).volume
