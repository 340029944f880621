"""Efficient RANSAC (Schnabel, Wahl, Klein 2007) for planes, spheres, cylinders, cones and tori.

Candidates come from minimal samples of points + normals drawn locally (the later points of a sample
come from the octree cell of the first one, at a random level). Every candidate is scored on a small
random subset of the remaining points; the best few are re-scored on a larger subset and the very best
exactly, as the largest connected component (3-D grid at cluster ε) of the points within ε whose normals
deviate less than the normal threshold. The best candidate is extracted once the probability of having
missed a larger one, (1 - P(n))^s with P(n) = n / (N·d·2^(k-1)), drops below ``probability``; it is then
refitted by least squares (scipy) and simplified to a lower type when that explains the same inliers.
The loop ends when even a shape of ``min_points`` would have been found with that confidence.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from . import shapes

# subset sizes for the candidate scoring cascade (Schnabel's subset scoring, simplified to three tiers)
_SUBSET_SMALL = 384
_SUBSET_LARGE = 4096
_TOP_LARGE = 48  # candidates re-scored on the large subset
_TOP_EXACT = 6  # candidates scored exactly (all remaining points + connected components)
_BATCH = 400  # localised draws per batch (each draw gives one candidate per type)
_MAX_DRAWS = 60000  # safety cap on draws per extraction round
_REFIT_POINTS = 2000  # at most this many inliers enter the least-squares refit
_REFIT_ROUNDS = 6  # refit / re-collect rounds at most
_SELECT_POINTS = 500  # ... and the rival-type fits of the model selection
_SIMPLER = {"sphere": ("plane",), "cylinder": ("plane",), "cone": ("plane", "cylinder"),
            "torus": ("plane", "sphere", "cylinder")}
_SELECT_TIGHT = 0.25  # a fit with RMS below 0.25 ε meets only these rivals (a short band of a cylinder is
# also a sphere within ε, so a sphere always meets the cylinder; nothing more complex can fit better)
_TIGHT_RIVALS = {"plane": (), "sphere": ("plane", "cylinder"), "cylinder": ("plane",), "cone": ("plane", "cylinder"),
                 "torus": ("plane", "sphere", "cylinder")}
_MAX_RADIUS = 5.0  # curved fits with a radius above 5× the cloud's extent lose to a plane fit
_SIMPLER_KEEP = 0.98  # a rival type must explain this share of the chosen one's inliers
_RMS_SLACK, _RMS_FLOOR = 1.25, 0.02  # ... and have RMS <= 1.25 · best RMS + 0.02 ε to win by simplicity
_REASSIGN_GAIN = 0.05  # a point moves to another primitive only when that is closer by 5 % of ε (no ping-pong
# between coincident surfaces such as two coaxial cylinders of one radius)
_TAIL_RMS, _TAIL_REACH = 0.3, 2.5  # noise tails: beside a primitive with RMS > 0.3 ε, within 2.5 ε of it
_TIGHT_MIN = 0.1  # the noise-adaptive extraction distance never drops below 0.1 ε


@dataclass
class RansacResult:
    items: list[dict] = field(default_factory=list)  # type, params (flat row), inliers (global idx), rms
    leftover: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    n_draws: int = 0


def largest_component(points: np.ndarray, cell: float) -> np.ndarray:
    """Indices of the largest 26-connected component of ``points`` (M, 3) on a grid of size ``cell``."""
    if len(points) == 0:
        return np.zeros(0, np.int64)
    lo = points.min(0)
    ijk = np.floor((points - lo) / cell).astype(np.int64)
    shape = ijk.max(0) + 1
    while np.prod(shape.astype(float)) > 3e7:  # keep the dense label grid bounded
        cell *= 1.5
        ijk = np.floor((points - lo) / cell).astype(np.int64)
        shape = ijk.max(0) + 1
    grid = np.zeros(tuple(shape), bool)
    grid[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
    lab, n = ndimage.label(grid, structure=np.ones((3, 3, 3), bool))
    if n <= 1:
        return np.arange(len(points))
    pl = lab[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    best = np.argmax(np.bincount(pl, minlength=n + 1)[1:]) + 1
    return np.flatnonzero(pl == best)


class _Octree:
    """Cell keys of the remaining points at each level, sorted, for drawing points from one cell."""

    def __init__(self, points: np.ndarray, lo: np.ndarray, size: float, depth: int):
        self.levels = []
        for lev in range(1, depth + 1):
            n = 2 ** lev
            ijk = np.clip(np.floor((points - lo) / size * n).astype(np.int64), 0, n - 1)
            key = (ijk[:, 0] * n + ijk[:, 1]) * n + ijk[:, 2]
            order = np.argsort(key, kind="stable")
            self.levels.append((key, order, key[order]))

    def draw(self, rng: np.random.Generator, first: np.ndarray, k: int) -> np.ndarray:
        """(B, k) local indices: ``first`` plus k-1 points from its cell at a random level."""
        B = len(first)
        out = np.empty((B, k), np.int64)
        out[:, 0] = first
        lev = rng.integers(0, len(self.levels), B)
        for li, (key, order, skey) in enumerate(self.levels):
            sel = np.flatnonzero(lev == li)
            if not len(sel):
                continue
            kk = key[first[sel]]
            a = np.searchsorted(skey, kk, "left")
            b = np.searchsorted(skey, kk, "right")
            off = (rng.random((len(sel), k - 1)) * (b - a)[:, None]).astype(np.int64)
            out[sel, 1:] = order[a[:, None] + off]
        return out


def _count(kind, params, P, N, eps, cos_min, chunk=2_000_000):
    """Inlier counts (C,) of candidates on a point subset, chunked to bound memory."""
    C = len(params)
    out = np.zeros(C, np.int64)
    step = max(1, chunk // max(len(P), 1))
    for s in range(0, C, step):
        out[s:s + step] = shapes.inlier_mask(kind, params[s:s + step], P, N, eps, cos_min).sum(1)
    return out


def _inliers(kind, p, P, N, eps, cos_min, cell):
    """Local indices of the largest connected component of the inliers of one primitive."""
    idx = np.flatnonzero(shapes.inlier_mask(kind, p[None], P, N, eps, cos_min)[0])
    return idx[largest_component(P[idx], cell)] if len(idx) else idx


def _refit(kind, p, P, N, idx, eps, cos_min, cell, rng):
    """Least-squares refit on the inliers and re-collect them, until the inlier set stops growing (a
    candidate from a minimal sample often covers only part of its surface); returns (params, idx)."""
    for _ in range(_REFIT_ROUNDS):
        sub = idx if len(idx) <= _REFIT_POINTS else rng.choice(idx, _REFIT_POINTS, replace=False)
        try:
            q = shapes.refit(kind, p, P[sub], f_scale=eps / 2)
        except (ValueError, np.linalg.LinAlgError):
            break
        if not np.all(np.isfinite(q)):
            break
        q = shapes.canonical(kind, q, P[sub])
        j = _inliers(kind, q, P, N, eps, cos_min, cell)
        if len(j) < 0.9 * len(idx):  # the refit drifted off the shape: keep what we had
            break
        grew = len(j) > 1.01 * len(idx)
        p, idx = q, j
        if not grew:
            break
    return p, idx


def _simpler_start(kind, simple, p, X):
    """Initial params of a simpler type for the points X of a primitive of type ``kind``."""
    if simple == "plane":
        c = X.mean(0)
        n = np.linalg.svd(X - c, full_matrices=False)[2][2]
        return np.concatenate([n, [-n @ c]])
    if simple == "sphere":
        c = p[:3]
        return np.concatenate([c, [np.median(np.linalg.norm(X - c, axis=1))]])
    if simple == "cylinder":
        if kind == "cone":
            a, w = p[:3], p[3:6]
        else:  # torus: the spine's tangent at the inliers' centroid
            w0 = p[3:6]
            m = X.mean(0) - p[:3]
            radial = m - (m @ w0) * w0
            radial /= max(np.linalg.norm(radial), 1e-12)
            a, w = p[:3] + p[6] * radial, np.cross(w0, radial)
        v = X - a
        rho = np.linalg.norm(v - np.outer(v @ w, w), axis=1)
        return np.concatenate([a, w, [np.median(rho)]])
    raise ValueError(simple)


def _radius(t, q) -> float:
    return float({"sphere": q[3] if len(q) > 3 else 0, "cylinder": q[6] if len(q) > 6 else 0,
                  "torus": q[6] if len(q) > 6 else 0}.get(t, 0.0))


def _select_type(kind, p, pool, P, N, idx, eps, cos_min, rng, allowed, size=np.inf):
    """Model selection on an accepted inlier set: refit every type (started from its best pool candidate,
    or from the complex shape for simpler types) and keep the simplest one whose RMS is within noise of
    the best. A short cylinder band is also a sphere, a plane patch a huge sphere: RMS tells them apart."""
    sub = idx if len(idx) <= _SELECT_POINTS else rng.choice(idx, _SELECT_POINTS, replace=False)
    X, Nx = P[sub], N[sub]
    probe = sub if len(sub) <= 300 else rng.choice(sub, 300, replace=False)
    fits = {}
    d, c = shapes.distances(kind, p[None], X, Nx)
    fits[kind] = (p, float(np.sqrt((d[0] ** 2).mean())), float(((d[0] < eps) & (c[0] > cos_min)).mean()))
    tight_fit = fits[kind][1] <= _SELECT_TIGHT * eps
    for t in allowed:
        if t == kind:
            continue
        if tight_fit and t not in _TIGHT_RIVALS[kind]:
            continue  # a fit within noise is only challenged by simpler types (and a sphere by a cylinder)
        starts = []
        if t in _SIMPLER.get(kind, ()):
            try:
                starts.append(_simpler_start(kind, t, p, X))
            except (ValueError, np.linalg.LinAlgError):
                pass
        if len(pool.get(t, ())):
            cnt = _count(t, pool[t], P[probe], N[probe], eps, cos_min)
            j = int(np.argmax(cnt))
            if cnt[j] >= 0.5 * len(probe):
                starts.append(pool[t][j])
        for q0 in starts:
            try:
                q = shapes.canonical(t, shapes.refit(t, q0, X, f_scale=eps / 2, max_nfev=40), X)
            except (ValueError, np.linalg.LinAlgError):
                continue
            if not np.all(np.isfinite(q)):
                continue
            d, c = shapes.distances(t, q[None], X, Nx)
            cand = (q, float(np.sqrt((d[0] ** 2).mean())), float(((d[0] < eps) & (c[0] > cos_min)).mean()))
            if t not in fits or cand[1] < fits[t][1]:
                fits[t] = cand
    frac_ref = fits[kind][2]
    # a curved fit far larger than the whole cloud is a flat face in disguise (it also takes the start of
    # a neighbouring fillet, which the plane cannot): it never wins while a plane fit exists
    huge = {t for t, f in fits.items() if _radius(t, f[0]) > _MAX_RADIUS * size} if "plane" in fits else set()
    ok = {t: f for t, f in fits.items() if f[2] >= _SIMPLER_KEEP * frac_ref and t not in huge}
    if not ok:
        ok = {t: f for t, f in fits.items() if t not in huge} or fits
    rms_min = min(f[1] for f in ok.values())
    for t in shapes.TYPES:  # simplest first
        if t in ok and ok[t][1] <= _RMS_SLACK * rms_min + _RMS_FLOOR * eps:
            return t, ok[t][0]
    return kind, p


def _tight_inliers(kind, p, P, N, idx, eps, cos_min, cell):
    """Re-collect inliers within a noise-adaptive distance: 3 robust sigmas of the fit, in [0.1 ε, ε].

    On clean data this keeps a plane from swallowing the tangent-continuous start of a fillet (the points
    within ε of the plane but clearly off it); on noisy data the bound is ε, as in CGAL."""
    d, _ = shapes.distances(kind, p[None], P[idx], N[idx])
    sigma = 1.4826 * float(np.median(d[0]))
    tight = float(np.clip(3 * sigma, _TIGHT_MIN * eps, eps))
    return _inliers(kind, p, P, N, tight, cos_min, cell)


def _noise_tail(items, kind, X, Nx, eps, cos_min) -> bool:
    """True when a new shape is the noise beyond ε of a noisy primitive already found: most of its points lie
    within ``_TAIL_REACH`` ε of that primitive (same type, RMS above ``_TAIL_RMS`` ε). Clean fits (RMS ≈ 0)
    have no tails, so thin walls (parallel faces closer than 2 ε) stay apart."""
    for it in items:
        if it["type"] != kind or it["rms"] < _TAIL_RMS * eps:
            continue
        d, c = shapes.distances(kind, it["params"][None], X, Nx)
        if ((d[0] < _TAIL_REACH * eps) & (c[0] > cos_min)).mean() > 0.8:
            return True
    return False


def merge_duplicates(items, points, normals, eps, cos_min, cell, rng):
    """Merge primitives of one type that describe one surface and touch (a region split by the stop rule).

    Two coaxial cylinders of one radius that do not touch (a shaft on both sides of a flange) stay apart:
    they are different B-rep faces."""
    from scipy.spatial import cKDTree

    merged = True
    while merged and len(items) > 1:
        merged = False
        for a in range(len(items)):
            for b in range(len(items)):
                A, B = items[a], items[b]
                if a == b or A["type"] != B["type"] or len(B["inliers"]) > len(A["inliers"]):
                    continue
                d, c = shapes.distances(A["type"], A["params"][None], points[B["inliers"]], normals[B["inliers"]])
                if ((d[0] < eps) & (c[0] > cos_min)).mean() < 0.9:
                    continue
                gap = cKDTree(points[A["inliers"]]).query(points[B["inliers"]], distance_upper_bound=2 * cell)[0]
                if not np.isfinite(gap).any():
                    continue
                idx = np.union1d(A["inliers"], B["inliers"])
                sub = idx if len(idx) <= _REFIT_POINTS else rng.choice(idx, _REFIT_POINTS, replace=False)
                q = shapes.canonical(A["type"], shapes.refit(A["type"], A["params"], points[sub], f_scale=eps / 2), points[sub])
                dd, _ = shapes.distances(A["type"], q[None], points[idx], normals[idx])
                items[a] = {**A, "params": q, "inliers": idx, "rms": float(np.sqrt((dd[0] ** 2).mean()))}
                del items[b]
                merged = True
                break
            if merged:
                break
    return items


def reassign(items, points, normals, eps, cos_min):
    """Give each assigned point to the primitive it lies closest to (among those it is an inlier of)."""
    if len(items) < 2:
        return items
    owner = np.full(len(points), -1)
    for k, it in enumerate(items):
        owner[it["inliers"]] = k
    pts = np.flatnonzero(owner >= 0)
    D = np.full((len(items), len(pts)), np.inf)
    for k, it in enumerate(items):
        d, c = shapes.distances(it["type"], it["params"][None], points[pts], normals[pts])
        D[k] = np.where(c[0] > cos_min, d[0], np.inf)
    cur = owner[pts]
    dcur = D[cur, np.arange(len(pts))]
    best = np.argmin(D, axis=0)
    move = (D[best, np.arange(len(pts))] < dcur - _REASSIGN_GAIN * eps) & (D[best, np.arange(len(pts))] < eps)
    owner[pts[move]] = best[move]
    out = []
    for k, it in enumerate(items):
        inl = np.flatnonzero(owner == k)
        if len(inl) < 3:
            continue
        d, _ = shapes.distances(it["type"], it["params"][None], points[inl], normals[inl])
        out.append({**it, "inliers": inl, "rms": float(np.sqrt((d[0] ** 2).mean()))})
    return out


_CONTROLLER: list = []


def _blas_controller():
    """threadpoolctl's controller, built once (inspecting the loaded libraries costs ~10 ms a call)."""
    if not _CONTROLLER:
        try:
            from threadpoolctl import ThreadpoolController
            _CONTROLLER.append(ThreadpoolController())
        except ImportError:
            _CONTROLLER.append(None)
    return _CONTROLLER[0]


