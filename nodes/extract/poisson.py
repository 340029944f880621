"""Screened Poisson extraction (pymeshlab): from back-projected depth or from Gaussian centres (SuGaR),
with SuGaR's density trimming. The screened-Poisson helpers here also serve extract.surfels (surfels.py)."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import NodeError, node, progress
from splatbridge.artifacts import Cameras, Gaussians, Mesh

from .fusion import backproject
from .views import check_gaussians, mesh_from, opacities, render_maps, scene_box, shortest_axes

MIN_POINTS = 16  # Poisson needs at least a handful of oriented points
VISIBLE_TOL_SIGMAS = 3.0  # a centre is seen by a view when |z - rendered depth| < 3 σ_normal (+ 1 pixel footprint)


def screened_poisson(points: np.ndarray, normals: np.ndarray, *, depth: int, trim_quantile: float,
                     lo: np.ndarray, hi: np.ndarray, op: str, point_weight: float = 4.0,
                     samples_per_node: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """pymeshlab screened Poisson on oriented points; drop vertices whose density is below the
    ``trim_quantile`` quantile (SuGaR: 0.1) and faces outside the box [lo, hi]. Returns (V, F)."""
    import pymeshlab

    if len(points) < MIN_POINTS:
        raise NodeError(f"{op}: only {len(points)} oriented points (need >= {MIN_POINTS}); nothing to reconstruct")
    nrm = np.linalg.norm(normals, axis=1, keepdims=True)
    ok = nrm[:, 0] > 1e-12
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.asarray(points[ok], np.float64),
                               v_normals_matrix=np.asarray(normals[ok] / nrm[ok], np.float64)))
    ms.generate_surface_reconstruction_screened_poisson(depth=int(depth), pointweight=float(point_weight),
                                                        samplespernode=float(samples_per_node), preclean=True,
                                                        threads=1)
    m = ms.current_mesh()
    V = np.asarray(m.vertex_matrix(), np.float64)
    F = np.asarray(m.face_matrix(), np.int64)
    if len(F) == 0:
        raise NodeError(f"{op}: screened Poisson returned no faces from {int(ok.sum())} points")
    keep_v = np.all((V >= lo) & (V <= hi), axis=1)
    if trim_quantile > 0:
        dens = np.asarray(m.vertex_scalar_array(), np.float64)  # MeshLab stores the Poisson density as quality
        keep_v &= dens >= np.quantile(dens, trim_quantile)
    F = F[keep_v[F].all(1)]
    used = np.unique(F)
    remap = np.full(len(V), -1, np.int64)
    remap[used] = np.arange(len(used))
    return V[used], remap[F]


def _subsample(n: int, max_points: int, seed: int) -> np.ndarray:
    if n <= max_points:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, max_points, replace=False))


def orient_by_visibility(points: np.ndarray, normals: np.ndarray, tol: np.ndarray, maps) -> np.ndarray:
    """Flip each normal to face the cameras that see its point (|z - rendered depth| < tol); points no
    view sees are oriented towards the majority of camera centres. Returns (N, 3) oriented normals."""
    votes = np.zeros(len(points))
    fallback = np.zeros(len(points))
    C, H, W = maps.depth.shape
    for c in range(C):
        w2c, (fx, fy, cx, cy) = maps.w2c[c], maps.intrinsics[c]
        cam = -w2c[:3, :3].T @ w2c[:3, 3]
        pc = points @ w2c[:3, :3].T + w2c[:3, 3]
        z = pc[:, 2]
        s = np.sign(((cam - points) * normals).sum(1))
        fallback += s
        front = z > 1e-9
        u = np.full(len(points), -1, np.int64)
        v = np.full(len(points), -1, np.int64)
        u[front] = np.floor(fx * pc[front, 0] / z[front] + cx).astype(np.int64)
        v[front] = np.floor(fy * pc[front, 1] / z[front] + cy).astype(np.int64)
        inside = front & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        d = np.zeros(len(points))
        d[inside] = maps.depth[c, v[inside], u[inside]]
        pix = np.where(front, z / fx, 0.0)  # one pixel's footprint at that depth
        seen = inside & (d > 0) & (np.abs(d - z) < tol + pix)
        votes += np.where(seen, s, 0.0)
    sign = np.where(votes != 0, np.sign(votes), np.where(fallback >= 0, 1.0, -1.0))
    return normals * sign[:, None]


@node("extract.poisson", version="3", requires=("pymeshlab",), resources={"pymeshlab": 1})
def poisson(
    gaussians: Gaussians,
    cameras: Cameras,
    *,
    source: Literal["depth", "centers"] = "depth",
    depth: Annotated[int, Field(ge=4, le=14, description="Poisson octree depth (SuGaR: 10)")] = 10,
    trim_quantile: Annotated[float, Field(ge=0, lt=1, description="drop vertices below this density quantile (SuGaR: 0.1)")] = 0.1,
    alpha_min: Annotated[float, Field(ge=0, le=1, description="depth source: pixels with alpha below are skipped")] = 0.5,
    min_opacity: Annotated[float, Field(ge=0, le=1, description="centers source: prune Gaussians below this opacity (SuGaR: 0.5)")] = 0.5,
    max_points: Annotated[int, Field(gt=0, description="random subsample of the oriented points")] = 300_000,
    seed: int = 0,
) -> Mesh:
    """Screened Poisson surface from oriented points: back-projected median depth with rendered normals
    (``source: depth``), or Gaussian centres with shortest-axis normals (``centers``, SuGaR), oriented
    towards the views that see them; then SuGaR density trimming and a crop to the Gaussians' box."""
    op = "extract.poisson"
    check_gaussians(gaussians, cameras, op)
    lo, hi = scene_box(gaussians)
    maps = render_maps(gaussians, cameras, depth="median", normals=(source == "depth"), op=op)
    if source == "depth":
        pts, nrm = [], []
        for c in range(len(cameras)):
            mask = (maps.alpha[c] >= alpha_min) & (maps.depth[c] > 0)
            pts.append(backproject(maps.depth[c], maps.w2c[c], maps.intrinsics[c], mask))
            nrm.append(maps.normal[c][mask].astype(np.float64))
            progress(c + 1, len(cameras), f"{op}: back-projecting")
        P, N = np.concatenate(pts), np.concatenate(nrm)
        hint = f"alpha_min={alpha_min} leaves {len(P)} points"
    else:
        keep = opacities(gaussians) >= min_opacity
        if not keep.any():
            raise NodeError(f"{op}: no Gaussian has opacity >= min_opacity={min_opacity}")
        P = gaussians.means[keep].astype(np.float64)
        n, _ = shortest_axes(gaussians)
        sig_n = np.exp(gaussians.log_scales[keep].astype(np.float64)).min(1)
        N = orient_by_visibility(P, n[keep], VISIBLE_TOL_SIGMAS * sig_n, maps)
        hint = f"{len(P)} centres with opacity >= {min_opacity}"
    idx = _subsample(len(P), max_points, seed)
    V, F = screened_poisson(P[idx], N[idx], depth=depth, trim_quantile=trim_quantile, lo=lo, hi=hi, op=op)
    return mesh_from(V, F, gaussians, op, f"Poisson + trimming removed every face ({hint}, trim_quantile={trim_quantile})")
