"""A fitted gear outline snapped to a standard gear: ISO 53's basic rack and ISO 54's modules.

Why. An extracted surface is offset from the part it came from: the bridge's TSDF meshes lie 0.1-0.5 mm inside
the CAD. A free fit of a gear's five parameters (``gear_teeth.fit_teeth``) takes that offset as the gear's shape:
the demo's tips come out 0.5 mm low and its roots 0.2-0.3 mm deep, and the rebuilt faces' boundaries move by as
much. With the CAD's own circles and tooth width (the free fit's centre and phase kept) the demo's B-rep gets a
face-type accuracy of 0.972 instead of 0.900. A standard gear has one outline per tooth count and module:

- ISO 53's basic rack: pressure angle 20°, addendum 1 module, dedendum 1.25 modules; the involute of the base
  circle ``m z cos 20° / 2``; a tooth as wide as a space on the pitch circle ``m z / 2`` (no backlash).
- An internal (ring) gear: its tooth spaces have an external gear's teeth's shape, its root circle is
  ``m (z/2 + 1.25)``. Its tip (inner) circle stays free: rings are often cut short of ``m (z/2 - 1)`` to clear
  the pinion (nodes/cad/gears does).
- The modules of ISO 54 (and DIN 780 under 1 mm), ``MODULES``, in mm.

For each listed module near the free fit's, the loop is fitted by that outline moved along its normal by a distance
d (the surface's offset), over the phase and d (and a ring's tip circle). The module and d are told apart by the
list: the demo's eroded module-2 gears fit a free module of 1.93-1.96 with d ~ 0 as well as module 2 with d ~ -0.15,
but 1.75 and 2.25 fit 2.7-8.4x worse (RMS distance) than module 2. The best module is the gear when the offset
outline meets the free fit's own rule (``gear_teeth.gate``: the 0.9-quantile distance of the teeth it rebuilds
within the tolerance) and |d| is within ``MAX_OFFSET`` tolerances. The rebuilt outline is the standard gear itself,
d = 0: d is reported, not built.

Limits. The pressure angle is not measured: on the demo's TSDF gears 25° fits better than the true 20° (the
rounded tips look steeper), so only ISO 53's 20° is tried. A 14.5° or 25° gear, an unlisted module or a profile
shift over the tolerance miss the rule and keep the free fit; a profile shift within it (under MAX_OFFSET
tolerances of offset) is taken as an offset surface. Backlash, a tooth thinned by a few hundredths of a module,
becomes part of d.
"""

from __future__ import annotations

import math

import numpy as np

from .gear_teeth import FIT_POINTS, Teeth, _valid, descend, distances, gate, involute, trimmed_mean_square

PRESSURE_ANGLE = 20.0  # degrees, ISO 53
ADDENDUM = 1.0  # ISO 53 basic rack, modules
DEDENDUM = 1.25
# ISO 54 (series I and II) and, under 1 mm, DIN 780's modules, mm
MODULES = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.125, 1.25, 1.375, 1.5, 1.75, 2.0, 2.25, 2.5, 2.75, 3.0, 3.5, 4.0,
           4.5, 5.0, 5.5, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 14.0, 16.0, 18.0, 20.0, 22.0, 25.0, 28.0, 32.0, 36.0,
           40.0, 45.0, 50.0)
# the listed modules tried: within this relative distance of the free fit's (its tip and root circles). The
# demo's eroded gears give 1.93-1.96 for module 2; a neighbour in the list lies 6-13 % away
MODULE_RANGE = 0.15
# the fitted offset may be at most this share of the tolerance: a larger one is more than the surface's scatter hides,
# and more likely another gear (a profile shift of 0.2 module, an undersized tooth: the test). The bridge's TSDF
# gears: -0.11 to -0.17 mm against tolerances of 0.38-0.46 mm (the rings: under 0.02)
MAX_OFFSET = 0.5


