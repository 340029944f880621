"""Circular patterns in a profile: find a profile's rotational symmetry and average its repeats.

A gear's teeth, a flange's bolt holes and a star knob's lobes repeat n times about a centre. Each repeat of an
extracted surface carries its own scatter (a TSDF mesh: ~0.1-0.15 mm from tooth to tooth on the bridge's gears),
so averaging the n repeats of the profile's signed distance field divides it by up to sqrt(n) and gives every
repeat the same shape, which the segmentation then cuts the same way. Where one repeat differs from the others by
more than their scatter allows (a keyway, a missing tooth), its own field is kept.

Fields here are (H, W) signed distances on a pixel grid whose pixel (i, j) centre lies at
``lo + ((j + 0.5) px, (i + 0.5) px)`` (positive inside), as ``prisms.part_field`` makes them.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import map_coordinates

MAX_ORDER = 360  # the highest symmetry order looked for
# a symmetry order n holds when turning the field by one period changes it (median over its outline) at most this
# share of what half a period does (the bridge's four TSDF gearbox meshes: 0.31-0.47, their teeth differ by a median
# 0.11-0.15 mm and a tooth from a gap by the field's clip; their CAD tessellations: 0.003-0.016; an L-shaped plate:
# none below 0.5)
ROTATION_MATCH = 0.5
ANGULAR_SAMPLES = 4096  # angles of the polar sampling (resolves harmonics up to 1/4 of it)
RADIAL_SAMPLES = 48
# a pixel keeps its own value when it lies more than this many scatters from the median of its n rotations (the
# scatter: 1.4826 x the rotations' median absolute deviation per pixel, its median over the outline's pixels; at
# least 2 pixels): a unique feature, not noise. So a repeat's rare large excursions stay too: on the bridge's four
# TSDF gearbox meshes (demo, held out, 128² and 256² images) this kept 0.1-6 % of the pixels and gave type
# accuracies 0.733 / 0.724 / 0.730 / 0.742, against 0.714 / 0.683 (not a valid solid) / 0.711 / 0.721 for a
# threshold of 3 x the scatter's 90th percentile, which keeps almost none
UNIQUE_SCATTERS = 4.0


def sample(f: np.ndarray, lo: np.ndarray, px: float, U: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Bilinear values of the field f at the points (U, V) (clamped at the grid's edge)."""
    return map_coordinates(f, [(V - lo[1]) / px - 0.5, (U - lo[0]) / px - 0.5], order=1, mode="nearest")


def _polar(f, lo, px, c, r0, r1, m=ANGULAR_SAMPLES, nr=RADIAL_SAMPLES):
    """(nr, m) field values on circles of radii r0..r1 about c, each circle's mean removed."""
    th = np.arange(m) * (2 * math.pi / m)
    rs = np.linspace(r0, r1, nr)
    g = sample(f, lo, px, (c[0] + rs[:, None] * np.cos(th)).ravel(), (c[1] + rs[:, None] * np.sin(th)).ravel())
    g = g.reshape(nr, m)
    return g - g.mean(1, keepdims=True)


