"""The ``fit.sdf`` node: the graph face of ``trainer.fit_sdf``; returns the SDF as a dense ``Volume``
(quantity ``sdf``, world units, negative inside) for ``extract.marching_cubes``."""

from __future__ import annotations

from splatbridge import node
from splatbridge.artifacts import Cameras, Gaussians, RenderSet, Volume

from .trainer import SdfConfig, fit_sdf


@node("fit.sdf", version="1", params=SdfConfig, requires=("torch", "warp-lang", "scipy"))
def sdf(target: RenderSet, cameras: Cameras, gaussians: Gaussians | None = None, **params) -> Volume:
    """Fit a neural SDF to multi-view renders by NeuS volume rendering (logistic density of the SDF,
    unbiased weights), with an Eikonal loss, a multiresolution hash grid + small MLP and occupancy-grid
    sampling; masks (alpha) and depth are used when the RenderSet has them. Init: a sphere, or the
    Gaussians' opacity field (``init=gaussians``). Deterministic for a given seed and thread count.
    The params are the fields of ``SdfConfig`` (``splatbridge describe fit.sdf`` lists them).
    """
    return fit_sdf(target, cameras, gaussians, SdfConfig(**params)).volume
