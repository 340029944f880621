"""reverse.primitives: Efficient RANSAC shape detection on oriented points (see ransac.py)."""

from __future__ import annotations

import warnings
from typing import Annotated, Literal

import numpy as np
from pydantic import Field
from scipy.spatial import cKDTree

from splatbridge import InputError, node, progress
from splatbridge.artifacts import Primitives, SurfaceSamples

from . import shapes
from .ransac import efficient_ransac

PrimitiveType = Literal["plane", "sphere", "cylinder", "cone", "torus"]
# Scale- and density-aware defaults (each derived from the points, never from units):
DEFAULT_EPS_FRACTION = 0.01  # ε and cluster ε never exceed CGAL's 1 % of the bbox diagonal (DESIGN §9)
NOISE_FACTOR = 3.0  # ε = 3 robust σ of the points' residual to their local plane (3σ holds 99.7 % of the noise) ...
EPS_SPACING = 1.0  # ... but at least one median nearest-neighbour spacing (clean CAD samples have σ ≈ 0)
EPS_MIN_FRACTION = 1e-4  # ... and at least 1e-4 of the diagonal (float64 headroom; duplicate points)
SPACING_FACTOR = 2.0  # cluster ε: at least this many 90th-percentile nearest-neighbour spacings
MIN_POINTS_FLOOR = 30  # smallest primitive, in points, when min_points is not given ...
MIN_POINTS_FRACTION = 0.002  # ... or this share of the points when that is larger (bounds the search)
NOISY_MIN_POINTS_FRACTION = 0.01  # ... or, when the noise exceeds the sample spacing, CGAL's 1 %
NORMAL_NOISE_FACTOR = 3.0  # normal threshold: 3 σ of the normals' noise ...
NORMAL_MIN_DEG, NORMAL_MAX_DEG = 10.0, float(np.degrees(np.arccos(0.9)))  # ... within 10° and CGAL's |cos| 0.9
_NOISE_K = 48  # neighbours of the noise estimate: a neighbourhood wider than the noise (kNN at noise > spacing picks one noise layer)
_NOISE_QUERIES = 4000  # points (evenly strided) that enter the spacing and noise estimates
_NORMAL_K = 8  # neighbours of the PCA normal estimate for points without normals


def check_samples(samples: SurfaceSamples, where: str, min_n: int = 10) -> None:
    """Raise InputError unless the samples have enough points and unit (or all-zero: unknown) normals."""
    n = len(samples.points)
    if n == 0:
        raise InputError(f"{where}: the SurfaceSamples are empty (0 points); sample a mesh first "
                         "(reverse.mesh_samples) or check the filter that produced them")
    if n < min_n:
        raise InputError(f"{where}: needs at least {min_n} samples, got {n}")
    ln = np.linalg.norm(samples.normals, axis=1)
    if not ln.any():
        return  # no normals at all: estimated by the caller
    bad = int((np.abs(ln - 1) > 1e-3).sum())
    if bad:
        raise InputError(f"{where}: SurfaceSamples.normals must be unit length; {bad} of {n} are not "
                         f"(lengths {ln.min():.3g}..{ln.max():.3g}); normalise them or estimate normals first")


def estimate_normals(points: np.ndarray, k: int = _NORMAL_K) -> np.ndarray:
    """(N, 3) unit normals: the smallest principal axis of each point's k nearest neighbours (sign arbitrary;
    Efficient RANSAC compares |cos|)."""
    k = min(k, len(points))
    _, nb = cKDTree(points).query(points, k)
    Q = points[nb] - points[nb].mean(1, keepdims=True)
    C = np.einsum("nki,nkj->nij", Q, Q)
    return np.linalg.eigh(C)[1][:, :, 0]


def bbox_diagonal(points: np.ndarray) -> float:
    return float(np.linalg.norm(points.max(0) - points.min(0)))