def _power(f, lo, px, c, r0, r1, m=ANGULAR_SAMPLES, nr=RADIAL_SAMPLES) -> np.ndarray:
    """Power of the angular harmonics 1 .. m/2 - 1 of the field about c, summed over radii."""
    return (np.abs(np.fft.rfft(_polar(f, lo, px, c, r0, r1, m, nr), axis=1)) ** 2).sum(0)[1:m // 2]


def _rotated(f, lo, px, c, sel, a):
    """The field at the pixels sel (flat indices) rotated by a about c."""
    H, W = f.shape
    U = lo[0] + (sel % W + 0.5) * px - c[0]
    V = lo[1] + (sel // W + 0.5) * px - c[1]
    ca, sa = math.cos(a), math.sin(a)
    return sample(f, lo, px, c[0] + ca * U - sa * V, c[1] + sa * U + ca * V)


def strongest_harmonic(f, lo, px, c, r0, r1) -> int:
    """The field's strongest angular harmonic about c over radii r0..r1, from 2 on (the first is where an
    off-centre c shows)."""
    P = _power(f, lo, px, c, r0, r1)
    return int(np.argmax(P[1:min(MAX_ORDER, ANGULAR_SAMPLES // 4)])) + 2


def symmetry_order(f, lo, px, c, kstar, max_mismatch: float = math.inf) -> tuple[int, float]:
    """(n, match): the largest divisor n >= 2 of the harmonic kstar such that turning the field by 2 pi / n about
    c changes it, on the median pixel of its outline, by at most max_mismatch and at most ROTATION_MATCH times
    what turning it by half that does (1, 1.0: none). The median ignores local defects: a sun gear's three planet
    contacts are 3-fold, and spread power over every harmonic, but leave its 24 teeth alike."""
    on = np.flatnonzero(np.abs(f.ravel()) < px)
    if len(on) < 16:
        return 1, 1.0
    own = f.ravel()[on]
    for n in sorted((d for d in range(2, kstar + 1) if kstar % d == 0), reverse=True):
        full = float(np.median(np.abs(_rotated(f, lo, px, c, on, 2 * math.pi / n) - own)))
        half = float(np.median(np.abs(_rotated(f, lo, px, c, on, math.pi / n) - own)))
        if full <= max_mismatch and full <= ROTATION_MATCH * half:
            return n, full / max(half, 1e-300)
    return 1, 1.0


def asymmetry(f, lo, px, c, r0, r1, n, m=2048, nr=24) -> float:
    """Share of the field's angular power about c in harmonics that are not multiples of n."""
    P = _power(f, lo, px, c, r0, r1, m, nr)
    k = np.arange(1, len(P) + 1)
    return float(P[k % n != 0].sum() / max(P.sum(), 1e-300))


def refine_centre(f, lo, px, c, r0, r1, n) -> np.ndarray:
    """The centre near c about which the field is most nearly n-fold symmetric (Nelder-Mead on asymmetry): a
    bore's or an area centroid's centre can be 0.1 mm off on an extracted surface, which at a 20 mm radius blurs
    the repeats by 0.2 mm."""
    from scipy.optimize import minimize

    c = np.asarray(c, float)
    s = 2 * px
    res = minimize(lambda q: asymmetry(f, lo, px, q, r0, r1, n), c, method="Nelder-Mead",
                   options=dict(initial_simplex=[c, c + [s, 0], c + [0, s]], xatol=0.02 * s, fatol=1e-5, maxiter=80))
    return np.asarray(res.x, float)


def fold(f, lo, px, c, n, band) -> tuple[np.ndarray, dict]:
    """The field averaged over its n rotations about c, on pixels within band of the outline (|f| < band).

    Each pixel's value is the mean of its rotations' values that lie within UNIQUE_SCATTERS scatters of their
    median; a pixel whose own value lies farther keeps it. Returns (folded field, {scatter: the repeats' scatter
    (MAD x 1.4826) on the median contour pixel, unique: share of the band's pixels that kept their own value,
    noise: the scatter / sqrt(n)})."""
    sel = np.flatnonzero(np.abs(f.ravel()) < band)
    vals = np.empty((n, len(sel)), np.float32)
    for k in range(n):
        vals[k] = _rotated(f, lo, px, c, sel, 2 * math.pi * k / n)
    med = np.median(vals, 0)
    on = np.abs(med) < px
    on = on if on.any() else np.ones_like(on)
    scatter = float(np.median(1.4826 * np.median(np.abs(vals[:, on] - med[on]), 0)))
    delta = max(UNIQUE_SCATTERS * scatter, 2 * px)
    keep = np.abs(vals - med) <= delta
    mean = np.where(keep, vals, 0).sum(0) / np.maximum(keep.sum(0), 1)
    unique = np.abs(vals[0] - med) > delta
    g = f.copy().ravel()
    g[sel] = np.where(unique, vals[0], mean)
    return g.reshape(f.shape), {"scatter": scatter, "unique": float(unique.mean()) if len(sel) else 0.0,
                             "noise": scatter / math.sqrt(n)}


def area_centroid(outer: np.ndarray, holes: list[np.ndarray]) -> np.ndarray:
    """Centroid of the region inside the closed loop outer (M, 2) and outside the holes."""
    tot, mom = 0.0, np.zeros(2)
    for sign, P in [(1.0, outer)] + [(-1.0, h) for h in holes]:
        x, y = P[:, 0], P[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cr = x * yn - xn * y
        a = 0.5 * cr.sum()
        s = sign * math.copysign(1.0, a)
        tot += s * a
        mom += s * np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / 6.0
    return mom / tot if tot else outer.mean(0)


def fold_profile(f, lo, px, nested, band, max_mismatch: float = math.inf) -> tuple[np.ndarray, dict | None]:
    """(field, info): f folded over the rotational symmetry of its largest profile (nested: [(outer, [holes])]),
    or f itself and None when it has none (a turn by one period must move its outline by at most max_mismatch,
    median). info: order, centre, rotation_match (symmetry_order's), scatter, unique, noise."""
    if not nested:
        return f, None
    outer, holes = max(nested, key=lambda g: len(g[0]))
    c = area_centroid(outer, holes)
    r = np.linalg.norm(np.concatenate([outer, *holes]) - c, axis=1)
    r0, r1 = float(r.min()), float(r.max())
    if r1 - r0 < 4 * px:
        return f, None
    kstar = strongest_harmonic(f, lo, px, c, r0, r1)
    c = refine_centre(f, lo, px, c, r0, r1, kstar)
    n, match = symmetry_order(f, lo, px, c, kstar, max_mismatch)
    if n < 2:
        return f, None
    if n != kstar:
        c = refine_centre(f, lo, px, c, r0, r1, n)
    g, st = fold(f, lo, px, c, n, band)
    return g, {"order": n, "centre": [round(float(v), 6) for v in c], "rotation_match": round(match, 4), **st}
