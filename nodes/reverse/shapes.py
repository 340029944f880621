"""Primitive shape models for Efficient RANSAC: minimal-sample candidates, distances, least-squares refit.

Each type is a flat float64 parameter row (C candidates at once, vectorised):

plane    : [nx, ny, nz, d]                    n·x + d = 0, |n| = 1
sphere   : [cx, cy, cz, r]
cylinder : [ax, ay, az, wx, wy, wz, r]        a = a point on the axis, w = unit axis direction
cone     : [ax, ay, az, wx, wy, wz, theta]    a = apex, w = unit axis pointing into the nappe, theta = half-angle (rad)
torus    : [cx, cy, cz, wx, wy, wz, R, r]     R = major (spine) radius, r = minor (tube) radius

``distances(type, params (C, P), points (M, 3), normals (M, 3))`` gives the Euclidean distance to the
surface (C, M) and |cos| between the point normal and the surface normal at the closest point (C, M).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

TYPES = ("plane", "sphere", "cylinder", "cone", "torus")
N_PARAMS = {"plane": 4, "sphere": 4, "cylinder": 7, "cone": 7, "torus": 8}
MIN_SAMPLE = {"plane": 3, "sphere": 2, "cylinder": 2, "cone": 3, "torus": 4}
# points drawn per candidate: the minimal sample plus one for verification (Schnabel 2007, §4.1)
DRAW = {"plane": 3, "sphere": 3, "cylinder": 3, "cone": 3, "torus": 4}
# cones flatter/steeper than this are planes/cylinders in disguise and are rejected as candidates
CONE_MIN_ANGLE = np.deg2rad(3.0)
CONE_MAX_ANGLE = np.deg2rad(85.0)
_TINY = 1e-12
_FLAT_COS = np.cos(np.deg2rad(1.0))  # a torus sample whose normals all agree within this is a flat patch


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, _TINY)


# --------------------------------------------------------------------------------------------------
# distances


def distances(kind: str, params: np.ndarray, points: np.ndarray, normals: np.ndarray):
    """(dist (C, M), abs_cos (C, M)) of M points/normals against C candidates of one type."""
    p = np.atleast_2d(params)
    P = points if points.ndim == 3 else points[None, :, :]  # (C, M, 3) pairs candidate c with its own points
    Nn = normals if normals.ndim == 3 else normals[None, :, :]
    if kind == "plane":
        n = p[:, None, :3]
        sd = (P * n).sum(-1) + p[:, 3:4]
        return np.abs(sd), np.abs((Nn * n).sum(-1))
    if kind == "sphere":
        v = P - p[:, None, :3]
        rho = np.linalg.norm(v, axis=-1)
        cos = (v * Nn).sum(-1) / np.maximum(rho, _TINY)
        return np.abs(rho - p[:, 3:4]), np.abs(cos)
    a, w = p[:, None, :3], p[:, None, 3:6]
    v = P - a
    h = (v * w).sum(-1)
    q = v - h[..., None] * w
    rho = np.linalg.norm(q, axis=-1)
    qn = (q * Nn).sum(-1) / np.maximum(rho, _TINY)  # cos to the radial direction
    wn = (w * Nn).sum(-1)
    if kind == "cylinder":
        return np.abs(rho - p[:, 6:7]), np.abs(qn)
    if kind == "cone":
        th = p[:, 6:7]
        c, s = np.cos(th), np.sin(th)
        along = h * c + rho * s  # coordinate along the generator line
        d_line = np.abs(rho * c - h * s)
        d_apex = np.sqrt(h * h + rho * rho)
        d = np.where(along >= 0, d_line, d_apex)
        return d, np.abs(qn * c - wn * s)
    if kind == "torus":
        R, r = p[:, 6:7], p[:, 7:8]
        dr = rho - R
        t = np.sqrt(dr * dr + h * h)
        cos = (dr * qn + h * wn) / np.maximum(t, _TINY)
        return np.abs(t - r), np.abs(cos)
    raise ValueError(kind)


def inlier_mask(kind: str, params: np.ndarray, points: np.ndarray, normals: np.ndarray, eps: float,
                cos_min: float) -> np.ndarray:
    """(C, M) bool: point within ``eps`` of candidate and |cos| of normals above ``cos_min``.

    The same test as ``distances`` for M shared points, computed from (C, 3) × (3, M) products (BLAS)
    instead of (C, M, 3) temporaries: |v|² = |x|² - 2 x·a + |a|², h = x·w - a·w, ρ² = |v|² - h²."""
    p = np.atleast_2d(params)
    PT, NT = points.T, normals.T
    if kind == "plane":
        n = p[:, :3]
        return (np.abs(n @ PT + p[:, 3:4]) < eps) & (np.abs(n @ NT) > cos_min)
    a = p[:, :3]
    xx = np.einsum("ij,ij->i", points, points)[None]
    xn = np.einsum("ij,ij->i", points, normals)[None]
    vv = xx - 2.0 * (a @ PT) + (a * a).sum(1)[:, None]  # |x - a|²
    vn = xn - a @ NT  # (x - a)·n
    if kind == "sphere":
        rho = np.sqrt(np.maximum(vv, 0.0))
        return (np.abs(rho - p[:, 3:4]) < eps) & (np.abs(vn) > cos_min * rho)
    w = p[:, 3:6]
    h = w @ PT - (a * w).sum(1)[:, None]
    rho = np.sqrt(np.maximum(vv - h * h, 0.0))
    wn = w @ NT
    qn_rho = vn - h * wn  # q·n = ρ · cos to the radial direction
    if kind == "cylinder":
        return (np.abs(rho - p[:, 6:7]) < eps) & (np.abs(qn_rho) > cos_min * rho)
    if kind == "cone":
        c, s = np.cos(p[:, 6:7]), np.sin(p[:, 6:7])
        along = h * c + rho * s
        d = np.where(along >= 0, np.abs(rho * c - h * s), np.sqrt(np.maximum(vv, 0.0)))
        return (d < eps) & (np.abs(qn_rho * c - wn * s * rho) > cos_min * rho)
    if kind == "torus":
        dr = rho - p[:, 6:7]
        t = np.sqrt(dr * dr + h * h)
        # cos = (dr qn + h wn) / t with qn = qn_rho / ρ
        return (np.abs(t - p[:, 7:8]) < eps) & (np.abs(dr * qn_rho + h * wn * rho) > cos_min * t * rho)
    raise ValueError(kind)


def surface_normals(kind: str, params: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(M, 3) outward-or-inward unit surface normal at the closest surface point of each point."""
    p = np.asarray(params, float)
    if kind == "plane":
        return np.broadcast_to(p[:3], points.shape).copy()
    if kind == "sphere":
        return _unit(points - p[:3])
    a, w = p[:3], p[3:6]
    v = points - a
    h = v @ w
    q = v - h[:, None] * w
    qh = _unit(q)
    if kind == "cylinder":
        return qh
    if kind == "cone":
        return _unit(np.cos(p[6]) * qh - np.sin(p[6]) * w)
    dr = np.linalg.norm(q, axis=1) - p[6]
    return _unit(dr[:, None] * qh + h[:, None] * w)


