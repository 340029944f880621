"""The fitting loop: optimise Gaussians against multi-view target renders with torch Adam.

``fit_gaussians`` is a plain function returning the fitted Gaussians *and* the training history (loss
curve, held-out PSNR, per-phase timings, density-control events); the ``fit.gaussians`` node returns the
Gaussians only (one op, one output) and, when given ``checkpoint_dir``, writes the history there as
``history.json`` next to the checkpoints. Held-out quality as a graph value comes from
``render.gaussians`` + ``evaluate.images(test_every=k)``, which use the same split rule.

Determinism: one seed drives per-call generators only, a numpy ``Generator`` for the view order and a
torch ``Generator`` for split sampling; the global RNGs and torch's process-wide settings are never
touched here. Under the engine the runner sets torch's intra-op thread count on the main thread before
any node runs (``SPLATBRIDGE_TORCH_THREADS``, default 1; it enters the cache key of every node that
imports torch). The rasteriser is the Warp one (``render.autograd``), imported by name so its source is
in this node's cache key; there is no fallback to the dense reference.
"""

from __future__ import annotations

import contextvars
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import pydantic
import torch
from pydantic import Field

from splatbridge import InputError, NodeError, atomic, progress
from splatbridge.artifacts import Cameras, Gaussians, Mesh, RenderSet, write_gaussians_ply

from . import attraction, losses
from .attraction import MeshDistance
from .density import DensityConfig, densify, prune
from .model import SplatModel
from .views import TrainViews
from ..render.autograd import rasterize as _warp_rasterize


def held_out_mask(n_views: int, test_every: int) -> np.ndarray:
    """(C,) bool: held-out views are every ``test_every``-th camera starting at 0 (LLFF ``llffhold``
    rule); all False when ``test_every`` is 0."""
    idx = np.arange(n_views)
    return (idx % test_every == 0) if test_every > 0 else np.zeros(n_views, bool)


_ENGINE_VALIDATION = contextvars.ContextVar("fit_config_engine_validation", default=False)


