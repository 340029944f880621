"""Adaptive density control (3DGS §5.2): clone / split by accumulated view-space gradient, prune by
opacity and size, under a maximum count.

* candidates: mean view-space gradient norm (pixels, summed by the rasteriser's ``absgrad_accum`` over
  the views a Gaussian was visible in, divided by that count) times ``max(W, H) / 2`` -- INRIA thresholds
  gradients of NDC coordinates, which are pixel gradients times W/2 -- at least ``grad_threshold``;
* small candidates (largest scale <= ``percent_dense`` * extent) are cloned (a copy at the same place;
  the gradient moves them apart); large ones are split into two, sampled from the Gaussian itself, with
  scales divided by 1.6;
* pruned: opacity below ``prune_opacity`` (``prune_opacity_mesh`` for Gaussians initialised on the mesh:
  the seed's §1.5 "missing thin parts" -- thin features are seen by few pixels and their splats fade
  before their gradients build up), largest world scale above ``prune_scale`` * extent, or screen radius
  above ``prune_screen_px`` pixels;
* when clones and splits would exceed ``max_count``, the highest-gradient candidates win.
"""

from __future__ import annotations

from typing import Annotated, ClassVar

import pydantic
import torch
from pydantic import Field

from ..render.reference import quat_to_rotmat
from .model import SplatModel


class DensityConfig(pydantic.BaseModel):
    """The density-control params of ``fit.gaussians`` (flat in its params; ``FitConfig`` extends this)."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True)

    grad_threshold: Annotated[float, Field(gt=0, description="clone/split when the mean view-space gradient "
                                           "(NDC units, as INRIA) exceeds this")] = 2e-4
    # clone/split boundary, fraction of the extent (INRIA: 0.01 of a camera radius ~3x the object's, i.e.
    # ~0.03 of the object's half-diagonal)
    percent_dense: Annotated[float, Field(gt=0, description="Gaussians larger than this fraction of the extent "
                                          "are split, smaller ones cloned")] = 0.03
    prune_opacity: Annotated[float, Field(ge=0, lt=1, description="prune below this opacity")] = 0.005  # INRIA
    prune_opacity_mesh: Annotated[float, Field(ge=0, lt=1, description="prune threshold for Gaussians initialised "
                                               "on the mesh (keeps thin parts)")] = 0.001
    # fraction of the extent (INRIA: 0.1 of the camera radius)
    prune_scale: Annotated[float, Field(gt=0, description="prune when the largest scale exceeds this fraction of "
                                        "the extent")] = 0.3
    prune_screen_px: Annotated[int, Field(ge=0, description="prune when the screen radius exceeds this (0 = off)")] = 0
    max_count: Annotated[int, Field(gt=0, description="densification never grows N beyond this")] = 1_000_000
    split_factor: ClassVar[float] = 1.6  # split children's scales are divided by this (3DGS); not a param


def mean_view_gradient(model: SplatModel, width: int, height: int) -> torch.Tensor:
    """(N,) average view-space gradient norm in NDC units (0 where never visible)."""
    g = model.grad_accum / model.vis_count.clamp_min(1).to(torch.float32)
    return g * (0.5 * max(width, height))


def densify(model: SplatModel, cfg: DensityConfig, extent: float, width: int, height: int,
            generator: torch.Generator) -> dict[str, int]:
    """Clone and split high-gradient Gaussians (originals of splits are removed); returns counts."""
    grads = mean_view_gradient(model, width, height)
    p = {k: v.detach() for k, v in model.params.items()}
    big = torch.exp(p["log_scales"]).max(dim=1).values > cfg.percent_dense * extent
    cand = grads >= cfg.grad_threshold
    clone, split = cand & ~big, cand & big
    n = len(model)
    budget = max(cfg.max_count - n, 0)
    # a split adds one net Gaussian (two children replace the parent), a clone adds one
    n_new = int(clone.sum() + split.sum())
    if n_new > budget:
        order = torch.argsort(torch.where(cand, grads, torch.full_like(grads, -1.0)), descending=True, stable=True)
        allowed = torch.zeros(n, dtype=torch.bool)
        allowed[order[:budget]] = True
        clone, split = clone & allowed, split & allowed
    ci, si = torch.nonzero(clone).flatten(), torch.nonzero(split).flatten()
    new = {k: [] for k in p}
    parts, mesh_flags = [], []
    if len(ci):
        for k in p:
            new[k].append(p[k][ci])
        parts.append(model.part_id[ci])
        mesh_flags.append(model.from_mesh[ci])
    if len(si):
        s = torch.exp(p["log_scales"][si]).repeat(2, 1)
        R = quat_to_rotmat(p["quats"][si]).repeat(2, 1, 1)
        offs = torch.randn(s.shape, generator=generator) * s
        new["means"].append(p["means"][si].repeat(2, 1) + torch.einsum("nij,nj->ni", R, offs))
        new["log_scales"].append(torch.log(s / cfg.split_factor))
        for k in ("quats", "logit_opacities", "sh_dc", "sh_rest"):
            new[k].append(p[k][si].repeat((2,) + (1,) * (p[k].ndim - 1)))
        parts.append(model.part_id[si].repeat(2))
        mesh_flags.append(model.from_mesh[si].repeat(2))
    if len(ci) or len(si):
        model.append({k: torch.cat(v, 0) for k, v in new.items()}, torch.cat(parts), torch.cat(mesh_flags))
    if len(si):
        keep = torch.ones(len(model), dtype=torch.bool)
        keep[si] = False
        model.keep(keep)
    return {"cloned": int(len(ci)), "split": int(len(si))}


def prune(model: SplatModel, cfg: DensityConfig, extent: float) -> int:
    """Remove transparent and oversized Gaussians; returns how many were removed (keeps at least one)."""
    with torch.no_grad():
        opacity = torch.sigmoid(model.params["logit_opacities"])
        threshold = torch.where(model.from_mesh, torch.tensor(cfg.prune_opacity_mesh), torch.tensor(cfg.prune_opacity))
        drop = opacity < threshold
        drop |= torch.exp(model.params["log_scales"]).max(dim=1).values > cfg.prune_scale * extent
        if cfg.prune_screen_px > 0:
            drop |= model.max_radii > cfg.prune_screen_px
    if bool(drop.all()):
        drop[torch.argmax(opacity)] = False
    n = int(drop.sum())
    if n:
        model.keep(~drop)
    return n