def sample_stats(P: np.ndarray, normals: np.ndarray | None = None) -> dict:
    """Spacing and noise of points ``P`` (N, 3), from an evenly strided subset of ≤ ~4000 query points.

    spacing / spacing_p90 : median / 90th percentile nearest-neighbour distance, scene units
    noise : robust σ (1.4826 · median) of each query point's distance to the least-squares plane of its
    neighbours (≈ the measurement noise; on clean samples of smooth surfaces only the curvature's small
    share), scene units
    normal_noise_deg (with ``normals``) : median angle between a point's normal and its neighbours', degrees
    """
    Q = P[::max(1, len(P) // _NOISE_QUERIES)]
    k = min(_NOISE_K, len(P))
    d, nb = cKDTree(P).query(Q, k)
    nn = d[:, 1] if k > 1 else np.zeros(len(Q))
    # leave-one-out: the query point's distance to the plane of its neighbours (without itself); a plane
    # fitted through the point would absorb part of its noise and halve the estimate
    # and a quadric height field over that plane, so the surface's own curvature is not counted as noise
    # (with normals: only neighbours whose normal agrees with the query's, so the far side of a thin wall
    # and the faces across an edge stay out)
    Y = P[nb[:, 1:]]
    wt = np.ones(Y.shape[:2])
    if normals is not None:
        wt = ((normals[nb[:, 1:]] * normals[::max(1, len(P) // _NOISE_QUERIES)][:, None]).sum(-1) > 0.8).astype(float)
    wsum = np.maximum(wt.sum(1), 1.0)
    c = (Y * wt[..., None]).sum(1) / wsum[:, None]
    X = (Y - c[:, None]) * wt[..., None]
    frame = np.linalg.eigh(np.einsum("nki,nkj->nij", X, X))[1]  # columns: normal, then tangents
    L = np.einsum("nki,nij->nkj", Y - c[:, None], frame)  # local coordinates (h, u, v)
    h, u, v = L[..., 0], L[..., 1], L[..., 2]
    A = np.stack([u * u, u * v, v * v, u, v, np.ones_like(u)], -1) * wt[..., None]
    AtA = np.einsum("nki,nkj->nij", A, A) + 1e-9 * np.eye(6) * (np.abs(A).max() ** 2 + 1e-300)
    coef = np.linalg.solve(AtA, np.einsum("nki,nk->ni", A, h * wt)[..., None])[..., 0]
    q = np.einsum("ni,nij->nj", Q - c, frame)
    a = np.stack([q[:, 1] ** 2, q[:, 1] * q[:, 2], q[:, 2] ** 2, q[:, 1], q[:, 2], np.ones(len(q))], -1)
    resid = np.abs(q[:, 0] - (a * coef).sum(1))[wsum >= 12]  # enough agreeing neighbours for a quadric
    resid = resid if len(resid) else np.zeros(1)
    out = {"spacing": float(np.median(nn)), "spacing_p90": float(np.percentile(nn, 90)),
           "noise": float(1.4826 * np.median(resid) / np.sqrt(1 + 6 / max(k - 1, 1)))}
    if normals is not None:
        Nq = normals[nb]
        c = np.abs(np.einsum("nkj,nj->nk", Nq[:, 1:_NORMAL_K + 1], normals[::max(1, len(P) // _NOISE_QUERIES)]))
        out["normal_noise_deg"] = float(np.degrees(np.median(np.arccos(np.clip(np.median(c, 1), 0, 1)))))
    return out


def resolve_parameters(P: np.ndarray, epsilon: float | None, cluster_epsilon: float | None,
                       min_points: float | None, normals: np.ndarray | None = None,
                       normal_threshold: float | None = None) -> tuple[float, float, int, float]:
    """(ε, cluster ε, min points as a count, normal threshold) that reverse.primitives uses for ``P`` (N, 3).

    Every default follows from the points alone (bbox diagonal, sample spacing, noise), so a part in metres
    or inches gives the same primitives as in millimetres, and a denser sampling finds smaller faces."""
    diag = bbox_diagonal(P)
    st = sample_stats(P, normals)
    if epsilon is None:
        eps = max(NOISE_FACTOR * st["noise"], EPS_SPACING * st["spacing"], EPS_MIN_FRACTION * diag)
        eps = min(eps, DEFAULT_EPS_FRACTION * diag)
    else:
        eps = epsilon
    if cluster_epsilon is None:
        # never below the sampling: a cluster ε under the point spacing shatters a sparse surface
        ceps = max(min(DEFAULT_EPS_FRACTION * diag, 4 * SPACING_FACTOR * st["spacing_p90"]), SPACING_FACTOR * st["spacing_p90"], eps)
    else:
        ceps = cluster_epsilon
    if min_points is None:
        # a cloud noisier than its spacing cannot resolve small faces, and its noise tails beyond ε would
        # become layers of spurious primitives: there the smallest primitive is CGAL's 1 % of the points
        frac = MIN_POINTS_FRACTION if st["noise"] <= st["spacing"] else NOISY_MIN_POINTS_FRACTION
        n_min = max(MIN_POINTS_FLOOR, int(round(frac * len(P))))
    else:
        n_min = int(round(min_points * len(P)))
    if normal_threshold is None:
        ang = np.clip(NORMAL_NOISE_FACTOR * st.get("normal_noise_deg", 90.0), NORMAL_MIN_DEG, NORMAL_MAX_DEG)
        cos_min = float(np.cos(np.radians(ang)))
    else:
        cos_min = normal_threshold
    return eps, ceps, max(3, n_min), cos_min


@node("reverse.primitives", version="2")
def primitives(
    samples: SurfaceSamples,
    *,
    epsilon: Annotated[float | None, Field(gt=0, description="max point-to-surface distance of an inlier, scene units; None: 3 σ of the sample noise, at least one median sample spacing, at most 1 % of the bbox diagonal")] = None,
    cluster_epsilon: Annotated[float | None, Field(gt=0, description="max gap inside one connected inlier region, scene units; None: 8 sample spacings (90th percentile) capped at 1 % of the bbox diagonal, at least 2 spacings and ε")] = None,
    normal_threshold: Annotated[float | None, Field(gt=0, lt=1, description="min |cos| between point and surface normal of an inlier; None: from the normals' noise (3 σ of the angle between neighbours' normals, 10°..25.8°, i.e. |cos| 0.985..0.9)")] = None,
    min_points: Annotated[float | None, Field(gt=0, le=1, description="smallest primitive, as a fraction of the points; None: 30 points or 0.2 % of them, whichever is more (small holes stay findable at any cloud size); 1 % when the noise exceeds the sample spacing")] = None,
    probability: Annotated[float, Field(gt=0, lt=1, description="accepted probability of missing a larger candidate (stop rule)")] = 0.05,
    types: Annotated[list[PrimitiveType], Field(min_length=1, description="primitive types to detect")] = ["plane", "sphere", "cylinder", "cone", "torus"],
    seed: int = 0,
) -> Primitives:
    """Detect planes, spheres, cylinders, cones and tori in oriented points (Efficient RANSAC, Schnabel 2007).

    Items, in extraction order: {"type", "params", "inliers" (sample indices), "n_inliers", "rms"
    (scene units)}; params per type: plane {normal, d} (n·x + d = 0); sphere {center, radius};
    cylinder {point, axis, radius, extent [h_min, h_max] along the axis from point}; cone {apex, axis
    (into the nappe), half_angle (rad), half_angle_deg, extent}; torus {center, axis, major_radius,
    minor_radius}. ``leftover`` lists the samples no primitive explains (for reverse.nurbs).
    """
    check_samples(samples, "reverse.primitives")
    P, N = samples.points, samples.normals
    diag = bbox_diagonal(P)
    if diag <= 0:
        raise InputError("reverse.primitives: all samples coincide (bbox diagonal 0)")
    if not np.linalg.norm(N, axis=1).any():
        N = estimate_normals(P)
        msg = (f"reverse.primitives: the {len(P)} samples have no normals (all zero); estimated them from "
               f"{_NORMAL_K} nearest neighbours (PCA, unoriented)")
        warnings.warn(msg, UserWarning, stacklevel=2)
        progress(0, len(P), msg)
    eps, ceps, n_min, cos_min = resolve_parameters(P, epsilon, cluster_epsilon, min_points, N, normal_threshold)
    res = efficient_ransac(P, N, epsilon=eps, cluster_epsilon=ceps, normal_threshold=cos_min,
                           min_points=n_min, probability=probability, types=tuple(dict.fromkeys(types)),
                           seed=seed, progress=progress)
    items = []
    for it in res.items:
        idx = np.sort(it["inliers"])
        items.append({"type": it["type"], "params": shapes.to_dict(it["type"], it["params"], P[idx]),
                      "inliers": idx.tolist(), "n_inliers": int(len(idx)), "rms": it["rms"]})
    progress(len(P), len(P), f"{len(items)} primitives")
    return Primitives(items, n_points=len(P), leftover=np.sort(res.leftover).tolist())