class FitConfig(DensityConfig):
    """Every param of ``fit.gaussians``, stated once: the op's params model (``@node(params=FitConfig)``),
    also the config of the plain function ``fit_gaussians``. The density-control fields come from
    ``DensityConfig``. Built in Python, bad values raise an ``InputError`` naming each field."""

    iterations: Annotated[int, Field(gt=0, description="optimiser steps, one training view each")] = 1000
    lr_means: Annotated[float, Field(gt=0, description="initial position lr, as a fraction of the extent (half the "
                                     "object's bbox diagonal); decays exponentially to lr_means_final")] = 5e-4
    lr_means_final: Annotated[float, Field(gt=0, description="final position lr, fraction of the extent")] = 5e-6
    lr_log_scales: Annotated[float, Field(gt=0, description="lr of the log standard deviations")] = 5e-3
    lr_quats: Annotated[float, Field(gt=0, description="lr of the (unnormalised) wxyz quaternions")] = 1e-3
    lr_opacity: Annotated[float, Field(gt=0, description="lr of the logit opacities")] = 2.5e-2
    # DC (INRIA 2.5e-3 over 30k steps; CPU runs are ~10x shorter)
    lr_sh: Annotated[float, Field(gt=0, description="lr of the SH DC term; higher bands use lr_sh / 20")] = 1e-2
    lambda_dssim: Annotated[float, Field(ge=0, le=1, description="weight of D-SSIM against L1 (3DGS: 0.2)")] = 0.2
    sh_degree: Annotated[int | None, Field(ge=0, le=3, description="SH degree of the result; None = the input's")] = None
    sh_increase_every: Annotated[int, Field(ge=0, description="raise the active SH degree by one every this many "
                                            "steps, starting at 0 (0 = full degree from the start)")] = 250
    mesh_attraction: Annotated[float, Field(ge=0, description="weight of mean distance of the means to 'mesh' "
                                            "over its bbox diagonal (needs the mesh input); 2-5 keeps splats on the surface")] = 0.0
    flatness: Annotated[float, Field(ge=0, description="weight of the mean smallest scale over the extent")] = 0.0
    max_normal_scale: Annotated[float, Field(ge=0, description="clamp the smallest scale to this fraction of "
                                             "the extent after each step (0 = off)")] = 0.0
    opacity_entropy: Annotated[float, Field(ge=0, description="weight of the opacities' binary entropy")] = 0.0
    depth_normal: Annotated[float, Field(ge=0, description="weight of 2DGS depth-normal consistency "
                                         "(rendered normal vs normal of the rendered depth)")] = 0.0
    depth_normal_from: Annotated[int, Field(ge=0, description="first step with depth-normal consistency")] = 0
    mode: Annotated[Literal["3dgs", "surfel", "hybrid"], Field(
        description="3dgs = ellipsoids; surfel = 2DGS disks (ray-splat intersection depth, disk normals); hybrid = "
                    "ellipsoids composited in one pass with the opaque 'mesh' input (UniMGS-style: splats behind "
                    "the mesh are hidden, the mesh colour from render.mesh shows under them)")] = "3dgs"
    distortion: Annotated[float, Field(ge=0, description="weight of the 2DGS depth distortion Σ wᵢwⱼ(zᵢ−zⱼ)² "
                                       "over extent² (surfel mode only; 2DGS schedule: from 10 % of the steps)")] = 0.0
    distortion_from: Annotated[int, Field(ge=0, description="first step with the distortion loss")] = 0
    densify: Annotated[bool, Field(description="adaptive density control (clone / split / prune)")] = True
    densify_from: Annotated[int, Field(ge=0, description="first densification step")] = 100
    densify_until: Annotated[int, Field(ge=0, description="last densification step (0 = iterations // 2)")] = 0
    densify_every: Annotated[int, Field(gt=0, description="steps between densifications")] = 100
    # INRIA: 3000 of 30000
    opacity_reset_every: Annotated[int, Field(ge=0, description="reset opacities to <= 0.01 every this many "
                                              "steps while densifying (0 = off)")] = 0
    test_every: Annotated[int, Field(ge=0, description="hold out cameras i % test_every == 0 (never trained "
                                     "on); 0 = train on all")] = 0
    eval_every: Annotated[int, Field(ge=0, description="held-out evaluation period in steps (0 = at the end)")] = 0
    checkpoint_every: Annotated[int, Field(ge=0, description="write a checkpoint every this many steps "
                                           "(needs checkpoint_dir)")] = 0
    checkpoint_dir: Annotated[str | None, Field(description="directory for step_NNNNNN.ply, final.ply and "
                                                "history.json (atomic writes); None = none")] = None
    background: Annotated[list[float], Field(min_length=3, max_length=3, description="RGB in [0, 1] the "
                                             "target was rendered (or composited) over")] = [0.0, 0.0, 0.0]
    random_background: Annotated[bool, Field(description="train each step over a seeded random background colour, "
                                             "the target recomposited by its mask (RenderSet mask, else alpha)")] = False
    mask_loss: Annotated[float, Field(ge=0, description="weight of L1 between the rendered alpha and the target "
                                      "mask")] = 0.0
    exposure: Annotated[bool, Field(description="fit a per-image affine colour (per-channel gain + offset, "
                                    "identity at the start) on training views, for photos with varying exposure")] = False
    exposure_reg: Annotated[float, Field(ge=0, description="weight of |gain - 1|^2 + |offset|^2 of each image's "
                                         "colour map")] = 0.01
    from_mesh: Annotated[bool | None, Field(description="the input Gaussians were initialised on the mesh (lower "
                                            "prune threshold); None = when 'mesh' is given or they are bound")] = None
    antialiased: Annotated[bool, Field(description="3dgs / hybrid: train with the antialiased rasteriser (opacity "
                                       "times sqrt(det Σ / det(Σ + 0.3 I)), gsplat 'antialiased'); render the "
                                       "result with render.gaussians(antialiased=true)")] = False
    seed: int = 0

    def __init__(self, density: DensityConfig | None = None, **params):
        """``FitConfig(iterations=..., density=DensityConfig(...))``: a given DensityConfig fills the
        density fields (a field also given by name is an error). Bad values: one InputError naming each.
        The engine validates through ``model_validate`` and gets pydantic's errors, field by field."""
        if _ENGINE_VALIDATION.get():
            super().__init__(**params, **({} if density is None else {"density": density}))
            return
        if density is not None:
            both = sorted(set(params) & set(DensityConfig.model_fields))
            if both:
                raise InputError(f"fit.gaussians: {', '.join(both)} given twice (by name and in density=)")
            params = {**density.model_dump(), **params}
        try:
            super().__init__(**params)
        except pydantic.ValidationError as exc:
            raise InputError("fit.gaussians: " + "; ".join(_problem(e) for e in exc.errors())) from None

    @classmethod
    def model_validate(cls, obj, **kwargs):
        token = _ENGINE_VALIDATION.set(True)
        try:
            return super().model_validate(obj, **kwargs)
        finally:
            _ENGINE_VALIDATION.reset(token)

    @property
    def density(self) -> DensityConfig:
        """The density-control fields (``densify`` / ``prune`` take this)."""
        return DensityConfig(**{k: getattr(self, k) for k in DensityConfig.model_fields})