def efficient_ransac(points: np.ndarray, normals: np.ndarray, *, epsilon: float, cluster_epsilon: float,
                     normal_threshold: float, min_points: int, probability: float, types: tuple[str, ...],
                     seed: int = 0, progress=None) -> RansacResult:
    """Run Efficient RANSAC; ``points``/``normals`` (N, 3) float64, returns primitives in extraction order.

    BLAS runs single-threaded inside: the refits factor small tall matrices (≤ 2000 × 7) thousands of
    times, where OpenBLAS threads cost up to 25× more than they give (and more on a loaded machine)."""
    ctl = _blas_controller()
    if ctl is None:  # threadpoolctl is optional: without it BLAS keeps its own thread count
        return _efficient_ransac(points, normals, epsilon=epsilon, cluster_epsilon=cluster_epsilon,
                                 normal_threshold=normal_threshold, min_points=min_points,
                                 probability=probability, types=types, seed=seed, progress=progress)
    with ctl.limit(limits=1, user_api="blas"):
        return _efficient_ransac(points, normals, epsilon=epsilon, cluster_epsilon=cluster_epsilon,
                                 normal_threshold=normal_threshold, min_points=min_points,
                                 probability=probability, types=types, seed=seed, progress=progress)


def _efficient_ransac(points, normals, *, epsilon, cluster_epsilon, normal_threshold, min_points, probability,
                      types, seed=0, progress=None) -> RansacResult:
    rng = np.random.default_rng(seed)
    Npts = len(points)
    lo, hi = points.min(0), points.max(0)
    size = float((hi - lo).max()) * (1 + 1e-9) + 1e-12
    depth = int(np.clip(np.floor(np.log2(size / (2 * cluster_epsilon))), 1, 10))
    k_stop = 3  # minimal sample size in the stop rule (Schnabel's P(n) = n / (N d 2^(k-1)))
    kdraw = max(shapes.DRAW[t] for t in types)
    remaining = np.arange(Npts)
    res = RansacResult()
    failures = 0

    def p_found(n, N):
        return min(1.0, n / (N * depth * 2 ** (k_stop - 1)))

    while len(remaining) >= min_points:
        P, N = points[remaining], normals[remaining]
        Nr = len(remaining)
        tree = _Octree(P, lo, size, depth)
        perm = rng.permutation(Nr)
        small, large = perm[:_SUBSET_SMALL], perm[:_SUBSET_LARGE]
        scale_small, scale_large = Nr / len(small), Nr / len(large)
        pool = {t: np.zeros((0, shapes.N_PARAMS[t])) for t in types}
        est = {t: np.zeros(0) for t in types}
        draws = 0
        exact_cache: dict[tuple[str, int], int] = {}
        est_demote: dict[tuple[str, int], int] = {}
        best = None
        while True:
            first = rng.integers(0, Nr, _BATCH)
            S = tree.draw(rng, first, kdraw)
            draws += _BATCH
            for t in types:
                k = shapes.DRAW[t]
                Ps, Ns = P[S[:, :k]], N[S[:, :k]]
                prm, ok = shapes.candidates(t, Ps, Ns, size * np.sqrt(3))
                if ok.any():  # the sample itself must fit its candidate (normals too)
                    d, c = shapes.distances(t, prm[ok], Ps[ok], Ns[ok])
                    good = np.flatnonzero(ok)[((d < epsilon) & (c > normal_threshold)).all(1)]
                    prm = prm[good]
                else:
                    prm = prm[:0]
                if len(prm):
                    sc = _count(t, prm, P[small], N[small], epsilon, normal_threshold) * scale_small
                    pool[t] = np.concatenate([pool[t], prm])
                    est[t] = np.concatenate([est[t], sc])
            # cascade: the top candidates by the small subset -> large subset -> exact
            allc = [(t, i, est[t][i]) for t in types for i in np.argsort(-est[t])[:_TOP_LARGE]]
            allc.sort(key=lambda x: -x[2])
            allc = allc[:_TOP_LARGE]
            large_sc = []
            for t in types:  # one vectorised call per type
                sel = [i for tt, i, _ in allc if tt == t]
                if sel:
                    cnt = _count(t, pool[t][sel], P[large], N[large], epsilon, normal_threshold) * scale_large
                    # a candidate already scored exactly ranks by its exact count: the subset estimates
                    # ignore connectivity, so coplanar fragments (the bottoms of a row of holes) would
                    # otherwise hold the exact slots every batch and hide the shapes behind them
                    large_sc += [(float(exact_cache.get((t, int(i)), c)), t, i) for c, i in zip(cnt, sel)]
            large_sc.sort(key=lambda x: -x[0])
            for t, i in list(est_demote):
                est[t][i] = est_demote.pop((t, i))
            best = None
            # once the remaining points fit in the large subset its counts are exact but for connectivity:
            # score all its candidates exactly (cheap at that size), so fragments cannot crowd out shapes
            n_exact = _TOP_EXACT if Nr > _SUBSET_LARGE else _TOP_LARGE
            for n_est, t, i in large_sc[:n_exact]:
                key = (t, int(i))
                if key not in exact_cache:
                    exact_cache[key] = len(_inliers(t, pool[t][i], P, N, epsilon, normal_threshold, cluster_epsilon))
                n = exact_cache[key]
                est_demote[key] = n  # the next batches rank it by what it really holds
                if best is None or n > best[0]:
                    best = (n, t, int(i))
            n_best = best[0] if best else 0
            if progress is not None:
                progress(Npts - Nr, Npts, f"{len(res.items)} primitives, {draws} draws")
            if n_best >= min_points and (1 - p_found(n_best, Nr)) ** draws < probability:
                break
            if (1 - p_found(min_points, Nr)) ** draws < probability or draws >= _MAX_DRAWS:
                break
        res.n_draws += draws
        if best is None or best[0] < min_points:
            break
        n, t, i = best
        p = pool[t][i]
        idx = _inliers(t, p, P, N, epsilon, normal_threshold, cluster_epsilon)
        p, idx = _refit(t, p, P, N, idx, epsilon, normal_threshold, cluster_epsilon, rng)
        t, p = _select_type(t, p, pool, P, N, idx, epsilon, normal_threshold, rng, types, size)
        idx = _tight_inliers(t, p, P, N, idx, epsilon, normal_threshold, cluster_epsilon)
        if len(idx) < min_points:
            failures += 1
            if failures > 5:
                break
            continue
        d, _ = shapes.distances(t, p[None], P[idx], N[idx])
        keep = np.ones(Nr, bool)
        if not _noise_tail(res.items, t, P[idx], N[idx], epsilon, normal_threshold):
            res.items.append({"type": t, "params": p, "inliers": remaining[idx], "rms": float(np.sqrt((d ** 2).mean()))})
        # (a noise tail's points leave the search unassigned: they belong to a surface already found)
        keep[idx] = False
        remaining = remaining[keep]
    res.items = reassign(res.items, points, normals, epsilon, normal_threshold)
    res.items = merge_duplicates(res.items, points, normals, epsilon, normal_threshold, cluster_epsilon, rng)
    assigned = np.zeros(Npts, bool)
    for it in res.items:
        assigned[it["inliers"]] = True
    res.leftover = np.flatnonzero(~assigned)
    return res
