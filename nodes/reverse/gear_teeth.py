"""Involute spur-gear teeth recognised in a profile loop, and the loop rebuilt as that gear's outline.

A gear's flank is an involute of its base circle. Over one flank an involute lies within a few hundredths of a
millimetre of a circular arc, less than an extracted surface's scatter (the bridge's TSDF gears: 0.15-0.2 mm),
so no test on one flank tells the two apart: a segmentation then calls the flanks arcs or lines and the tips
free-form. The whole loop tells more: a gear's z lobes are one shape, bounded by a tip and a root circle about
the pattern's centre and by involute flanks between them, with a radial stretch below the base circle when the
root lies inside it. That shape has five parameters (phase, tip, root and base radii, half-width at the base
circle), fitted here to every point of the loop at once. When it explains the loop as the segmentation's own
rule asks of a line or an arc (the 0.9 quantile of its teeth's distances within the tolerance; reverse.prisms passes
the side's scatter about its profile), the loop becomes that outline: arcs on the tip and root circles, radial
lines, and involute flanks as B-splines. A tooth that differs from it (a missing tooth, a defect of the mesh, a
neighbour's piece fused to it) keeps its measured outline and is left out of that quantile.

An internal (ring) gear's tooth *spaces* are shaped like an external gear's teeth, so one model serves both:
its lobes are whatever points outwards, tip radius outermost.

Conventions: loops are (M, 2) closed point rings (last point not repeated); angles in radians; the half-width
of a lobe is half its angular width about its centre line, a function of the radius.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import cKDTree

# the 0.9 quantile of the loop's distances to the fitted outline must be within the tolerance: the rule a line
# or an arc of the segmentation meets (prisms.ERR_QUANTILE)
ERR_QUANTILE = 0.9
# a tooth differs from the outline when more than this share of its points lie over 2 tolerances from it; it then
# keeps its measured shape. A tooth cut down to its root circle: ~0.5 (the test). The bridge's TSDF gears (demo and
# the 24/15-tooth gearbox, ten gears): every other tooth at most 0.10, and 0.27-0.60 where a cavity of the mesh
# opens into the rim by a planet contact
TOOTH_MISMATCH = 0.2
MAX_DIFFERING = 0.25  # share of the teeth that may differ (each keeps its measured shape); more: not this gear
MIN_DEPTH = 4.0  # tolerances between the tip and the root circle (below: a circle, a knurl, not teeth)
MIN_TEETH = 3
FIT_SHARE = 0.9  # the fit minimises the mean squared distance of this share of the points, the nearest
STARTS = 3  # Nelder-Mead runs, from the best starts of the base-radius grid
FIT_POINTS = 2000  # the loop points the model is fitted on (all of them score it)
MODEL_SAMPLES = 240  # points of one flank in the model's distance query
FLANK_KNOTS = 9  # involute points per flank in the rebuilt outline (a spline through them: < 1e-4 module off)
ARC_POINTS = 5  # points per tip / root arc in the rebuilt outline
MEASURED_STEP = 8  # loop points per line of a differing tooth's measured outline


def involute(a):
    """inv(a) = tan a - a: the polar angle of the involute at pressure angle a."""
    return np.tan(a) - a


@dataclass
class Teeth:
    """A fitted gear outline about ``centre``: ``order`` lobes, lobe 0 centred at angle ``phase``."""

    centre: np.ndarray
    order: int
    phase: float
    tip: float  # radius of the outer circle (an external gear's tips, an internal gear's roots)
    root: float  # radius of the inner circle
    base: float  # base circle of the involutes (>= tip: radial flanks only)
    base_half_width: float  # half-width of a lobe at the base circle (at the root when the root lies outside it)
    errors: np.ndarray | None = None  # each loop point's distance to the outline
    differing: list[int] = field(default_factory=list)  # lobes that do not follow the outline (kept as measured)

    @property
    def period(self) -> float:
        return 2 * math.pi / self.order

    def half_width(self, rho):
        """A lobe's half-width (rad) at radius rho: constant below the base circle, narrowing along the involute."""
        rho = np.asarray(rho, float)
        a = np.arccos(np.clip(self.base / np.maximum(rho, 1e-300), -1.0, 1.0))
        return np.where(rho > self.base, self.base_half_width - involute(a), self.base_half_width)

    def info(self) -> dict:
        e = self.errors
        out = {"teeth": self.order, "centre": [round(float(v), 6) for v in self.centre], "phase": round(self.phase, 6),
               "tip_radius": round(self.tip, 5), "root_radius": round(self.root, 5),
               "base_radius": round(self.base, 5), "base_half_width": round(self.base_half_width, 6)}
        if e is not None:
            out.update(median_error=round(float(np.median(e)), 5), q90_error=round(float(np.quantile(e, ERR_QUANTILE)), 5))
        out["differing_teeth"] = list(self.differing)
        return out