def _problem(e: dict) -> str:
    field = ".".join(str(x) for x in e["loc"]) or "params"
    if e["type"] == "extra_forbidden":
        return f"unknown param '{field}'"
    msg = e["msg"].replace("Input should be", "must be")
    return f"{field} {msg[:1].lower() + msg[1:]}, got {e.get('input')!r}"


@dataclass
class FitResult:
    gaussians: Gaussians
    history: dict


def _check_inputs(g: Gaussians, cams: Cameras, target: RenderSet, mesh: Mesh | None, cfg: FitConfig) -> None:
    problems = []
    if len(g) == 0:
        problems.append("input 'gaussians' is empty")
    C, H, W = target.rgb.shape[:3]
    if len(cams) != C:
        problems.append(f"input 'cameras' has {len(cams)} views but 'target' has {C}")
    if (cams.width, cams.height) != (W, H):
        problems.append(f"cameras are {cams.width}x{cams.height} but target images are {W}x{H}")
    if target.rgb.size and not np.all(np.isfinite(target.rgb)):
        problems.append("target 'rgb' contains NaN or inf")
    train = ~held_out_mask(C, cfg.test_every)
    if C and not train.any():
        problems.append(f"test_every={cfg.test_every} holds out all {C} views; nothing left to train on")
    if cfg.mesh_attraction > 0 and mesh is None:
        problems.append(f"mesh_attraction={cfg.mesh_attraction} needs the 'mesh' input")
    if cfg.sh_degree is not None and not 0 <= cfg.sh_degree <= 3:
        problems.append(f"sh_degree must be 0..3, got {cfg.sh_degree}")
    if cfg.mode not in ("3dgs", "surfel", "hybrid"):
        problems.append(f"mode must be '3dgs', 'surfel' or 'hybrid', got {cfg.mode!r}")
    if cfg.mode == "hybrid" and mesh is None:
        problems.append("mode='hybrid' needs the 'mesh' input (the opaque mesh the Gaussians are composited with)")
    if cfg.antialiased and cfg.mode == "surfel":
        problems.append("antialiased=true applies to mode '3dgs' / 'hybrid' (the EWA low-pass compensation), not 'surfel'")
    if cfg.distortion > 0 and cfg.mode != "surfel":
        problems.append(f"distortion={cfg.distortion} needs mode='surfel' (3DGS renders have no ray-splat depths)")
    if problems:
        raise InputError("fit.gaussians: " + "; ".join(problems))


