"""The ``fit.gaussians`` node: the graph face of ``trainer.fit_gaussians``.

One op, one output: the node returns the fitted Gaussians. The training history (loss curve, held-out
PSNR/SSIM, timings, density events) is returned by the plain function ``fit_gaussians`` and, when
``checkpoint_dir`` is set, written there as ``history.json`` beside the checkpoints; held-out quality as a
graph value is ``render.gaussians`` -> ``evaluate.images(test_every=k)`` with the same ``k``.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from splatbridge import node
from splatbridge.artifacts import Cameras, Gaussians, Mesh, RenderSet

from .density import DensityConfig
from .trainer import FitConfig, fit_gaussians

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


@node("fit.gaussians", version="1")
def fit_to_renders(
    gaussians: Gaussians, cameras: Cameras, target: RenderSet, mesh: Mesh | None = None, *,
    iterations: Annotated[int, Field(gt=0, description="optimiser steps, one training view each")] = 1000,
    lr_means: Annotated[float, Field(gt=0, description="initial position lr, as a fraction of the extent (half the "
                                     "object's bbox diagonal); decays exponentially to lr_means_final")] = 5e-4,
    lr_means_final: Annotated[float, Field(gt=0, description="final position lr, fraction of the extent")] = 5e-6,
    lr_log_scales: Annotated[float, Field(gt=0, description="lr of the log standard deviations")] = 5e-3,
    lr_quats: Annotated[float, Field(gt=0, description="lr of the (unnormalised) wxyz quaternions")] = 1e-3,
    lr_opacity: Annotated[float, Field(gt=0, description="lr of the logit opacities")] = 2.5e-2,
    lr_sh: Annotated[float, Field(gt=0, description="lr of the SH DC term; higher bands use lr_sh / 20")] = 1e-2,
    lambda_dssim: Annotated[float, Field(ge=0, le=1, description="weight of D-SSIM against L1 (3DGS: 0.2)")] = 0.2,
    sh_degree: Annotated[int | None, Field(ge=0, le=3, description="SH degree of the result; None = the input's")] = None,
    sh_increase_every: Annotated[int, Field(ge=0, description="raise the active SH degree by one every this many "
                                            "steps, starting at 0 (0 = full degree from the start)")] = 250,
    mesh_attraction: Annotated[float, Field(ge=0, description="weight of mean distance of the means to 'mesh' "
                                            "over its bbox diagonal (needs the mesh input); 2-5 keeps splats on the surface")] = 0.0,
    flatness: Annotated[float, Field(ge=0, description="weight of the mean smallest scale over the extent")] = 0.0,
    max_normal_scale: Annotated[float, Field(ge=0, description="clamp the smallest scale to this fraction of "
                                             "the extent after each step (0 = off)")] = 0.0,
    opacity_entropy: Annotated[float, Field(ge=0, description="weight of the opacities' binary entropy")] = 0.0,
    depth_normal: Annotated[float, Field(ge=0, description="weight of 2DGS depth-normal consistency "
                                         "(rendered normal vs normal of the rendered depth)")] = 0.0,
    depth_normal_from: Annotated[int, Field(ge=0, description="first step with depth-normal consistency")] = 0,
    mode: Annotated[Literal["3dgs", "surfel"], Field(description="3dgs = ellipsoids; surfel = 2DGS disks "
                                                   "(ray-splat intersection depth, disk normals)")] = "3dgs",
    distortion: Annotated[float, Field(ge=0, description="weight of the 2DGS depth distortion Σ wᵢwⱼ(zᵢ−zⱼ)² "
                                       "over extent² (surfel mode only; 2DGS schedule: from 10 % of the steps)")] = 0.0,
    distortion_from: Annotated[int, Field(ge=0, description="first step with the distortion loss")] = 0,
    densify: Annotated[bool, Field(description="adaptive density control (clone / split / prune)")] = True,
    densify_from: Annotated[int, Field(ge=0, description="first densification step")] = 100,
    densify_until: Annotated[int, Field(ge=0, description="last densification step (0 = iterations // 2)")] = 0,
    densify_every: Annotated[int, Field(gt=0, description="steps between densifications")] = 100,
    grad_threshold: Annotated[float, Field(gt=0, description="clone/split when the mean view-space gradient "
                                           "(NDC units, as INRIA) exceeds this")] = 2e-4,
    percent_dense: Annotated[float, Field(gt=0, description="Gaussians larger than this fraction of the extent "
                                          "are split, smaller ones cloned")] = 0.03,
    prune_opacity: Annotated[float, Field(ge=0, lt=1, description="prune below this opacity")] = 0.005,
    prune_opacity_mesh: Annotated[float, Field(ge=0, lt=1, description="prune threshold for Gaussians initialised "
                                               "on the mesh (keeps thin parts)")] = 0.001,
    prune_scale: Annotated[float, Field(gt=0, description="prune when the largest scale exceeds this fraction of "
                                        "the extent")] = 0.3,
    prune_screen_px: Annotated[int, Field(ge=0, description="prune when the screen radius exceeds this (0 = off)")] = 0,
    max_count: Annotated[int, Field(gt=0, description="densification never grows N beyond this")] = 1_000_000,
    opacity_reset_every: Annotated[int, Field(ge=0, description="reset opacities to <= 0.01 every this many "
                                              "steps while densifying (0 = off)")] = 0,
    test_every: Annotated[int, Field(ge=0, description="hold out cameras i % test_every == 0 (never trained "
                                     "on); 0 = train on all")] = 0,
    eval_every: Annotated[int, Field(ge=0, description="held-out evaluation period in steps (0 = at the end)")] = 0,
    checkpoint_every: Annotated[int, Field(ge=0, description="write a checkpoint every this many steps "
                                           "(needs checkpoint_dir)")] = 0,
    checkpoint_dir: Annotated[str | None, Field(description="directory for step_NNNNNN.ply, final.ply and "
                                                "history.json (atomic writes); None = none")] = None,
    background: Annotated[list[float], Field(min_length=3, max_length=3, description="RGB in [0, 1] the "
                                             "target was rendered over")] = [0.0, 0.0, 0.0],
    from_mesh: Annotated[bool | None, Field(description="the input Gaussians were initialised on the mesh (lower "
                                            "prune threshold); None = when 'mesh' is given or they are bound")] = None,
    seed: int = 0,
) -> Gaussians:
    """Optimise Gaussians to multi-view target renders (L1 + D-SSIM, regularisers, density control).

    torch Adam over means, log-scales, quats, logit opacities and SH; one training view per step in a
    seeded order; held-out views (``test_every``) are never trained on. Progress reports loss and the
    latest held-out (else training) PSNR. Deterministic for a given seed. Returns unit-quaternion Gaussians
    with SH degree ``sh_degree``; mesh bindings of the input are dropped (the splats have moved).
    """
    density = DensityConfig(grad_threshold=grad_threshold, percent_dense=percent_dense, prune_opacity=prune_opacity,
                            prune_opacity_mesh=prune_opacity_mesh, prune_scale=prune_scale,
                            prune_screen_px=prune_screen_px, max_count=max_count)
    cfg = FitConfig(
        iterations=iterations, lr_means=lr_means, lr_means_final=lr_means_final, lr_log_scales=lr_log_scales,
        lr_quats=lr_quats, lr_opacity=lr_opacity, lr_sh=lr_sh, lambda_dssim=lambda_dssim, sh_degree=sh_degree,
        sh_increase_every=sh_increase_every, mesh_attraction=mesh_attraction, flatness=flatness,
        max_normal_scale=max_normal_scale, opacity_entropy=opacity_entropy, depth_normal=depth_normal,
        depth_normal_from=depth_normal_from, mode=mode, distortion=distortion, distortion_from=distortion_from,
        densify=densify, densify_from=densify_from,
        densify_until=densify_until, densify_every=densify_every, density=density,
        opacity_reset_every=opacity_reset_every, test_every=test_every, eval_every=eval_every,
        checkpoint_every=checkpoint_every, checkpoint_dir=checkpoint_dir, background=tuple(background),
        from_mesh=from_mesh, seed=seed)
    return fit_gaussians(gaussians, cameras, target, mesh, cfg).gaussians