# --------------------------------------------------------------------------------------------------
# minimal-sample candidates: P, N (B, k, 3) -> params (B, n_params), ok (B,)


def _closest_between_lines(p1, d1, p2, d2):
    """Midpoint of the common perpendicular of lines p1 + t d1 and p2 + s d2 (B, 3), and validity."""
    w0 = p1 - p2
    a = (d1 * d1).sum(-1)
    b = (d1 * d2).sum(-1)
    c = (d2 * d2).sum(-1)
    d = (d1 * w0).sum(-1)
    e = (d2 * w0).sum(-1)
    den = a * c - b * b
    ok = den > 1e-6
    den = np.where(ok, den, 1.0)
    t = (b * e - c * d) / den
    s = (a * e - b * d) / den
    return 0.5 * ((p1 + t[:, None] * d1) + (p2 + s[:, None] * d2)), ok


def candidates(kind: str, P: np.ndarray, N: np.ndarray, scale: float):
    """Candidate params from minimal samples; ``scale`` (bbox diagonal) bounds sizes of sane shapes."""
    B = len(P)
    if kind == "plane":
        n = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
        ln = np.linalg.norm(n, axis=1)
        ok = ln > 1e-9 * scale * scale
        n = n / np.maximum(ln, _TINY)[:, None]
        return np.concatenate([n, -(n * P[:, 0]).sum(-1, keepdims=True)], 1), ok
    if kind == "sphere":
        c, ok = _closest_between_lines(P[:, 0], N[:, 0], P[:, 1], N[:, 1])
        r = 0.5 * (np.linalg.norm(P[:, 0] - c, axis=1) + np.linalg.norm(P[:, 1] - c, axis=1))
        ok &= (r < 2 * scale) & (r > 1e-6 * scale)
        return np.concatenate([c, r[:, None]], 1), ok
    if kind == "cylinder":
        w = np.cross(N[:, 0], N[:, 1])
        lw = np.linalg.norm(w, axis=1)
        ok = lw > 1e-3
        w = w / np.maximum(lw, _TINY)[:, None]
        # project both normal lines onto the plane ⊥ w and intersect them there
        def proj(x):
            return x - (x * w).sum(-1, keepdims=True) * w
        a, ok2 = _closest_between_lines(proj(P[:, 0]), proj(N[:, 0]), proj(P[:, 1]), proj(N[:, 1]))
        r = 0.5 * (np.linalg.norm(proj(P[:, 0] - a), axis=1) + np.linalg.norm(proj(P[:, 1] - a), axis=1))
        ok &= ok2 & (r < 2 * scale) & (r > 1e-6 * scale)
        return np.concatenate([a, w, r[:, None]], 1), ok
    if kind == "cone":
        # apex = intersection of the three tangent planes
        A = N[:, :3]
        b = (N[:, :3] * P[:, :3]).sum(-1)
        det = np.linalg.det(A)
        ok = np.abs(det) > 1e-6
        A = np.where(ok[:, None, None], A, np.eye(3)[None])
        apex = np.linalg.solve(A, b[..., None])[..., 0]
        u = _unit(P[:, :3] - apex[:, None])
        w = np.cross(u[:, 1] - u[:, 0], u[:, 2] - u[:, 0])
        lw = np.linalg.norm(w, axis=1)
        ok &= lw > 1e-9
        w = w / np.maximum(lw, _TINY)[:, None]
        sgn = np.sign((u * w[:, None]).sum(-1).mean(1))
        w = w * np.where(sgn == 0, 1, sgn)[:, None]
        th = np.arccos(np.clip((u * w[:, None]).sum(-1), -1, 1)).mean(1)
        ok &= (th > CONE_MIN_ANGLE) & (th < CONE_MAX_ANGLE)
        ok &= np.linalg.norm(apex - P[:, 0], axis=1) < 2 * scale
        return np.concatenate([apex, w, th[:, None]], 1), ok
    if kind == "torus":
        # tube centres lie at p - r·n for outward normals (a ring's outside) and at p + r·n for normals that
        # face the tube's centre line (the inside of a pipe bend): orient the sample's normals like its first
        # (unoriented input), solve both ways and keep the better fit per candidate
        N = N * np.where((N * N[:, :1]).sum(-1, keepdims=True) < 0, -1.0, 1.0)
        # samples whose normals agree within 1° lie on a flat patch: no torus there, skip the costly search
        curved = np.flatnonzero(((N * N[:, :1]).sum(-1) < _FLAT_COS).any(1))
        out = np.zeros((B, 8))
        ok = np.zeros(B, bool)
        if len(curved):
            out[curved], ok[curved] = _torus_candidates(P[curved], N[curved], scale)[:2]
        return out, ok
    raise ValueError(kind)


