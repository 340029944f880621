"""extract.dmtet (Deep Marching Tetrahedra, Shen et al. 2021): a regular tet grid with a per-vertex SDF and
deformation, initialised from the Gaussians' view opacity field, optimised in torch so the marched
surface matches the Gaussians' rendered depth, then marched once more.

Per iteration: differentiable marching tets (``marching_tets.marching_tets_torch``: vertices are the linear
SDF zero crossings along deformed grid edges, so gradients reach the SDF and the deformation) -> area-
weighted samples on the faces (barycentric, differentiable) -> a two-sided squared Chamfer against the
points back-projected from the rendered median depth maps of the Gaussians (nearest neighbours by KD-tree,
distances in torch) + nvdiffrec's SDF regulariser (cross-entropy of sign changes across grid edges, which
removes floaters and keeps the SDF from collapsing to a thin sliver). Only the tets of a narrow band
around the initial surface are optimised (the sign cannot change further out), so an iteration costs in
proportion to the surface area. Coordinates are normalised to the unit box inside; outputs are in scene units.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import NodeError, node, progress
from splatbridge.artifacts import Cameras, Gaussians, Mesh

from .components import keep_largest
from .fusion import backproject
from .marching_tets import marching_tets, marching_tets_torch, regular_tet_grid
from .viewfield import ViewOpacityField
from .views import check_gaussians, mesh_from, render_maps, scene_box

BAND_CELLS = 3.0  # tets with a vertex within this many cells of the initial surface are optimised
# lr 0.03 cells and sdf_reg 0.1: on a sphere started 0.7 cells too small (tests) the mean level-set error
# fell 0.07 -> 0.003 with genus 0; lr 0.05 / sdf_reg 0.02 left folds (genus 2), sdf_reg 0.5 over-smoothed.
MAX_DEFORM = 0.45  # a vertex moves at most this fraction of a cell per axis (tets stay valid)


@dataclass
class DMTetResult:
    V: np.ndarray  # (V, 3) float64
    F: np.ndarray  # (F, 3) int64
    losses: list[float]


def band_tets(tets: np.ndarray, sdf: np.ndarray, band: float) -> np.ndarray:
    """The tets with a vertex within ``band`` of the zero level (|sdf| < band) or a sign change."""
    s = sdf[tets]
    near = (np.abs(s) < band).any(1) | ((s < 0).any(1) & (s >= 0).any(1))
    return tets[near]


def _tet_edges(tets: np.ndarray) -> np.ndarray:
    e = tets[:, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]].reshape(-1, 2)
    return np.unique(np.sort(e, 1), axis=0)


def optimise(points: np.ndarray, tets: np.ndarray, sdf0: np.ndarray, targets: np.ndarray, *, cell: float,
             iterations: int, lr: float = 0.03, sdf_reg: float = 0.1, n_samples: int = 20000, seed: int = 0,
             ) -> DMTetResult:
    """Fit SDF + deformation on a tet grid so the marched surface matches ``targets`` (M, 3) points.

    points (P, 3), tets (T, 4), sdf0 (P,) (< 0 inside), all in one frame; cell = grid edge (same units).
    lr is in cells per step (Adam). Returns the final marched surface (linear crossings, deformed grid).
    """
    import torch
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    tets = band_tets(np.asarray(tets, np.int64), np.asarray(sdf0, np.float64), BAND_CELLS * cell)
    used = np.unique(tets)
    remap = np.full(len(points), -1, np.int64)
    remap[used] = np.arange(len(used))
    tets = remap[tets]
    c = points[used].mean(0)
    P0 = torch.tensor((points[used] - c) / cell, dtype=torch.float32)  # grid units: one cell = 1
    sdf = torch.tensor(np.asarray(sdf0, np.float64)[used] / cell, dtype=torch.float32, requires_grad=True)
    deform = torch.zeros_like(P0, requires_grad=True)
    T = torch.tensor((targets - c) / cell, dtype=torch.float32)
    tree_T = cKDTree(T.numpy())
    edges = torch.from_numpy(_tet_edges(tets))
    params = [sdf, deform]
    m1 = [torch.zeros_like(q) for q in params]  # Adam moments (by hand: torch.optim imports torch._dynamo,
    m2 = [torch.zeros_like(q) for q in params]  # seconds of start-up for a few lines of arithmetic)
    b1, b2, eps = 0.9, 0.999, 1e-8
    losses = []
    rest = P0.numpy().astype(np.float64)  # faces are wound on the undeformed grid, where every tet is valid
    for it in range(iterations):
        pos = P0 + MAX_DEFORM * torch.tanh(deform)
        V, F = marching_tets_torch(pos, tets, sdf, orient_points=rest)
        if len(F) == 0:
            raise NodeError(f"extract.dmtet: the surface vanished at iteration {it} (lower lr or sdf_reg)")
        Ft = torch.from_numpy(F)
        a, b, cc = V[Ft[:, 0]], V[Ft[:, 1]], V[Ft[:, 2]]
        area = 0.5 * torch.linalg.norm(torch.cross(b - a, cc - a, dim=1), dim=1)
        fid = torch.multinomial(area.detach() + 1e-12, n_samples, replacement=True, generator=gen)
        r1, r2 = torch.rand(n_samples, generator=gen), torch.rand(n_samples, generator=gen)
        s = torch.sqrt(r1)
        w0, w1, w2 = (1 - s)[:, None], (s * (1 - r2))[:, None], (s * r2)[:, None]
        p = w0 * a[fid] + w1 * b[fid] + w2 * cc[fid]
        _, nn = tree_T.query(p.detach().numpy(), workers=2)
        acc = ((p - T[torch.from_numpy(nn)]) ** 2).sum(1).mean()
        sub = torch.from_numpy(rng.choice(len(T), min(n_samples, len(T)), replace=False))
        _, nn2 = cKDTree(p.detach().numpy()).query(T[sub].numpy(), workers=2)
        comp = ((T[sub] - p[torch.from_numpy(nn2)]) ** 2).sum(1).mean()
        sa, sb = sdf[edges[:, 0]], sdf[edges[:, 1]]
        cross = (sa > 0) != (sb > 0)
        reg = (torch.nn.functional.binary_cross_entropy_with_logits(sa[cross], (sb[cross] > 0).float())
               + torch.nn.functional.binary_cross_entropy_with_logits(sb[cross], (sa[cross] > 0).float())) \
            if cross.any() else sdf.sum() * 0
        loss = acc + comp + sdf_reg * reg
        for q in params:
            q.grad = None
        loss.backward()
        with torch.no_grad():
            for q, a1, a2 in zip(params, m1, m2):
                a1.mul_(b1).add_(q.grad, alpha=1 - b1)
                a2.mul_(b2).addcmul_(q.grad, q.grad, value=1 - b2)
                step = lr * (a1 / (1 - b1 ** (it + 1))) / ((a2 / (1 - b2 ** (it + 1))).sqrt() + eps)
                q.sub_(step)
        losses.append(float(loss.detach()))
        progress(it + 1, iterations, "extract.dmtet: optimising")
    with torch.no_grad():
        pos = (P0 + MAX_DEFORM * torch.tanh(deform)).numpy().astype(np.float64)
        s = sdf.numpy().astype(np.float64)
    V, F = marching_tets(pos, tets, s, orient_points=rest)
    return DMTetResult(V * cell + c, F, losses)


@node("extract.dmtet", version="3", requires=("torch", "scipy", "warp-lang"))
def dmtet(
    gaussians: Gaussians,
    cameras: Cameras,
    *,
    resolution: Annotated[int, Field(ge=8, le=256, description="grid cells along the longest scene-box side")] = 96,
    iterations: Annotated[int, Field(ge=0, le=5000, description="Adam steps (0 = march the initial SDF)")] = 100,
    lr: Annotated[float, Field(gt=0, le=1, description="Adam step, in grid cells")] = 0.03,
    sdf_reg: Annotated[float, Field(ge=0, description="weight of the SDF sign-change regulariser (nvdiffrec)")] = 0.1,
    n_samples: Annotated[int, Field(ge=100, le=1_000_000, description="surface samples per step (each side of the Chamfer)")] = 20000,
    max_targets: Annotated[int, Field(ge=100, description="back-projected depth points kept as the target")] = 300_000,
    level: Annotated[float, Field(gt=0, lt=1, description="opacity level of the initial surface")] = 0.5,
    band_px: Annotated[float, Field(gt=0, le=10, description="opacity ramp half-width, pixel footprints")] = 0.5,
    mode: Literal["3dgs", "surfel"] = "surfel",
    render_scale: Annotated[float, Field(gt=0, le=8, description="depth maps at this multiple of the cameras' resolution")] = 2.0,
    alpha_min: Annotated[float, Field(ge=0, le=1, description="pixels below this alpha are background")] = 0.5,
    keep_components: Annotated[int, Field(ge=0, description="keep this many largest components; 0 = all")] = 50,
    seed: int = 0,
) -> Mesh:
    """DMTet on a regular tet grid: SDF initialised as ±(distance to the back-projected depth points), sign
    from the view opacity field (inside where it exceeds ``level``); SDF + deformation optimised against
    the rendered depth of the Gaussians with an SDF regulariser; marched with linear crossings."""
    from scipy.spatial import cKDTree

    op = "extract.dmtet"
    check_gaussians(gaussians, cameras, op)
    lo, hi = scene_box(gaussians)
    maps = render_maps(gaussians, cameras, depth="median", op=op, mode=mode, scale=render_scale)
    dist = np.linalg.norm(cameras.c2w[:, :3, 3] - 0.5 * (lo + hi), axis=1).mean()
    field = ViewOpacityField(maps, band=band_px * float(dist / maps.intrinsics[:, 0].mean()), alpha_min=alpha_min)
    targets = np.concatenate([backproject(maps.depth[c], maps.w2c[c], maps.intrinsics[c], field.fg[c])
                              for c in range(len(maps.depth))])
    if len(targets) < 100:
        raise NodeError(f"{op}: only {len(targets)} foreground depth samples in {len(maps.depth)} views")
    rng = np.random.default_rng(seed)
    if len(targets) > max_targets:
        targets = targets[np.sort(rng.choice(len(targets), max_targets, replace=False))]
    h0 = float((hi - lo).max() / resolution)
    P, T, cell = regular_tet_grid(lo - 2 * h0, hi + 2 * h0, resolution + 4)
    d, _ = cKDTree(targets).query(P, workers=2, distance_upper_bound=(BAND_CELLS + 2) * cell)
    d = np.minimum(d, (BAND_CELLS + 2) * cell)
    sdf0 = np.where(field(P) > level, -d, d)
    res = optimise(P, T, sdf0, targets, cell=cell, iterations=iterations, lr=lr, sdf_reg=sdf_reg,
                   n_samples=n_samples, seed=seed)
    V, F = keep_largest(res.V, res.F, keep_components)
    return mesh_from(V, F, gaussians, op, "the initial SDF has no zero crossing (no view sees foreground)")