def _half_lobe(t: Teeth, m: int = MODEL_SAMPLES) -> np.ndarray:
    """Points of half a period of the outline in the wedge frame (lobe centre on +x), in order along it: the tip arc,
    the flank down to the root, the root arc to the half period."""
    p = t.period
    wa, wf = float(t.half_width(t.tip)), float(t.half_width(t.root))
    rho_f = np.linspace(t.tip, t.root, m)
    u_t = np.linspace(0.0, max(wa, 0.0), m // 3)
    u_r = np.linspace(min(max(wf, 0.0), p / 2), p / 2, m // 3)
    rho = np.r_[np.full(len(u_t), t.tip), rho_f, np.full(len(u_r), t.root)]
    u = np.r_[u_t, t.half_width(rho_f), u_r]
    return np.c_[rho * np.cos(u), rho * np.sin(u)]


def _wedge(P: np.ndarray, centre: np.ndarray, phase: float, order: int) -> np.ndarray:
    """P folded into the half-period wedge of lobe 0 (every lobe and both its sides onto one)."""
    d = P - centre
    rho = np.linalg.norm(d, axis=1)
    p = 2 * math.pi / order
    u = np.abs((np.arctan2(d[:, 1], d[:, 0]) - phase + p / 2) % p - p / 2)
    return np.c_[rho * np.cos(u), rho * np.sin(u)]


def distances(t: Teeth, P: np.ndarray, offset: float = 0.0) -> np.ndarray:
    """Each point's distance to the outline (to its densely sampled half lobe), or to the outline moved by ``offset``
    along its normal out of the lobe (``gear_standards``: a standard gear on an offset surface)."""
    L = _half_lobe(t)
    if offset:
        tg = np.gradient(L, axis=0)
        n = np.c_[tg[:, 1], -tg[:, 0]]  # the right of the traversal (tip arc, flank, root arc): out of the lobe
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        L = L + offset * n
    return cKDTree(L).query(_wedge(P, t.centre, t.phase, t.order))[0]


def trimmed_mean_square(e: np.ndarray) -> float:
    """The mean squared distance of the nearest FIT_SHARE of the points: what the fits minimise (a defect does not
    pull them)."""
    e2 = e ** 2
    k = int(FIT_SHARE * len(e2))
    return float(np.partition(e2, k)[:k].mean())


def descend(cost, x0: np.ndarray, step: np.ndarray, xatol: float, maxiter: int, args=()) -> tuple[float, np.ndarray]:
    """(cost, x) at the end of a Nelder-Mead run from x0, its first simplex x0 and x0 + step along each axis."""
    n = len(x0)
    simplex = np.vstack([x0] + [x0 + np.eye(n)[i] * step[i] for i in range(n)])
    res = minimize(cost, x0, args=args, method="Nelder-Mead",
                   options=dict(initial_simplex=simplex, xatol=xatol, fatol=1e-12, maxiter=maxiter, maxfev=maxiter))
    return float(res.fun), np.asarray(res.x)


def _lobes(P: np.ndarray, centre, phase: float, order: int) -> np.ndarray:
    """The lobe each point of P lies in (0 .. order-1, lobe 0 centred at ``phase``)."""
    d = np.asarray(P, float) - centre
    p = 2 * math.pi / order
    return np.floor(((np.arctan2(d[:, 1], d[:, 0]) - phase + p / 2) % (2 * math.pi)) / p).astype(int) % order


def _valid(t: Teeth) -> bool:
    p = t.period
    return (0 < t.root < t.tip and t.base > 0 and 0 < t.base_half_width < p
            and float(t.half_width(t.tip)) > 0 and float(t.half_width(t.root)) < p / 2)


def fit_teeth(P: np.ndarray, centre, order: int, tol: float) -> tuple[Teeth | None, str]:
    """(fitted outline, "") or (None, why not) for the loop P about a pattern's centre and order.

    Start: the phase of the order-th harmonic of the radius, tip and root at the median over the lobes of their
    98th and 2nd radius percentiles, the base radius from a grid (0.5-1.0 of the tip); then Nelder-Mead from the
    STARTS best starts and once more from the best end, on the mean squared distance of the nearest FIT_SHARE of
    the points (a defect does not pull the fit). ``tol``: see ``gate``."""
    P = np.asarray(P, float)
    centre = np.asarray(centre, float)
    if order < MIN_TEETH or len(P) < 8 * order:
        return None, f"{order} lobes on {len(P)} points"
    d = P - centre
    r = np.linalg.norm(d, axis=1)
    ds = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)
    z = np.sum(ds * (r - r.mean()) * np.exp(-1j * order * np.arctan2(d[:, 1], d[:, 0])))
    phase = float(-np.angle(z) / order)
    p = 2 * math.pi / order
    lobe = _lobes(P, centre, phase, order)
    # tip and root: the median over the lobes of each lobe's 98th / 2nd radius percentile (a piece of a neighbour fused
    # to a few teeth, as where the held-out TSDF gearbox's planet touches the sun, does not move them)
    per_lobe = [np.percentile(r[lobe == k], [98, 2]) for k in range(order) if np.any(lobe == k)]
    tip, root = (float(v) for v in np.median(per_lobe, axis=0))
    if tip - root < MIN_DEPTH * tol:
        return None, f"depth {tip - root:.4g} under {MIN_DEPTH:g} tolerances"
    Q = P[np.linspace(0, len(P) - 1, min(len(P), FIT_POINTS)).round().astype(int)]
    mid = 0.5 * (tip + root)
    W = _wedge(P, centre, phase, order)
    band = np.abs(r - mid) < 0.1 * (tip - root)
    if not band.any():
        return None, "no points at mid-depth"
    w_mid = float(np.median(np.arctan2(W[band, 1], W[band, 0])))

    def teeth(x):
        return Teeth(centre, order, float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(x[4]))

    def cost(x):
        t = teeth(x)
        if not _valid(t):
            return 1e30
        return trimmed_mean_square(distances(t, Q))

    starts = []
    for q in np.linspace(0.5, 1.0, 11):
        base = q * tip
        wb = w_mid + (float(involute(math.acos(base / mid))) if mid > base else 0.0)
        x = np.array([phase, tip, root, base, wb])
        starts.append((cost(x), x))
    starts.sort(key=lambda s: s[0])
    if starts[0][0] >= 1e30:
        return None, "no valid start"
    step = np.array([p / 40, (tip - root) / 20, (tip - root) / 20, 0.05 * tip, p / 40])
    # Nelder-Mead from the best starts, and once more from the best end (a simplex that collapsed early)
    best = min([descend(cost, x, step, 1e-6, 4000) for c, x in starts[:STARTS] if c < 1e30] + [starts[0]],
               key=lambda s: s[0])
    best = min(best, descend(cost, best[1], step, 1e-6, 4000), key=lambda s: s[0])
    t = teeth(best[1])
    t.errors = distances(t, P)
    why, _ = gate(t, P, tol)
    return (None, why) if why else (t, "")


def gate(t: Teeth, P: np.ndarray, tol: float, what: str = "the fitted outline") -> tuple[str, float]:
    """(why the outline ``t``, its ``errors`` on P set, does not explain the loop P, or "" when it does; the 0.9
    quantile of the rebuilt teeth's distances); sets ``t.differing``. A tooth with over TOOTH_MISMATCH of its
    points more than 2 tol off differs (it keeps its measured outline); at most MAX_DIFFERING of the teeth may; the
    others' 0.9-quantile distance must be within tol (the rebuilt teeth are the ones the outline has to explain)."""
    lobe = _lobes(P, t.centre, t.phase, t.order)
    off = np.bincount(lobe, weights=(t.errors > 2 * tol).astype(float), minlength=t.order) / np.maximum(
        np.bincount(lobe, minlength=t.order), 1)
    t.differing = [int(k) for k in np.flatnonzero(off > TOOTH_MISMATCH)]
    rebuilt = ~np.isin(lobe, t.differing)
    q = float(np.quantile(t.errors[rebuilt], ERR_QUANTILE)) if rebuilt.any() else math.inf
    if len(t.differing) > MAX_DIFFERING * t.order:
        return f"{len(t.differing)} of {t.order} teeth differ from {what}", q
    if q > tol:
        return f"{what}'s 0.9-quantile distance {q:.4g} exceeds the tolerance {tol:.4g}", q
    return "", q


def _crossing(P: np.ndarray, centre: np.ndarray, angle: float, radius: float) -> int:
    """Index of the point of the loop P where it crosses the ray at ``angle`` from centre, nearest ``radius``."""
    d = P - centre
    w = (np.arctan2(d[:, 1], d[:, 0]) - angle + math.pi) % (2 * math.pi) - math.pi
    nxt = np.roll(w, -1)
    cand = np.flatnonzero((np.sign(w) != np.sign(nxt)) & (np.abs(w - nxt) < math.pi))
    if not len(cand):
        cand = np.arange(len(P))
    r = np.linalg.norm(d[cand], axis=1)
    return int(cand[np.argmin(np.abs(r - radius))])


def outline_runs(t: Teeth, P: np.ndarray | None = None) -> tuple[np.ndarray, list[dict]]:
    """The fitted outline as a loop (M, 2) counter-clockwise and its runs in ``prisms.segment_loop``'s form:
    per lobe a root arc, a radial line (root inside the base circle), an involute flank (free, exact points), the
    tip arc, the other flank and radial line. Runs share their end indices; the last ends at M (= 0).

    The lobes in ``t.differing`` keep the loop P's own points (from mid-root to mid-root, a chain of lines every
    MEASURED_STEP points): a missing tooth or a defect is not replaced by a tooth."""
    c, p = t.centre, t.period
    lo = min(max(t.base, t.root), t.tip)  # where the involute starts (the tip: radial flanks only)
    rhos = lo + (t.tip - lo) * (1 - np.cos(np.linspace(0, np.pi / 2, FLANK_KNOTS)))  # denser at the base
    w_lo, w_tip = float(t.half_width(lo)), float(t.half_width(t.tip))
    w_root = float(t.half_width(t.root))
    radial, flank = lo > t.root + 1e-9, lo < t.tip - 1e-9
    differing = set(t.differing) if P is not None else set()
    if P is not None and differing:
        P = np.asarray(P, float)
        x, y = P[:, 0], P[:, 1]
        if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
            P = P[::-1]  # counter-clockwise, as the outline

    def pol(rho, ang):
        rho, ang = np.broadcast_arrays(np.asarray(rho, float), np.asarray(ang, float))
        return np.c_[c[0] + rho * np.cos(ang), c[1] + rho * np.sin(ang)]

    pieces = []  # (kind, points incl. both ends, params)

    def segment(q, **extra):  # the line through the two points q
        pieces.append(("line", q, {"params": (q[0], (q[1] - q[0]) / np.linalg.norm(q[1] - q[0])), "err": 0.0, **extra}))

    def line(r0, r1, ang):
        segment(pol(np.array([r0, r1]), ang))

    def root_arc(a0, a1):
        q = pol(t.root, np.linspace(a0, a1, ARC_POINTS))
        if pieces and pieces[-1][0] == "arc" and pieces[-1][2].get("root"):  # one face across the lobes' boundary
            pieces[-1] = ("arc", np.r_[pieces[-1][1], q[1:]], pieces[-1][2])
        else:
            pieces.append(("arc", q, {"params": (c.copy(), t.root), "err": 0.0, "root": True}))

    k = 0
    while k < t.order:
        a = t.phase + k * p
        if k in differing:  # this lobe and the differing ones after it: the loop's own points
            k1 = k
            while k1 + 1 < t.order and k1 + 1 in differing:
                k1 += 1
            b0, b1 = a - p / 2, t.phase + k1 * p + p / 2
            i0, i1 = _crossing(P, c, b0, t.root), _crossing(P, c, b1, t.root)
            q = np.roll(P, -i0, 0)[:(i1 - i0) % len(P) + 1].copy()
            q[0], q[-1] = pol(t.root, b0)[0], pol(t.root, b1)[0]
            # as measured: a chain of short lines (a B-spline through a defect's jagged outline can cross itself)
            cut = np.unique(np.r_[np.arange(0, len(q) - 1, MEASURED_STEP), len(q) - 1])
            for j0, j1 in zip(cut[:-1], cut[1:]):
                if np.linalg.norm(q[j1] - q[j0]) > 1e-9:
                    segment(q[[j0, j1]], measured=True)
            k = k1 + 1
            continue
        root_arc(a - p / 2, a - w_root)
        if radial:
            line(t.root, lo, a - w_lo)
        if flank:
            pieces.append(("free", pol(rhos, a - t.half_width(rhos)), {"exact": True}))
        pieces.append(("arc", pol(t.tip, np.linspace(a - w_tip, a + w_tip, ARC_POINTS)), {"params": (c.copy(), t.tip), "err": 0.0}))
        if flank:
            pieces.append(("free", pol(rhos[::-1], a + t.half_width(rhos[::-1])), {"exact": True}))
        if radial:
            line(lo, t.root, a + w_lo)
        root_arc(a + w_root, a + p / 2)
        k += 1
    if len(pieces) > 1 and pieces[0][0] == pieces[-1][0] == "arc" and pieces[0][2].get("root") and pieces[-1][2].get("root"):
        kind, q, prm = pieces.pop()  # the first and the last half root arcs are one arc
        pieces[0] = ("arc", np.r_[q, pieces[0][1][1:]], pieces[0][2])
    pts, runs, start = [], [], 0
    for kind, q, prm in pieces:
        pts.append(q[:-1])  # a run's end point is the next run's first
        prm = {kk: v for kk, v in prm.items() if kk != "root"}
        runs.append({"kind": kind, "idx": (start, start + len(q) - 1), "gear": True, "anchored": "gear", **prm})
        start += len(q) - 1
    return np.concatenate(pts), runs