def standard_teeth(centre, order: int, phase: float, module: float, internal: bool = False,
                   inner: float | None = None) -> Teeth:
    """The outline of an ISO 53 gear in ``gear_teeth``'s model: lobes are an external gear's teeth, an internal
    gear's tooth spaces (``inner``: its tip circle, default ``m (z/2 - 1)``)."""
    m, z, a = float(module), int(order), math.radians(PRESSURE_ANGLE)
    r = m * z / 2
    if internal:
        tip, root = r + DEDENDUM * m, (r - ADDENDUM * m if inner is None else float(inner))
    else:
        tip, root = r + ADDENDUM * m, r - DEDENDUM * m
    return Teeth(np.asarray(centre, float), z, float(phase), tip, root, r * math.cos(a),
                 math.pi / (2 * z) + float(involute(a)))


def fit_standard(P: np.ndarray, free: Teeth, tol: float, internal: bool,
                 mm_per_unit: float = 1.0) -> tuple[Teeth | None, dict]:
    """(the standard gear, what was found) or (None, what was found and why not) for the loop P whose free fit is
    ``free`` (``gear_teeth.fit_teeth``).

    Each listed module within MODULE_RANGE of the free fit's: Nelder-Mead over (phase, d[, inner]) from the free
    fit's phase (and tip circle) and d = 0, on the trimmed mean squared distance to the outline offset by d. The
    best module is taken if the offset outline passes ``gear_teeth.gate`` and |d| is within MAX_OFFSET tolerances.
    Lengths are in the loop's units, ``mm_per_unit`` mm each (the modules are in mm); ``found["module"]`` is in mm."""
    P = np.asarray(P, float)
    Q = P[np.linspace(0, len(P) - 1, min(len(P), FIT_POINTS)).round().astype(int)]
    z, c = free.order, free.centre
    free_e = free.errors if free.errors is not None else distances(free, P)
    if internal:  # a ring's root circle alone: m (z/2 + 1.25); its tip circle is free
        m0 = free.tip / (z / 2 + DEDENDUM)
    else:  # tip + root = m (z - 0.25)
        m0 = (free.tip + free.root) / (z - (DEDENDUM - ADDENDUM))
    m0 *= mm_per_unit
    candidates = [m for m in MODULES if abs(m / m0 - 1) <= MODULE_RANGE]
    if not candidates:
        return None, {"module": round(m0, 5),
                      "why": f"no standard module within {100 * MODULE_RANGE:g} % of {m0:.4g} mm"}

    def model(x, m):
        return standard_teeth(c, z, float(x[0]), m / mm_per_unit, internal, float(x[2]) if internal else None)

    def cost(x, m):
        t = model(x, m)
        return trimmed_mean_square(distances(t, Q, float(x[1]))) if _valid(t) else 1e30

    x0 = np.array([free.phase, 0.0] + ([free.root] if internal else []))
    step = np.array([free.period / 40, 0.1 * tol] + ([0.1 * tol] if internal else []))
    fits = [(*descend(cost, x0, step, 1e-7, 2000, args=(m,)), m) for m in candidates]
    f, x, m = min(fits, key=lambda s: s[0])
    t = model(x, m)
    d = float(x[1])
    e = distances(t, P, d)
    t.errors = e
    found = {"module": m, "offset": round(-d if internal else d, 5),
             "rms_ratio": round(math.sqrt(trimmed_mean_square(e) / max(trimmed_mean_square(free_e), 1e-300)), 4)}
    why, q = gate(t, P, tol, "the standard outline")
    found["q90_error"] = round(q, 5)
    if why:
        return None, {**found, "why": why}
    if abs(d) > MAX_OFFSET * tol:
        return None, {**found, "why": f"the surface would be offset by {abs(d):.4g}, over {MAX_OFFSET:g} tolerances "
                                      f"({MAX_OFFSET * tol:.4g})"}
    return t, found