def _atomic_write(path: Path, write) -> None:
    """Write via ``write(tmp_path)`` into a temp file beside ``path``, fsync, then rename (``atomic``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.target(path) as tmp:
        write(tmp)


def _scene_extent(g: Gaussians, mesh: Mesh | None) -> float:
    """Half the bbox diagonal of the object (mesh if given, else the initial means)."""
    pts = mesh.vertices if mesh is not None and len(mesh.vertices) else g.means
    ext = 0.5 * float(np.linalg.norm(pts.max(0) - pts.min(0)))
    return ext if ext > 0 else 1.0


def fit_gaussians(gaussians: Gaussians, cameras: Cameras, target: RenderSet, mesh: Mesh | None = None,
                  cfg: FitConfig | None = None, rasterize=None) -> FitResult:
    """Optimise ``gaussians`` so their renders match ``target`` (one training view per step).

    Returns the fitted Gaussians (SH of degree ``cfg.sh_degree``) and the history dict:
    ``step, loss, psnr`` (per training step, the PSNR of that step's view), ``test`` (list of
    {step, psnr, ssim} on held-out views), ``count`` (N per step), ``time_forward / time_backward /
    time_optimizer`` (seconds per step), ``density`` (events), ``train_views / test_views``.
    """
    cfg = cfg or FitConfig()
    _check_inputs(gaussians, cameras, target, mesh, cfg)
    return _fit(gaussians, cameras, target, mesh, cfg, rasterize or _warp_rasterize)


# near plane of the rasteriser as a fraction of the extent: scale-aware (a fixed 0.01 would clip a
# millimetre-sized object in metres and is meaningless in millimetres)
NEAR_FRACTION = 1e-3


@dataclass
class _Run:
    """One fit while it runs: the trainable model, the views, the schedule state and the history."""

    model: SplatModel
    views: TrainViews
    cfg: FitConfig
    rasterize: object
    extent: float
    max_degree: int
    attract: MeshDistance | None
    train_views: np.ndarray
    test_views: np.ndarray
    hist: dict
    degree: int = 0
    last_test: dict | None = None

    @property
    def size(self) -> tuple[int, int]:
        H, W = self.views.images.shape[1:3]
        return W, H

    def render(self, view: int, bg: torch.Tensor, accum=None) -> dict:
        p, (W, H) = self.model.params, self.size
        mode = "3dgs" if self.cfg.mode == "hybrid" else self.cfg.mode
        extra = {}
        if self.rasterize is _warp_rasterize and mode == "3dgs" and self.cfg.depth_normal <= 0:
            extra["extra_outputs"] = False  # no normal / median depth / part id: the loss reads none (same bytes)
        if self.cfg.antialiased:
            extra["antialiased"] = True
        return self.rasterize(p["means"], p["log_scales"], p["quats"], p["logit_opacities"], self.model.sh,
                              self.views.w2c[view], self.views.intr[view], W, H, sh_degree=self.degree,
                              background=bg, absgrad_accum=accum, mode=mode, near=NEAR_FRACTION * self.extent,
                              **self.views.occluder(view, bg), **extra)

    def evaluate(self, step: int) -> dict | None:
        """Mean PSNR / SSIM over the held-out views (given background, no exposure); recorded."""
        if not len(self.test_views):
            return None
        ps, ss = [], []
        with torch.no_grad():
            for v in self.test_views:
                pred = self.render(int(v), self.views.background)["rgb"].clamp(0, 1)
                ps.append(_psnr(pred, self.views.images[v]))
                ss.append(float(losses.ssim(pred, self.views.images[v], padding="valid")))
        rec = {"step": step, "psnr": float(np.mean(ps)), "ssim": float(np.mean(ss))}
        self.hist["test"].append(rec)
        self.last_test = rec
        return rec


def _psnr(pred: torch.Tensor, image: torch.Tensor) -> float:
    return losses.psnr_from_mse(float(((pred.detach().clamp(0, 1) - image) ** 2).mean()))


def _loss(out: dict, image: torch.Tensor, view: int, step: int, run: _Run) -> tuple[torch.Tensor, torch.Tensor]:
    """(loss, exposed prediction): L1 + D-SSIM of the exposed render against ``image`` plus the
    regularisers ``cfg`` turns on at ``step``."""
    cfg, model, extent, views = run.cfg, run.model, run.extent, run.views
    pred = views.expose(out["rgb"], view)
    loss = losses.photometric_loss(pred, image, cfg.lambda_dssim) + views.exposure_penalty(view)
    if cfg.mask_loss > 0:
        alpha = out["alpha"]
        if views.mesh_hit is not None:
            alpha = torch.where(views.mesh_hit[view], torch.ones_like(alpha), alpha)
        loss = loss + cfg.mask_loss * losses.l1(alpha, views.masks[view])
    if run.attract is not None:
        loss = loss + cfg.mesh_attraction * run.attract.loss(model.params["means"])
    if cfg.flatness > 0:
        loss = loss + cfg.flatness * losses.flatness(model.params["log_scales"], extent)
    if cfg.opacity_entropy > 0:
        loss = loss + cfg.opacity_entropy * losses.opacity_entropy(model.params["logit_opacities"])
    if cfg.depth_normal > 0 and step >= cfg.depth_normal_from:
        loss = loss + cfg.depth_normal * losses.depth_normal_consistency(
            out["depth"], out["normal"], out["alpha"], views.w2c[view], views.intr[view])
    if cfg.distortion > 0 and step >= cfg.distortion_from:  # 2DGS: Σ_{i>j} wᵢwⱼ(zᵢ−zⱼ)², scale-free
        loss = loss + cfg.distortion * out["distortion"].mean() / (extent * extent)
    return loss, pred


def _after_step(model: SplatModel, radii: torch.Tensor, extent: float, cfg: FitConfig) -> None:
    """After an optimiser step: cap the smallest scale (max_normal_scale), count visibility and radii
    for density control."""
    with torch.no_grad():
        if cfg.max_normal_scale > 0:
            ls = model.params["log_scales"]
            cap = math.log(cfg.max_normal_scale * extent)
            i_min = ls.argmin(dim=1, keepdim=True)
            ls.scatter_(1, i_min, ls.gather(1, i_min).clamp_max(cap))
        model.vis_count += (radii > 0).to(torch.int32)
        model.max_radii = torch.maximum(model.max_radii, radii.to(torch.int32))


def _density_step(model: SplatModel, step: int, extent: float, W: int, H: int, gen: torch.Generator,
                  hist: dict, cfg: FitConfig) -> None:
    """Clone / split / prune (density.py), recorded in the history; its time counts as optimiser time."""
    t4 = time.perf_counter()
    ev = densify(model, cfg.density, extent, W, H, gen)
    ev["pruned"] = prune(model, cfg.density, extent)
    ev.update(step=step, count=len(model))
    hist["density"].append(ev)
    model.reset_stats()
    hist["time_optimizer"][-1] += time.perf_counter() - t4


def _start(gaussians, cameras, target, mesh, cfg: FitConfig, rasterize) -> _Run:
    """Build the model, the views, the split and an empty history."""
    max_degree = gaussians.sh_degree if cfg.sh_degree is None else cfg.sh_degree
    extent = _scene_extent(gaussians, mesh)
    lrs = {"means": cfg.lr_means * extent, "log_scales": cfg.lr_log_scales, "quats": cfg.lr_quats,
           "logit_opacities": cfg.lr_opacity, "sh_dc": cfg.lr_sh, "sh_rest": cfg.lr_sh / 20.0}
    from_mesh = cfg.from_mesh if cfg.from_mesh is not None else (mesh is not None or gaussians.bound)
    model = SplatModel(gaussians, max_degree, lrs, from_mesh)
    attract = MeshDistance(mesh) if (mesh is not None and cfg.mesh_attraction > 0) else None
    views = TrainViews(cameras, target, cfg.background, mesh=mesh, hybrid=cfg.mode == "hybrid",
                       exposure=cfg.exposure, exposure_reg=cfg.exposure_reg,
                       random_background=cfg.random_background, seed=cfg.seed)
    test_mask = held_out_mask(len(views), cfg.test_every)
    train_views, test_views = np.flatnonzero(~test_mask), np.flatnonzero(test_mask)
    hist = {k: [] for k in ("step", "loss", "psnr", "count", "time_forward", "time_backward", "time_optimizer")}
    hist.update(test=[], density=[], train_views=train_views.tolist(), test_views=test_views.tolist(),
                extent=extent, config=_config_dict(cfg))
    return _Run(model, views, cfg, rasterize, extent, max_degree, attract, train_views, test_views, hist)


def _train_step(run: _Run, step: int, view: int, densifying: bool) -> None:
    """One view: render, loss, backward, Adam (Gaussians and exposure), bookkeeping into the history."""
    bg = run.views.step_background()
    image = run.views.target(view, bg)
    t0 = time.perf_counter()
    if run.attract is not None and attraction.PREFETCH:  # the closest-point query runs beside the render
        run.attract.prefetch(run.model.params["means"])
    out = run.render(view, bg, accum=run.model.grad_accum if densifying else None)
    loss, pred = _loss(out, image, view, step, run)
    t1 = time.perf_counter()
    loss.backward()
    t2 = time.perf_counter()
    run.model.optimizer.step()
    run.model.optimizer.zero_grad(set_to_none=True)
    run.views.exposure_step(run.train_views)
    _after_step(run.model, out["radii"], run.extent, run.cfg)
    t3 = time.perf_counter()
    for k, v in (("step", step), ("loss", float(loss.detach())), ("psnr", _psnr(pred, image)),
                 ("count", len(run.model)), ("time_forward", t1 - t0), ("time_backward", t2 - t1),
                 ("time_optimizer", t3 - t2)):
        run.hist[k].append(v)


def _between_steps(run: _Run, step: int, densifying: bool, densify_until: int, gen: torch.Generator,
                   like: Gaussians) -> None:
    """Density control, opacity reset, held-out evaluation and checkpoints due after ``step``."""
    cfg, (W, H) = run.cfg, run.size
    if densifying and step >= cfg.densify_from and step % cfg.densify_every == 0:
        _density_step(run.model, step, run.extent, W, H, gen, run.hist, cfg)
    if cfg.opacity_reset_every > 0 and step % cfg.opacity_reset_every == 0 and step <= densify_until:
        with torch.no_grad():
            run.model.params["logit_opacities"].clamp_max_(math.log(0.01 / 0.99))
    if cfg.eval_every > 0 and step % cfg.eval_every == 0 and step != cfg.iterations:
        run.evaluate(step)
    if cfg.checkpoint_dir and cfg.checkpoint_every > 0 and step % cfg.checkpoint_every == 0:
        _checkpoint(Path(cfg.checkpoint_dir), step, run.model.to_gaussians(like, run.max_degree), run.hist)


def _fit(gaussians, cameras, target, mesh, cfg: FitConfig, rasterize) -> FitResult:
    rng = np.random.default_rng(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    run = _start(gaussians, cameras, target, mesh, cfg, rasterize)
    densify_until = cfg.densify_until or cfg.iterations // 2
    queue: list[int] = []
    for step in range(1, cfg.iterations + 1):
        t = (step - 1) / max(cfg.iterations - 1, 1)
        run.model.set_lr("means", run.extent * math.exp((1 - t) * math.log(cfg.lr_means) + t * math.log(cfg.lr_means_final)))
        run.degree = (min(run.max_degree, (step - 1) // cfg.sh_increase_every) if cfg.sh_increase_every > 0
                      else run.max_degree)
        if not queue:
            queue = rng.permutation(run.train_views).tolist()
        densifying = cfg.densify and step <= densify_until
        _train_step(run, step, queue.pop(), densifying)
        _between_steps(run, step, densifying, densify_until, gen, gaussians)
        shown = run.last_test["psnr"] if run.last_test else run.hist["psnr"][-1]
        progress(step, cfg.iterations, f"loss {run.hist['loss'][-1]:.4f} psnr {shown:.2f} N {len(run.model)}")
    run.evaluate(cfg.iterations)
    if run.views.exposure is not None:
        run.hist["exposure"] = run.views.exposure_record()
    result = run.model.to_gaussians(gaussians, run.max_degree)
    if cfg.checkpoint_dir:
        _checkpoint(Path(cfg.checkpoint_dir), cfg.iterations, result, run.hist, final=True)
    return FitResult(result, run.hist)


def _config_dict(cfg: FitConfig) -> dict:
    """The config as history.json records it: fit fields, density fields nested under 'density'."""
    density = set(DensityConfig.model_fields)
    d = {k: v for k, v in cfg.model_dump().items() if k not in density}
    d["density"] = {**cfg.density.model_dump(), "split_factor": cfg.split_factor}
    return d


def _checkpoint(directory: Path, step: int, g: Gaussians, hist: dict, final: bool = False) -> None:
    name = "final.ply" if final else f"step_{step:06d}.ply"
    _atomic_write(directory / name, lambda p: write_gaussians_ply(g, p))
    _atomic_write(directory / "history.json", lambda p: p.write_text(json.dumps(hist, indent=1) + "\n"))
