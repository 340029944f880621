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

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from splatbridge import InputError, NodeError, atomic, progress
from splatbridge.artifacts import Cameras, Gaussians, Mesh, RenderSet, write_gaussians_ply

from . import losses
from .attraction import MeshDistance
from .density import DensityConfig, densify, prune
from .model import SplatModel
from ..render.autograd import rasterize as _warp_rasterize


def held_out_mask(n_views: int, test_every: int) -> np.ndarray:
    """(C,) bool: held-out views are every ``test_every``-th camera starting at 0 (LLFF ``llffhold``
    rule); all False when ``test_every`` is 0."""
    idx = np.arange(n_views)
    return (idx % test_every == 0) if test_every > 0 else np.zeros(n_views, bool)


@dataclass
class FitConfig:
    """Every knob of the fit; the ``fit.gaussians`` node documents each one."""

    iterations: int = 1000
    lr_means: float = 5e-4           # x extent, decays exponentially to lr_means_final x extent
    lr_means_final: float = 5e-6
    lr_log_scales: float = 5e-3
    lr_quats: float = 1e-3
    lr_opacity: float = 2.5e-2
    lr_sh: float = 1e-2              # DC (INRIA 2.5e-3 over 30k steps; CPU runs are ~10x shorter); bands: / 20
    lambda_dssim: float = 0.2
    sh_degree: int | None = None     # None: the input's degree
    sh_increase_every: int = 250
    mesh_attraction: float = 0.0
    flatness: float = 0.0
    max_normal_scale: float = 0.0    # > 0: clamp the smallest scale to this fraction of the extent
    opacity_entropy: float = 0.0
    depth_normal: float = 0.0
    depth_normal_from: int = 0
    mode: str = "3dgs"               # "surfel": train 2DGS disks (render.autograd mode="surfel")
    distortion: float = 0.0          # 2DGS depth distortion weight (surfel mode), on the distortion / extent²
    distortion_from: int = 0
    densify_from: int = 100
    densify_until: int = 0           # 0: iterations // 2
    densify_every: int = 100
    density: DensityConfig = field(default_factory=DensityConfig)
    opacity_reset_every: int = 0     # 0 = off (INRIA: 3000 of 30000)
    densify: bool = True
    test_every: int = 0
    eval_every: int = 0              # 0: only at the end
    checkpoint_every: int = 0
    checkpoint_dir: str | None = None
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    from_mesh: bool | None = None    # None: True when a mesh is given or the Gaussians are mesh-bound
    seed: int = 0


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
    if cfg.mode not in ("3dgs", "surfel"):
        problems.append(f"mode must be '3dgs' or 'surfel', got {cfg.mode!r}")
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


