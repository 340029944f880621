"""The ``fit.gaussians`` node: the graph face of ``trainer.fit_gaussians``.

One op, one output: the node returns the fitted Gaussians. The training history (loss curve, held-out
PSNR/SSIM, timings, density events) is returned by the plain function ``fit_gaussians`` and, when
``checkpoint_dir`` is set, written there as ``history.json`` beside the checkpoints; held-out quality as a
graph value is ``render.gaussians`` -> ``evaluate.images(test_every=k)`` with the same ``k``.
"""

from __future__ import annotations

from splatbridge import node
from splatbridge.artifacts import Cameras, Gaussians, Mesh, RenderSet

from .trainer import FitConfig, fit_gaussians


# v3: 8-pixel-run compositing; v4: blocked band blurs in the loss (issue 19; the gradient's last digits differ at
# some image sizes, the same bytes at 48²-128²); v5: tracked mesh-attraction faces (the BVH's bytes except where
# the BVH misses a nearer face, ~1 answer in 10⁶); v6: the runner-up face tracked too and lapsed points refreshed
# from one box query (the unbounded BVH's answer up to ties between equally near faces); v7: the rasteriser's
# compositing exp by Estrin's scheme with fused multiply-adds (render.gaussians v3; last digits); v8: the SH
# colour's gradient by a hand-written adjoint (render.sh_adjoint; last digits at SH degree >= 1)
@node("fit.gaussians", version="8", params=FitConfig)
def fit_to_renders(gaussians: Gaussians, cameras: Cameras, target: RenderSet, mesh: Mesh | None = None,
                   **params) -> Gaussians:
    """Optimise Gaussians to multi-view target renders (L1 + D-SSIM, regularisers, density control).

    torch Adam over means, log-scales, quats, logit opacities and SH; one training view per step in a
    seeded order; held-out views (``test_every``) are never trained on. Progress reports loss and the
    latest held-out (else training) PSNR. Deterministic for a given seed. Returns unit-quaternion Gaussians
    with SH degree ``sh_degree``; mesh bindings of the input are dropped (the splats have moved).
    The params are the fields of ``FitConfig`` (``splatbridge describe fit.gaussians`` lists them).
    """
    return fit_gaussians(gaussians, cameras, target, mesh, FitConfig(**params)).gaussians
