"""The fit.sdf training loop: rays from a RenderSet + Cameras, occupancy-grid sampling, NeuS rendering,
losses (L1 colour, optional mask BCE and depth L1, Eikonal), Adam; and the dense SDF Volume it outputs.

Deterministic for a given seed and thread count: every random draw comes from one seeded
``torch.Generator``; the hash-grid kernels sum in a fixed order.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Annotated, Callable, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from splatbridge import InputError, progress
from splatbridge.artifacts import Cameras, Gaussians, RenderSet, Volume

from . import sdf_hashgrid as hashgrid
from .sdf_neus import S_MAX, ColorNetwork, SdfNetwork, composite, neus_alpha, segment_sum

CUBE_MARGIN = 1.15      # the scene cube's half side = this x the largest half extent of the scene box
MASK_ALPHA = 0.5        # target alpha above which a pixel counts as object (depth loss, visual hull)
HULL_DILATE_PX = 2      # visual hull: alpha max-filtered by this many pixels (cells span ~1-2 px)
BAND_REACH = 2.5        # a ray's kept samples span at least this many band half widths (see _Fitter.band_u)


class SdfConfig(BaseModel):
    """Parameters of ``fit.sdf`` (u units: the scene cube mapped to [-1, 1]³)."""

    model_config = ConfigDict(extra="forbid")
    steps: Annotated[int, Field(ge=1, description="optimisation steps")] = 3000
    time_budget_s: Annotated[float | None, Field(gt=0, description="stop after this many seconds of training; None = run all steps")] = None
    rays: Annotated[int, Field(ge=16, le=65536, description="rays per step, drawn from all training views")] = 512
    lr: Annotated[float, Field(gt=0, description="Adam learning rate (hash tables and MLPs)")] = 1e-2
    s_lr: Annotated[float, Field(gt=0, description="Adam learning rate of log inv_s (the logistic sharpness)")] = 5e-2
    lr_final: Annotated[float, Field(gt=0, le=1, description="learning rates decay (cosine) to this fraction of themselves at the last step (of 'steps')")] = 0.1
    march_steps: Annotated[int, Field(ge=16, le=4096, description="ray-marching steps across the cube side (sample spacing 2/march_steps u)")] = 256
    max_samples: Annotated[int, Field(ge=4, le=4096, description="at most this many (the first) occupied samples per ray")] = 48
    n_levels: Annotated[int, Field(ge=1, le=24, description="hash-grid levels")] = 12
    log2_table: Annotated[int, Field(ge=10, le=22, description="log2 entries per hash-grid level")] = 17
    base_resolution: Annotated[int, Field(ge=2, description="coarsest hash-grid resolution over the cube")] = 16
    finest_resolution: Annotated[int, Field(ge=4, description="finest hash-grid resolution over the cube")] = 512
    hidden: Annotated[int, Field(ge=8, le=256, description="hidden width of the SDF and colour MLPs")] = 64
    occupancy_resolution: Annotated[int, Field(ge=8, le=256, description="occupancy-grid cells along the cube side")] = 64
    occupancy_every: Annotated[int, Field(ge=1, description="steps between occupancy-grid updates")] = 32
    hull_steps: Annotated[int, Field(ge=0, description="init=sphere: sample the whole visual hull (not the SDF band) for the first steps")] = 100
    occupancy_band: Annotated[float, Field(gt=0, description="cells kept where |sdf| < band x cell diagonal (capped so that max_samples reach through it)")] = 3.0
    rgb_weight: Annotated[float, Field(ge=0, description="L1 colour loss weight")] = 1.0
    mask_weight: Annotated[float, Field(ge=0, description="BCE of accumulated opacity vs target alpha; used only when alpha is informative (some pixels < 1)")] = 0.1
    depth_weight: Annotated[float, Field(ge=0, description="L1 of expected vs target depth (u units); used only when the RenderSet has depth")] = 1.0
    surface_weight: Annotated[float, Field(ge=0, description="L1 of the SDF at surface points back-projected from the target depth (alpha > 0.5), `rays` of them a step; used only when the RenderSet has depth")] = 1.0
    eikonal_weight: Annotated[float, Field(ge=0, description="weight of mean (|grad sdf| - 1)^2")] = 0.1
    init: Annotated[Literal["sphere", "gaussians"], Field(description="sphere: analytic sphere; gaussians: pre-fit to an SDF of the Gaussians' opacity field (needs the gaussians input)")] = "sphere"
    sphere_radius: Annotated[float, Field(gt=0, lt=1, description="initial sphere radius, u units")] = 0.5
    init_steps: Annotated[int, Field(ge=0, description="pre-fit steps for init=gaussians")] = 300
    anneal_steps: Annotated[int, Field(ge=0, description="steps over which NeuS's cosine annealing goes 0 -> 1")] = 500
    volume_resolution: Annotated[int, Field(ge=16, le=1024, description="output Volume samples along the cube side")] = 256
    background: Annotated[tuple[float, float, float] | None, Field(description="RGB the renders were composited over; None = inferred from alpha = 0 pixels (black if none)")] = None
    threads: Annotated[int, Field(ge=1, le=64, description="torch / kernel threads (results depend on it)")] = 2
    seed: int = 0


@dataclass
class SdfResult:
    volume: Volume
    history: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    centre: np.ndarray | None = None
    half: float = 1.0


# ---------------------------------------------------------------------------------------------- scene set-up

def _rays_world(cams: Cameras):
    """(C, H, W, 3) origins and unit directions (world), and (C, H, W) cos to the optical axis (z = t cos)."""
    H, W = cams.height, cams.width
    j, i = np.meshgrid(np.arange(H) + 0.5, np.arange(W) + 0.5, indexing="ij")
    c2w = cams.c2w  # OpenCV axes
    origins, dirs, cos = [], [], []
    for c in range(len(cams)):
        d_cam = np.stack([(i - cams.cx[c]) / cams.fx[c], (j - cams.cy[c]) / cams.fy[c], np.ones_like(i)], -1)
        n = np.linalg.norm(d_cam, axis=-1, keepdims=True)
        d_world = (d_cam / n) @ c2w[c, :3, :3].T
        origins.append(np.broadcast_to(c2w[c, :3, 3], d_world.shape))
        dirs.append(d_world)
        cos.append(1.0 / n[..., 0])
    return np.stack(origins), np.stack(dirs), np.stack(cos)


def _scene_cube(target: RenderSet, cams: Cameras, gaussians: Gaussians | None, origins, dirs, cos):
    """(centre (3,), half side) of the cube that holds the object."""
    if target.depth is not None and np.any((target.alpha > MASK_ALPHA) & (target.depth > 0)):
        m = (target.alpha > MASK_ALPHA) & (target.depth > 0)
        pts = origins[m] + dirs[m] * (target.depth[m] / cos[m])[:, None]
        lo, hi = pts.min(0), pts.max(0)
    elif gaussians is not None and len(gaussians.means):
        lo, hi = gaussians.means.min(0), gaussians.means.max(0)
    else:  # the point nearest every optical axis; radius from the narrower field of view
        c2w = cams.c2w
        o, f = c2w[:, :3, 3], c2w[:, :3, 2]
        A = sum(np.eye(3) - np.outer(v, v) for v in f)
        b = sum((np.eye(3) - np.outer(v, v)) @ p for v, p in zip(f, o))
        centre = np.linalg.solve(A, b)
        half_fov = np.arctan(np.minimum(cams.width / (2 * cams.fx), cams.height / (2 * cams.fy)))
        r = float(np.min(np.linalg.norm(o - centre, axis=1) * np.sin(half_fov)))
        return centre, r * CUBE_MARGIN
    centre = 0.5 * (lo + hi)
    return centre, float(0.5 * (hi - lo).max() * CUBE_MARGIN)


def _visual_hull(target: RenderSet, cams: Cameras, centre, half, res: int, informative: bool) -> torch.Tensor:
    """(res³,) bool: cells whose centre projects onto (dilated) object pixels in every view that sees it."""
    from scipy.ndimage import maximum_filter

    g = (np.arange(res) + 0.5) / res * 2 - 1
    U = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    occ = np.ones(len(U), bool)
    if not informative:
        return torch.from_numpy(occ)
    X = centre + U * half
    for c in range(len(cams)):
        a = maximum_filter(target.alpha[c], size=2 * HULL_DILATE_PX + 1) > 0.0
        p = X @ cams.w2c[c, :3, :3].T + cams.w2c[c, :3, 3]
        z = np.maximum(p[:, 2], 1e-9)
        px = np.floor(cams.fx[c] * p[:, 0] / z + cams.cx[c]).astype(np.int64)
        py = np.floor(cams.fy[c] * p[:, 1] / z + cams.cy[c]).astype(np.int64)
        inside = (p[:, 2] > 0) & (px >= 0) & (px < cams.width) & (py >= 0) & (py < cams.height)
        hit = np.zeros(len(U), bool)
        hit[inside] = a[py[inside], px[inside]]
        occ &= hit | ~inside
    return torch.from_numpy(occ)


def _cell_centres(res: int) -> torch.Tensor:
    g = (torch.arange(res, dtype=torch.float32) + 0.5) / res * 2 - 1
    return torch.stack(torch.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)


def _check(target: RenderSet, cams: Cameras, op: str) -> None:
    C, H, W, _ = target.rgb.shape
    problems = []
    if len(cams) != C:
        problems.append(f"cameras has {len(cams)} views, target has {C}")
    if (cams.height, cams.width) != (H, W):
        problems.append(f"cameras are {cams.width}x{cams.height}, target images {W}x{H}")
    if not np.all(np.isfinite(target.rgb)):
        problems.append("target rgb has NaN/inf")
    if target.depth is not None and target.depth.shape != (C, H, W):
        problems.append(f"target depth must be (C, H, W) = {(C, H, W)}, got {target.depth.shape}")
    if problems:
        raise InputError(f"{op}: " + "; ".join(problems))


def _target_mask(target: RenderSet) -> np.ndarray:
    """(C, H, W) float32 foreground: an explicit mask when the RenderSet has one, else alpha."""
    m = getattr(target, "mask", None)
    if m is None:
        m = getattr(target, "masks", None)
    if m is None:
        m = target.extras.get("mask") if target.extras else None
    if m is None:
        return target.alpha
    return np.asarray(m, np.float32).reshape(target.alpha.shape)


def _background(target: RenderSet, mask: np.ndarray, given) -> np.ndarray:
    if given is not None:
        return np.asarray(given, np.float32)
    empty = mask <= 0
    if not np.any(empty):
        return np.zeros(3, np.float32)
    return np.median(target.rgb[empty], axis=0).astype(np.float32)


# ---------------------------------------------------------------------------------------------- sampling

def _cube_interval(o, d):
    inv = 1.0 / torch.where(d.abs() < 1e-9, torch.full_like(d, 1e-9), d)
    t0, t1 = (-1 - o) * inv, (1 - o) * inv
    tn = torch.minimum(t0, t1).amax(1).clamp_min(0)
    tf = torch.maximum(t0, t1).amin(1)
    return tn, tf


def _march(o, d, occ: torch.Tensor, res: int, delta: float, gen: torch.Generator | None, max_samples: int):
    """Packed samples in occupied cells, at most the first ``max_samples`` per ray: (points (P, 3),
    ray_id (P,), t (P,)), sorted by ray then t."""
    tn, tf = _cube_interval(o, d)
    hit = tf > tn
    K = int(math.ceil(2 * math.sqrt(3) / delta)) + 1
    jitter = torch.rand(len(o), 1, generator=gen) if gen is not None else torch.full((len(o), 1), 0.5)
    t = tn[:, None] + (torch.arange(K, dtype=torch.float32)[None, :] + jitter) * delta  # (R, K)
    valid = hit[:, None] & (t < tf[:, None])
    p = o[:, None, :] + t[..., None] * d[:, None, :]
    cell = ((p + 1) * 0.5 * res).floor().long().clamp_(0, res - 1)
    flat = (cell[..., 0] * res + cell[..., 1]) * res + cell[..., 2]
    valid &= occ[flat]
    valid &= torch.cumsum(valid, 1) <= max_samples
    rid, kid = valid.nonzero(as_tuple=True)
    return p[rid, kid], rid, t[rid, kid]


# ---------------------------------------------------------------------------------------------- training

class _Fitter:
    def __init__(self, target: RenderSet, cams: Cameras, gaussians: Gaussians | None, cfg: SdfConfig, op: str):
        self.cfg, self.op = cfg, op
        self.gen = torch.Generator().manual_seed(cfg.seed)
        origins, dirs, cos = _rays_world(cams)
        self.centre, self.half = _scene_cube(target, cams, gaussians, origins, dirs, cos)
        mask = _target_mask(target)
        self.mask_informative = bool(np.any(mask < 0.5))
        self.use_mask = self.mask_informative and cfg.mask_weight > 0
        self.use_depth = target.depth is not None and cfg.depth_weight > 0
        self.bg = torch.from_numpy(_background(target, mask, cfg.background))
        self.o = torch.from_numpy(((origins - self.centre) / self.half).reshape(-1, 3).astype(np.float32))
        self.d = torch.from_numpy(dirs.reshape(-1, 3).astype(np.float32))
        self.cos = torch.from_numpy(cos.reshape(-1).astype(np.float32))
        self.rgb = torch.from_numpy(target.rgb.reshape(-1, 3))
        self.alpha = torch.from_numpy(np.ascontiguousarray(mask.reshape(-1), np.float32))
        self.depth = (torch.from_numpy(np.ascontiguousarray(target.depth.reshape(-1), np.float32)) / self.half
                      if target.depth is not None else None)
        self.surf = None  # surface points (u) back-projected from the target depth
        if self.use_depth or (target.depth is not None and cfg.surface_weight > 0):
            sel = (self.alpha > MASK_ALPHA) & (self.depth > 0)
            if bool(sel.any()):
                self.surf = self.o[sel] + self.d[sel] * (self.depth[sel] / self.cos[sel])[:, None]
        self.hull = _visual_hull(target, cams, self.centre, self.half, cfg.occupancy_resolution, self.mask_informative)
        self.occ = self.hull.clone()
        self.sdf_net = SdfNetwork(n_levels=cfg.n_levels, log2_table=cfg.log2_table,
                                  base_resolution=cfg.base_resolution, finest_resolution=cfg.finest_resolution,
                                  hidden=cfg.hidden, sphere_radius=cfg.sphere_radius, generator=self.gen)
        self.color_net = ColorNetwork(cfg.hidden, self.gen)
        self.log_inv_s = torch.nn.Parameter(torch.tensor(3.0))  # NeuS's start: inv_s = exp(10 x 0.3) = 20
        params = [{"params": [self.sdf_net.grid.table], "eps": 1e-15},
                  {"params": list(self.sdf_net.l1.parameters()) + list(self.sdf_net.l2.parameters())
                   + list(self.color_net.parameters()), "eps": 1e-15},
                  {"params": [self.log_inv_s], "eps": 1e-15, "lr": cfg.s_lr}]
        self.opt = torch.optim.Adam(params, lr=cfg.lr, betas=(0.9, 0.99))
        self.base_lrs = [g["lr"] for g in self.opt.param_groups]
        self.delta = 2.0 / cfg.march_steps
        self.step_i = 0
        if cfg.init == "gaussians":
            if gaussians is None:
                raise InputError(f"{op}: init='gaussians' needs the 'gaussians' input")
            self._init_from_gaussians(gaussians)

    # -- occupancy
    def update_occupancy(self) -> None:
        cfg = self.cfg
        res = cfg.occupancy_resolution
        if self.step_i < cfg.hull_steps and cfg.init == "sphere":
            self.occ = self.hull.clone()
            return
        cell = 2.0 / res
        idx = self.hull.nonzero()[:, 0]
        pts = _cell_centres(res)[idx]
        pts = pts + (torch.rand(pts.shape, generator=self.gen) - 0.5) * cell
        with torch.no_grad():
            s = torch.cat([self.sdf_net.sdf(c) for c in torch.split(pts, 65536)])
        occ = torch.zeros_like(self.hull)
        occ[idx] = s.abs() < self.band_u()
        self.occ = occ if bool(occ.any()) else self.hull.clone()  # no zero crossing in the hull: start over from it

    def band_u(self) -> float:
        """Half width (u) of the occupied band around the zero level set. A ray keeps only its first
        ``max_samples`` occupied samples, so a band wider than they reach would end rays before the surface
        and bias it outwards (rays must terminate inside their samples): the band is capped at
        max_samples x step / BAND_REACH (rays up to ~65 degrees off the normal still cross it), but never
        below one cell diagonal, so no surface cell is dropped."""
        cell = 2.0 / self.cfg.occupancy_resolution
        reach = self.cfg.max_samples * self.delta / BAND_REACH
        return max(min(self.cfg.occupancy_band * cell * math.sqrt(3), reach), cell * math.sqrt(3))

    # -- init from Gaussians: SDF of the opacity field's occupancy, pre-fitted
    def _init_from_gaussians(self, g: Gaussians) -> None:
        from scipy.ndimage import binary_fill_holes, distance_transform_edt, gaussian_filter

        res = self.cfg.occupancy_resolution * 2
        u = (g.means - self.centre) / self.half
        op = 1.0 / (1.0 + np.exp(-g.logit_opacities.astype(np.float64)))
        cell = ((u + 1) * 0.5 * res).astype(np.int64)
        ok = np.all((cell >= 0) & (cell < res), 1)
        field = np.zeros((res,) * 3)
        np.add.at(field, tuple(cell[ok].T), op[ok])
        field = gaussian_filter(field, 1.0)
        occ = binary_fill_holes(field > max(0.05 * field.max(), 1e-6))
        vox = 2.0 / res
        sdf = (distance_transform_edt(~occ) - distance_transform_edt(occ)) * vox
        self.hull &= torch.from_numpy(self._coarsen(occ | (np.abs(sdf) < 4 * vox), self.cfg.occupancy_resolution))
        target = torch.from_numpy(sdf.astype(np.float32))
        self.occ = self.hull.clone()
        opt = torch.optim.Adam(list(self.sdf_net.parameters()), lr=self.cfg.lr, eps=1e-15)
        for _ in range(self.cfg.init_steps):
            x = torch.rand(8192, 3, generator=self.gen) * 2 - 1
            ci = ((x + 1) * 0.5 * res - 0.5).round().long().clamp(0, res - 1)
            ref = target[ci[:, 0], ci[:, 1], ci[:, 2]]
            s, grad, _ = self.sdf_net(x)
            loss = (s - ref).abs().mean() + 0.1 * ((grad.norm(dim=1) - 1) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()

    @staticmethod
    def _coarsen(a: np.ndarray, res: int) -> np.ndarray:
        f = a.shape[0] // res
        return a.reshape(res, f, res, f, res, f).any((1, 3, 5)).reshape(-1)

    # -- one step
    def step(self) -> dict:
        cfg = self.cfg
        if self.step_i % cfg.occupancy_every == 0:
            self.update_occupancy()
        ids = torch.randint(0, len(self.o), (cfg.rays,), generator=self.gen)
        o, d = self.o[ids], self.d[ids]
        pts, rid, t = _march(o, d, self.occ, cfg.occupancy_resolution, self.delta, self.gen, cfg.max_samples)
        R = len(ids)
        inv_s = torch.exp(self.log_inv_s).clamp(max=S_MAX)
        anneal = 1.0 if cfg.anneal_steps == 0 else min(1.0, self.step_i / cfg.anneal_steps)
        loss = torch.zeros(())
        stats = {}
        if len(pts):
            sdf, grad, feats = self.sdf_net(pts)
            dirs = d[rid]
            alpha = neus_alpha(sdf, grad, dirs, self.delta, inv_s, anneal)
            w = composite(alpha, rid, R)
            normals = grad / grad.norm(dim=1, keepdim=True).clamp_min(1e-6)
            col = self.color_net(pts, normals, dirs, feats)
            acc = segment_sum(w, rid, R)
            rgb = segment_sum(w[:, None] * col, rid, R)
            eik = ((grad.norm(dim=1) - 1) ** 2).mean()
        else:
            acc = torch.zeros(R)
            rgb = torch.zeros(R, 3)
            eik = torch.zeros(())
        rgb = rgb + (1 - acc)[:, None] * self.bg
        l_rgb = (rgb - self.rgb[ids]).abs().mean()
        loss = cfg.rgb_weight * l_rgb + cfg.eikonal_weight * eik
        stats["rgb_l1"] = float(l_rgb.detach())
        if self.use_mask:
            a = acc.clamp(1e-4, 1 - 1e-4)
            m = self.alpha[ids]
            l_mask = -(m * torch.log(a) + (1 - m) * torch.log(1 - a)).mean()
            loss = loss + cfg.mask_weight * l_mask
            stats["mask_bce"] = float(l_mask.detach())
        if cfg.surface_weight > 0 and self.surf is not None:
            sp = self.surf[torch.randint(0, len(self.surf), (cfg.rays,), generator=self.gen)]
            s_surf, g_surf, _ = self.sdf_net(sp)
            l_surf = s_surf.abs().mean()
            loss = loss + cfg.surface_weight * l_surf + cfg.eikonal_weight * ((g_surf.norm(dim=1) - 1) ** 2).mean()
            stats["surface_l1"] = float(l_surf.detach())
        if self.use_depth and len(pts):
            depth_t = segment_sum(w * t, rid, R) / acc.clamp_min(1e-4)
            sel = (self.alpha[ids] > MASK_ALPHA) & (self.depth[ids] > 0)
            if sel.any():
                l_depth = (depth_t[sel] * self.cos[ids][sel] - self.depth[ids][sel]).abs().mean()
                loss = loss + cfg.depth_weight * l_depth
                stats["depth_l1"] = float(l_depth.detach())
        self.opt.zero_grad()
        if loss.requires_grad:  # else no ray met an occupied cell: nothing to learn from this batch
            loss.backward()
        if cfg.lr_final < 1.0:
            k = 0.5 * (1 + math.cos(math.pi * min(1.0, self.step_i / max(cfg.steps - 1, 1))))
            for g, lr0 in zip(self.opt.param_groups, self.base_lrs):
                g["lr"] = lr0 * (cfg.lr_final + (1 - cfg.lr_final) * k)
        self.opt.step()
        self.step_i += 1
        stats.update(loss=float(loss.detach()), eikonal=float(eik.detach()), samples=int(len(pts)), inv_s=float(inv_s.detach()))
        return stats

    # -- output
    def volume(self, resolution: int) -> Volume:
        """Dense SDF (world units) on ``resolution``³ cube samples: a coarse pass everywhere, the network
        again only where the coarse SDF is within two coarse voxels of the surface."""
        import torch.nn.functional as Fn

        coarse_res = min(64, resolution)
        with torch.no_grad():
            g = torch.linspace(-1, 1, coarse_res)
            U = torch.stack(torch.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
            coarse = torch.cat([self.sdf_net.sdf(c) for c in torch.split(U, 65536)]).reshape((coarse_res,) * 3)
            if resolution == coarse_res:
                fine = coarse
            else:
                fine = Fn.interpolate(coarse[None, None], size=(resolution,) * 3, mode="trilinear",
                                      align_corners=True)[0, 0]
                band = fine.abs() < 2 * (2.0 / (coarse_res - 1)) * math.sqrt(3)
                idx = band.reshape(-1).nonzero()[:, 0]
                g = torch.linspace(-1, 1, resolution)
                i0 = idx // (resolution * resolution)
                i1 = (idx // resolution) % resolution
                i2 = idx % resolution
                P = torch.stack([g[i0], g[i1], g[i2]], 1)
                vals = torch.cat([self.sdf_net.sdf(c) for c in torch.split(P, 65536)]) if len(P) else torch.zeros(0)
                fine = fine.reshape(-1).clone()
                fine[idx] = vals
                fine = fine.reshape((resolution,) * 3)
        voxel = 2.0 * self.half / (resolution - 1)
        return Volume((fine.numpy() * self.half).astype(np.float32), np.asarray(self.centre - self.half, np.float64),
                      float(voxel), None, "sdf")


def fit_sdf(target: RenderSet, cameras: Cameras, gaussians: Gaussians | None = None, cfg: SdfConfig | None = None,
            *, callback: Callable[[int, float, "_Fitter"], None] | None = None, callback_every: int = 0,
            op: str = "fit.sdf") -> SdfResult:
    """Fit a NeuS SDF to the target renders; returns its dense Volume and the training history.

    ``callback(step, train_seconds, fitter)`` runs every ``callback_every`` steps (its time is not counted).
    """
    cfg = cfg or SdfConfig()
    _check(target, cameras, op)
    threads_before = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    hashgrid.set_threads(cfg.threads)
    try:
        t_start = time.perf_counter()
        fitter = _Fitter(target, cameras, gaussians, cfg, op)
        history, spent = [], 0.0
        t0 = time.perf_counter()
        spent = t0 - t_start
        for i in range(cfg.steps):
            s = fitter.step()
            now = time.perf_counter()
            spent += now - t0
            t0 = now
            if i % 50 == 0 or i == cfg.steps - 1:
                history.append({"step": i, "seconds": round(spent, 3), **s})
            progress(i + 1, cfg.steps, f"loss {s['loss']:.4f}")
            if callback is not None and callback_every and (i + 1) % callback_every == 0:
                callback(i + 1, spent, fitter)
                t0 = time.perf_counter()
            if cfg.time_budget_s is not None and spent >= cfg.time_budget_s:
                break
        vol = fitter.volume(cfg.volume_resolution)
        return SdfResult(vol, history, spent, fitter.centre, fitter.half)
    finally:
        torch.set_num_threads(threads_before)