def _fit(gaussians, cameras, target, mesh, cfg: FitConfig, rasterize) -> FitResult:
    rng = np.random.default_rng(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    C, H, W = target.rgb.shape[:3]
    max_degree = gaussians.sh_degree if cfg.sh_degree is None else cfg.sh_degree
    extent = _scene_extent(gaussians, mesh)
    lrs = {"means": cfg.lr_means * extent, "log_scales": cfg.lr_log_scales, "quats": cfg.lr_quats,
           "logit_opacities": cfg.lr_opacity, "sh_dc": cfg.lr_sh, "sh_rest": cfg.lr_sh / 20.0}
    from_mesh = cfg.from_mesh if cfg.from_mesh is not None else (mesh is not None or gaussians.bound)
    model = SplatModel(gaussians, max_degree, lrs, from_mesh)
    attract = MeshDistance(mesh) if (mesh is not None and cfg.mesh_attraction > 0) else None

    w2c = torch.tensor(cameras.w2c, dtype=torch.float32)
    intr = torch.tensor(np.stack([cameras.fx, cameras.fy, cameras.cx, cameras.cy], 1), dtype=torch.float32)
    images = torch.from_numpy(np.ascontiguousarray(target.rgb, np.float32))
    bg = torch.tensor(cfg.background, dtype=torch.float32)
    test_mask = held_out_mask(C, cfg.test_every)
    train_views, test_views = np.flatnonzero(~test_mask), np.flatnonzero(test_mask)
    densify_until = cfg.densify_until or cfg.iterations // 2
    hist = {k: [] for k in ("step", "loss", "psnr", "count", "time_forward", "time_backward", "time_optimizer")}
    hist.update(test=[], density=[], train_views=train_views.tolist(), test_views=test_views.tolist(),
                extent=extent, config=_config_dict(cfg))
    queue: list[int] = []

    def render(view: int, degree: int, accum=None):
        return rasterize(model.params["means"], model.params["log_scales"], model.params["quats"],
                         model.params["logit_opacities"], model.sh, w2c[view], intr[view], W, H,
                         sh_degree=degree, background=bg, absgrad_accum=accum, mode=cfg.mode)

    def evaluate(step: int) -> dict | None:
        if not len(test_views):
            return None
        ps, ss = [], []
        with torch.no_grad():
            for v in test_views:
                out = render(int(v), degree)
                pred = out["rgb"].clamp(0, 1)
                ps.append(losses.psnr_from_mse(float(((pred - images[v]) ** 2).mean())))
                ss.append(float(losses.ssim(pred, images[v], padding="valid")))
        rec = {"step": step, "psnr": float(np.mean(ps)), "ssim": float(np.mean(ss))}
        hist["test"].append(rec)
        return rec

    degree = 0
    last_test = None
    for step in range(1, cfg.iterations + 1):
        t = (step - 1) / max(cfg.iterations - 1, 1)
        model.set_lr("means", extent * math.exp((1 - t) * math.log(cfg.lr_means) + t * math.log(cfg.lr_means_final)))
        degree = min(max_degree, (step - 1) // cfg.sh_increase_every) if cfg.sh_increase_every > 0 else max_degree
        if not queue:
            queue = rng.permutation(train_views).tolist()
        view = queue.pop()
        densifying = cfg.densify and step <= densify_until

        t0 = time.perf_counter()
        out = render(view, degree, accum=model.grad_accum if densifying else None)
        pred = out["rgb"]
        loss = losses.photometric_loss(pred, images[view], cfg.lambda_dssim)
        if attract is not None:
            loss = loss + cfg.mesh_attraction * attract.loss(model.params["means"])
        if cfg.flatness > 0:
            loss = loss + cfg.flatness * losses.flatness(model.params["log_scales"], extent)
        if cfg.opacity_entropy > 0:
            loss = loss + cfg.opacity_entropy * losses.opacity_entropy(model.params["logit_opacities"])
        if cfg.depth_normal > 0 and step >= cfg.depth_normal_from:
            loss = loss + cfg.depth_normal * losses.depth_normal_consistency(
                out["depth"], out["normal"], out["alpha"], w2c[view], intr[view])
        if cfg.distortion > 0 and step >= cfg.distortion_from:  # 2DGS: Σ_{i>j} wᵢwⱼ(zᵢ−zⱼ)², scale-free
            loss = loss + cfg.distortion * out["distortion"].mean() / (extent * extent)
        t1 = time.perf_counter()
        loss.backward()
        t2 = time.perf_counter()
        model.optimizer.step()
        model.optimizer.zero_grad(set_to_none=True)
        with torch.no_grad():
            if cfg.max_normal_scale > 0:
                ls = model.params["log_scales"]
                cap = math.log(cfg.max_normal_scale * extent)
                i_min = ls.argmin(dim=1, keepdim=True)
                ls.scatter_(1, i_min, ls.gather(1, i_min).clamp_max(cap))
            radii = out["radii"]
            model.vis_count += (radii > 0).to(torch.int32)
            model.max_radii = torch.maximum(model.max_radii, radii.to(torch.int32))
        t3 = time.perf_counter()

        with torch.no_grad():
            mse = float(((pred.detach().clamp(0, 1) - images[view]) ** 2).mean())
        for k, v in (("step", step), ("loss", float(loss.detach())), ("psnr", losses.psnr_from_mse(mse)), ("count", len(model)),
                     ("time_forward", t1 - t0), ("time_backward", t2 - t1), ("time_optimizer", t3 - t2)):
            hist[k].append(v)

        if densifying and step >= cfg.densify_from and step % cfg.densify_every == 0:
            t4 = time.perf_counter()
            ev = densify(model, cfg.density, extent, W, H, gen)
            ev["pruned"] = prune(model, cfg.density, extent)
            ev.update(step=step, count=len(model))
            hist["density"].append(ev)
            model.reset_stats()
            hist["time_optimizer"][-1] += time.perf_counter() - t4
        if cfg.opacity_reset_every > 0 and step % cfg.opacity_reset_every == 0 and step <= densify_until:
            with torch.no_grad():
                lo = model.params["logit_opacities"]
                lo.clamp_max_(math.log(0.01 / 0.99))
        if cfg.eval_every > 0 and step % cfg.eval_every == 0 and step != cfg.iterations:
            last_test = evaluate(step) or last_test
        if cfg.checkpoint_dir and cfg.checkpoint_every > 0 and step % cfg.checkpoint_every == 0:
            _checkpoint(Path(cfg.checkpoint_dir), step, model.to_gaussians(gaussians, max_degree), hist)
        shown = last_test["psnr"] if last_test else hist["psnr"][-1]
        progress(step, cfg.iterations, f"loss {hist['loss'][-1]:.4f} psnr {shown:.2f} N {len(model)}")

    evaluate(cfg.iterations)
    result = model.to_gaussians(gaussians, max_degree)
    if cfg.checkpoint_dir:
        _checkpoint(Path(cfg.checkpoint_dir), cfg.iterations, result, hist, final=True)
    return FitResult(result, hist)


def _config_dict(cfg: FitConfig) -> dict:
    d = asdict(cfg)
    d["background"] = list(cfg.background)
    return d


def _checkpoint(directory: Path, step: int, g: Gaussians, hist: dict, final: bool = False) -> None:
    name = "final.ply" if final else f"step_{step:06d}.ply"
    _atomic_write(directory / name, lambda p: write_gaussians_ply(g, p))
    _atomic_write(directory / "history.json", lambda p: p.write_text(json.dumps(hist, indent=1) + "\n"))