def _cross(a, b):
    """np.cross for (…, 3) arrays without its axis shuffling (a hot spot of the candidate search)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


def _circle3(c1, c2, c3):
    """Circle through three points (…, 3): centre, unit normal, radius, ok."""
    a, b = c2 - c1, c3 - c1
    n = _cross(a, b)
    nn = (n * n).sum(-1)
    ok = nn > 1e-18
    nn = np.where(ok, nn, 1.0)
    centre = c1 + (_cross(n, a) * (b * b).sum(-1, keepdims=True) + _cross(b, n) * (a * a).sum(-1, keepdims=True)) / (2 * nn[..., None])
    return centre, n / np.sqrt(nn)[..., None], np.linalg.norm(c1 - centre, axis=-1), ok


def _torus_candidates(P, N, scale, n_grid: int = 32, n_refine: int = 11):
    """Torus from 4 points + normals: the tube centres p - r·n lie on the spine circle.

    For a trial minor radius r the first three tube centres fix the circle; r is found as the root of
    the fourth centre's distance to that circle (log grid, then golden-section refinement per candidate).
    """
    Nuse = N

    def resid(r):  # r (B, G) -> residual (B, G)
        C = P[:, None, :, :] - r[..., None, None] * Nuse[:, None, :, :]  # (B, G, 4, 3)
        cen, w, R, ok = _circle3(C[:, :, 0], C[:, :, 1], C[:, :, 2])
        v = C[:, :, 3] - cen
        h = (v * w).sum(-1)
        rho = np.linalg.norm(v - h[..., None] * w, axis=-1)
        res = np.sqrt((rho - R) ** 2 + h * h)
        # the spine must be consistent with the normals: they lie in the meridian planes (axis ∋ normal line)
        return np.where(ok, res, np.inf), cen, w, R

    B = len(P)
    grid = np.geomspace(1e-3 * scale, 0.5 * scale, n_grid)
    rr = np.broadcast_to(grid, (B, n_grid))
    res, _, _, _ = resid(rr)
    Nuse = -N  # the other side: normals facing the tube's centre line
    res_in, _, _, _ = resid(rr)
    inward = res_in.min(1) < res.min(1)
    res = np.where(inward[:, None], res_in, res)
    Nuse = np.where(inward[:, None, None], -N, N)
    k = np.argmin(res, axis=1)
    lo = grid[np.maximum(k - 1, 0)]
    hi = grid[np.minimum(k + 1, n_grid - 1)]
    g = (np.sqrt(5) - 1) / 2  # golden section: g² = 1 - g, so one interior point is reused per step
    m1 = hi - g * (hi - lo)
    m2 = lo + g * (hi - lo)
    f, _, _, _ = resid(np.stack([m1, m2], 1))
    f1, f2 = f[:, 0], f[:, 1]
    for it in range(n_refine):
        left = f1 < f2
        hi = np.where(left, m2, hi)
        lo = np.where(left, lo, m1)
        if it == n_refine - 1:
            break
        m1, m2, f1, f2 = np.where(left, hi - g * (hi - lo), m2), np.where(left, m1, lo + g * (hi - lo)), \
            np.where(left, np.nan, f2), np.where(left, f1, np.nan)
        x = np.where(left, m1, m2)
        fx = resid(x[:, None])[0][:, 0]
        f1 = np.where(left, fx, f1)
        f2 = np.where(left, f2, fx)
    r = 0.5 * (lo + hi)
    f, cen, w, R = resid(r[:, None])
    cen, w, R, f = cen[:, 0], w[:, 0], R[:, 0], f[:, 0]
    ok = np.isfinite(f) & (f < 0.05 * np.maximum(r, 1e-9) + 1e-3 * scale) & (R < 2 * scale) & (r < 2 * scale)
    # a tube wider than its spine is a spindle torus; keep ring tori only
    ok &= R > r
    return np.concatenate([cen, w, R[:, None], r[:, None]], 1), ok, np.where(ok, f, np.inf)


# --------------------------------------------------------------------------------------------------
# least-squares refit on inliers


def _axis_angles(w):
    w = w / np.linalg.norm(w)
    return np.arccos(np.clip(w[2], -1, 1)), np.arctan2(w[1], w[0])


def _axis_from(th, ph):
    return np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])


def _frame(w):
    """Rotation whose third column is w: used to fit axes near a chart that has no singularity."""
    w = w / np.linalg.norm(w)
    t = np.array([1.0, 0, 0]) if abs(w[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(w, t)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(w, u), w], 1)


def _axis_derivs(th, ph):
    """Axis w(θ, φ) and its partial derivatives w_θ, w_φ (3,) each."""
    st, ct, sp, cp = np.sin(th), np.cos(th), np.sin(ph), np.cos(ph)
    return (np.array([st * cp, st * sp, ct]), np.array([ct * cp, ct * sp, -st]), np.array([-st * sp, st * cp, 0.0]))


def _axial(x, Xl, with_point=3):
    """Common terms of the axis-based residuals: v = X - a, h = v·w, ρ = |v - h w|, unit radial q̂."""
    a = x[:3] if with_point == 3 else np.array([x[0], x[1], 0.0])
    o = with_point
    w, wt, wp = _axis_derivs(x[o], x[o + 1])
    v = Xl - a
    h = v @ w
    q = v - np.outer(h, w)
    rho = np.linalg.norm(q, axis=1)
    qh = q / np.maximum(rho, _TINY)[:, None]
    return v, h, rho, qh, w, wt, wp


def residual(kind: str, x: np.ndarray, Xl: np.ndarray, jac: bool = False):
    """Refit residual (M,) of the local parameterisation ``x`` (see ``refit``) and, with ``jac``, its
    analytic Jacobian (M, len(x)). Sphere x = [c, r] on the points; axis shapes work in the local frame
    of the start axis: cylinder [a_x, a_y, θ, φ, r], cone [a, θ, φ, half-angle], torus [c, θ, φ, R, r]."""
    if kind == "sphere":
        v = Xl - x[:3]
        rho = np.linalg.norm(v, axis=1)
        r = rho - x[3]
        if not jac:
            return r
        J = np.empty((len(Xl), 4))
        J[:, :3] = -v / np.maximum(rho, _TINY)[:, None]
        J[:, 3] = -1.0
        return r, J
    if kind == "cylinder":
        v, h, rho, qh, w, wt, wp = _axial(x, Xl, with_point=2)
        r = rho - x[4]
        if not jac:
            return r
        J = np.empty((len(Xl), 5))
        J[:, 0], J[:, 1] = -qh[:, 0], -qh[:, 1]  # dρ/da = -q̂ (q̂ ⊥ w)
        J[:, 2], J[:, 3] = -h * (qh @ wt), -h * (qh @ wp)  # dρ/dw = -h q̂
        J[:, 4] = -1.0
        return r, J
    if kind == "cone":
        v, h, rho, qh, w, wt, wp = _axial(x, Xl)
        ca, sa = np.cos(x[5]), np.sin(x[5])
        r = rho * ca - h * sa
        if not jac:
            return r
        J = np.empty((len(Xl), 6))
        J[:, :3] = -ca * qh + sa * w  # dρ/da = -q̂, dh/da = -w
        g = -ca * h[:, None] * qh - sa * v  # df/dw
        J[:, 3], J[:, 4] = g @ wt, g @ wp
        J[:, 5] = -rho * sa - h * ca
        return r, J
    if kind == "torus":
        v, h, rho, qh, w, wt, wp = _axial(x, Xl)
        dr = rho - x[5]
        t = np.sqrt(dr * dr + h * h)
        r = t - x[6]
        if not jac:
            return r
        it = 1.0 / np.maximum(t, _TINY)
        J = np.empty((len(Xl), 7))
        J[:, :3] = (-(dr[:, None] * qh) - np.outer(h, w)) * it[:, None]
        g = (-(dr * h)[:, None] * qh + h[:, None] * v) * it[:, None]  # dt/dw
        J[:, 3], J[:, 4] = g @ wt, g @ wp
        J[:, 5] = -dr * it
        J[:, 6] = -1.0
        return r, J
    raise ValueError(kind)


def _lsq(kind, x0, Xl, f_scale, max_nfev, bounds=(-np.inf, np.inf)):
    """scipy least_squares (TRF, soft-L1) with the analytic Jacobian of ``residual``."""
    return least_squares(lambda x: residual(kind, x, Xl), x0, jac=lambda x: residual(kind, x, Xl, jac=True)[1],
                         loss="soft_l1", f_scale=f_scale, method="trf", max_nfev=max_nfev, bounds=bounds).x


def refit(kind: str, params: np.ndarray, points: np.ndarray, f_scale: float, max_nfev: int = 100) -> np.ndarray:
    """Least-squares refit (scipy, soft-L1 loss with scale ``f_scale``, analytic Jacobians) of one
    primitive to its inliers."""
    p = np.asarray(params, float).copy()
    X = points
    if kind == "plane":
        c = X.mean(0)
        _, _, vt = np.linalg.svd(X - c, full_matrices=False)
        n = vt[2] * np.sign(vt[2] @ p[:3] or 1.0)
        return np.concatenate([n, [-n @ c]])
    if kind == "sphere":
        return _lsq("sphere", p, X, f_scale, max_nfev)
    # axis-based shapes: the axis is parameterised by two angles in a local frame around the start axis,
    # so the fit never sits on the chart's pole
    Rf = _frame(p[3:6])
    Xl = (X - p[:3]) @ Rf  # local coordinates, start axis = +z, start point = origin
    if kind == "cylinder":
        x = _lsq("cylinder", np.array([0, 0, 0, 0, p[6]], float), Xl, f_scale, max_nfev)
        a = p[:3] + Rf @ np.array([x[0], x[1], 0.0])
        w = Rf @ _axis_from(x[2], x[3])
        return np.concatenate([a, w, [abs(x[4])]])
    if kind == "cone":
        x = _lsq("cone", np.array([0, 0, 0, 0, 0, p[6]], float), Xl, f_scale, max_nfev,
                 bounds=([-np.inf] * 5 + [1e-4], [np.inf] * 5 + [np.pi / 2 - 1e-4]))
        a = p[:3] + Rf @ x[:3]
        w = Rf @ _axis_from(x[3], x[4])
        return np.concatenate([a, w, [x[5]]])
    if kind == "torus":
        x = _lsq("torus", np.array([0, 0, 0, 0, 0, p[6], p[7]], float), Xl, f_scale, max_nfev)
        c = p[:3] + Rf @ x[:3]
        w = Rf @ _axis_from(x[3], x[4])
        return np.concatenate([c, w, [abs(x[5]), abs(x[6])]])
    raise ValueError(kind)


def canonical(kind: str, p: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Canonical form: axis point moved to the inlier centroid's foot on the axis; cone axis into the nappe."""
    p = np.asarray(p, float).copy()
    if kind in ("cylinder",):
        w = p[3:6] / np.linalg.norm(p[3:6])
        c = points.mean(0)
        p[:3] = p[:3] + ((c - p[:3]) @ w) * w
        p[3:6] = w
    elif kind in ("cone", "torus"):
        w = p[3:6] / np.linalg.norm(p[3:6])
        if kind == "cone" and ((points - p[:3]) @ w).mean() < 0:
            w = -w
        p[3:6] = w
    return p


def to_dict(kind: str, p: np.ndarray, points: np.ndarray) -> dict:
    """JSON-ready params for the Primitives artifact (see docs/reverse.md)."""
    p = [float(x) for x in p]
    if kind == "plane":
        return {"normal": p[:3], "d": p[3]}
    if kind == "sphere":
        return {"center": p[:3], "radius": p[3]}
    a, w = np.array(p[:3]), np.array(p[3:6])
    h = (points - a) @ w
    ext = [float(h.min()), float(h.max())] if len(h) else [0.0, 0.0]
    if kind == "cylinder":
        return {"point": p[:3], "axis": p[3:6], "radius": p[6], "extent": ext}
    if kind == "cone":
        return {"apex": p[:3], "axis": p[3:6], "half_angle": p[6], "half_angle_deg": float(np.rad2deg(p[6])), "extent": ext}
    return {"center": p[:3], "axis": p[3:6], "major_radius": p[6], "minor_radius": p[7]}


def from_dict(kind: str, d: dict) -> np.ndarray:
    """Inverse of ``to_dict`` (flat param row)."""
    if kind == "plane":
        return np.array([*d["normal"], d["d"]], float)
    if kind == "sphere":
        return np.array([*d["center"], d["radius"]], float)
    if kind == "cylinder":
        return np.array([*d["point"], *d["axis"], d["radius"]], float)
    if kind == "cone":
        return np.array([*d["apex"], *d["axis"], d["half_angle"]], float)
    if kind == "torus":
        return np.array([*d["center"], *d["axis"], d["major_radius"], d["minor_radius"]], float)
    raise ValueError(kind)


def project(kind: str, params: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(M, 3) closest points on the (untrimmed) surface of one primitive to ``points`` (M, 3)."""
    p = np.asarray(params, float)
    X = np.asarray(points, float)
    if kind == "plane":
        n = p[:3] / max(np.linalg.norm(p[:3]), _TINY)
        return X - ((X @ n) + p[3] / max(np.linalg.norm(p[:3]), _TINY))[:, None] * n
    if kind == "sphere":
        return p[:3] + p[3] * _unit(X - p[:3])
    a, w = p[:3], _unit(p[3:6])
    v = X - a
    h = v @ w
    q = v - h[:, None] * w
    qh = _unit(q)
    if kind == "cylinder":
        return a + h[:, None] * w + p[6] * qh
    if kind == "cone":
        c, s = np.cos(p[6]), np.sin(p[6])
        rho = np.linalg.norm(q, axis=1)
        t = np.maximum(h * c + rho * s, 0.0)  # coordinate along the generator line from the apex
        return a + (t * c)[:, None] * w + (t * s)[:, None] * qh
    if kind == "torus":
        spine = a + p[6] * qh
        return spine + p[7] * _unit(X - spine)
    raise ValueError(kind)
