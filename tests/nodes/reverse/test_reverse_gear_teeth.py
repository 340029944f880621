"""gear_teeth: an involute gear's outline fitted to a profile loop and rebuilt (reverse.prisms' gear loops).

The truth is build123d's own outline of nodes/cad/gears (B-spline involutes through exact involute points, arcs on
the tip and root circles): the fit never sees its parameters."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from splatbridge.nodes.cad import gears
from splatbridge.nodes.reverse.gear_teeth import fit_teeth, outline_runs

Z, M = 18, 2.0


def _outline(solid, per_edge=40):
    """(n, 2) points in order along the outer (or, ring: the inner) wire of the solid's bottom cap."""
    cap = min(solid.faces(), key=lambda f: f.center().Z)
    w = max([cap.outer_wire()] + list(cap.inner_wires()), key=lambda w_: len(w_.edges()))  # the toothed one
    u = np.linspace(0, 1, per_edge, endpoint=False)
    return np.concatenate([np.array([tuple(v)[:2] for v in e.positions(u)]) for e in w.order_edges()])


def _noisy(P, sigma, seed=0):
    """P moved along its normals by smooth noise of std ~sigma (a few mm correlation: an extracted surface's)."""
    rng = np.random.default_rng(seed)
    s = np.r_[0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]
    L = s[-1] + np.linalg.norm(P[0] - P[-1])
    e = sum(rng.normal() * np.cos(2 * math.pi * k * s / L + rng.uniform(0, 2 * math.pi)) for k in range(30, 400, 7))
    e *= sigma / e.std()
    t = np.roll(P, -1, 0) - np.roll(P, 1, 0)
    nrm = np.c_[t[:, 1], -t[:, 0]] / np.linalg.norm(t, axis=1, keepdims=True)
    return P + e[:, None] * nrm


def _rebuilt(t, P=None):
    Q, runs = outline_runs(t, P)
    kinds = [r["kind"] for r in runs]
    return Q, runs, {k: kinds.count(k) for k in set(kinds)}


def test_a_noisy_external_gear_is_recognised_with_its_circles_and_rebuilt_on_the_truth():
    gear = gears.external_gear(Z, M, 5.0)
    truth = _outline(gear, 400)  # the reference: 0.004 mm apart
    t, why = fit_teeth(_noisy(_outline(gear), 0.05), (0.0, 0.0), Z, tol=0.15)
    assert t is not None, why
    r = gears.pitch_radius(Z, M)
    assert t.tip == pytest.approx(r + gears.ADDENDUM * M, abs=0.03)
    assert t.root == pytest.approx(r - gears.DEDENDUM * M, abs=0.03)
    assert t.base == pytest.approx(r * math.cos(gears.PRESSURE_ANGLE), abs=0.25)
    assert abs(t.phase) < 0.005  # tooth 0 on +X
    assert t.differing == []
    Q, runs, kinds = _rebuilt(t)
    # per tooth: tip and root arcs, two involute flanks (B-splines), two radial flanks below the base circle
    assert kinds == {"arc": 2 * Z, "free": 2 * Z, "line": 2 * Z}
    assert runs[-1]["idx"][1] == len(Q) and all(a["idx"][1] == b["idx"][0] for a, b in zip(runs, runs[1:]))
    d = cKDTree(truth).query(Q)[0]  # the rebuilt outline's points against the CAD outline (0.05 mm noise in)
    assert np.median(d) < 0.02 and d.max() < 0.08, (np.median(d), d.max())


def test_a_ring_gear_has_involute_spaces_and_no_radial_flanks():
    z = 54
    ring = gears.internal_gear(z, M, 5.0, 3 * M, tip_radius=gears.ring_tip_radius(18, z, M))
    truth = _outline(ring, 400)
    t, why = fit_teeth(_noisy(_outline(ring), 0.05, seed=1), (0.0, 0.0), z, tol=0.15)
    assert t is not None, why
    r = gears.pitch_radius(z, M)
    assert t.tip == pytest.approx(r + gears.DEDENDUM * M, abs=0.03)  # the spaces' tips: the ring's roots
    assert t.root == pytest.approx(gears.ring_tip_radius(18, z, M), abs=0.03)
    assert t.base < t.root  # the involute starts at the inner circle
    Q, _, kinds = _rebuilt(t)
    assert kinds == {"arc": 2 * z, "free": 2 * z}
    assert np.median(cKDTree(truth).query(Q)[0]) < 0.02


def test_a_missing_tooth_keeps_its_measured_gap():
    P = _noisy(_outline(gears.external_gear(Z, M, 5.0)), 0.03, seed=2)
    r_root = gears.pitch_radius(Z, M) - gears.DEDENDUM * M
    a = np.arctan2(P[:, 1], P[:, 0])
    gap = np.abs((a - 5 * 2 * math.pi / Z + math.pi) % (2 * math.pi) - math.pi) < math.pi / Z * 0.999  # tooth 5's period
    P[gap] *= (r_root / np.linalg.norm(P[gap], axis=1))[:, None]  # cut down to the root circle
    s = np.r_[0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]  # evenly spaced again, as a contour is
    u = np.arange(0, s[-1], 0.05)
    P = np.c_[np.interp(u, s, P[:, 0]), np.interp(u, s, P[:, 1])]
    t, why = fit_teeth(P, (0.0, 0.0), Z, tol=0.1)
    assert t is not None, why
    assert t.differing == [5]
    Q, runs, _ = _rebuilt(t, P)
    qa = np.arctan2(Q[:, 1], Q[:, 0])
    there = np.abs((qa - 5 * 2 * math.pi / Z + math.pi) % (2 * math.pi) - math.pi) < 0.5 * math.pi / Z
    assert there.any() and np.linalg.norm(Q[there], axis=1).max() < r_root + 0.1  # no tooth put back
    assert {r["kind"] for r in runs if r.get("measured")} == {"line"}  # a chain of short lines, as measured
    other = ~there & (np.abs((qa - 8 * 2 * math.pi / Z + math.pi) % (2 * math.pi) - math.pi) < 0.5 * math.pi / Z)
    assert np.linalg.norm(Q[other], axis=1).max() == pytest.approx(r_root + 2.25 * M, abs=0.05)  # tooth 8 is


def test_lobes_that_are_not_involute_teeth_are_not_a_gear():
    th = np.linspace(0, 2 * math.pi, 6000, endpoint=False)
    for r in (10 + 1.2 * np.tanh(3 * np.cos(12 * th)),  # a rounded toothed knob
              10 + 1.0 * np.cos(8 * th)):  # a cam
        t, why = fit_teeth(np.c_[r * np.cos(th), r * np.sin(th)], (0.0, 0.0), 12 if r.max() > 11.1 else 8, tol=0.05)
        assert t is None and "exceeds the tolerance" in why, why
    t, why = fit_teeth(np.c_[10 * np.cos(th), 10 * np.sin(th)], (0.0, 0.0), 12, tol=0.05)  # a bore
    assert t is None and why.startswith("depth")


def test_a_piece_fused_onto_two_teeth_leaves_the_others_rebuilt():
    # a TSDF mesh can fuse a neighbour's piece to a gear where the two touch (the held-out bridge gearbox's planet):
    # the loop then reaches 4-6 mm past the tip circle over two teeth
    P = _noisy(_outline(gears.external_gear(Z, M, 5.0)), 0.03, seed=7)
    r_tip = gears.pitch_radius(Z, M) + gears.ADDENDUM * M
    a = np.arctan2(P[:, 1], P[:, 0])
    p = 2 * math.pi / Z
    on = (a > -p / 2) & (a < 1.5 * p)  # teeth 0 and 1
    bump = r_tip + 5.0 * np.sin(np.pi * (a[on] + p / 2) / (2 * p))
    r = np.linalg.norm(P[on], axis=1)
    P[on] *= (np.maximum(r, bump) / r)[:, None]
    t, why = fit_teeth(P, (0.0, 0.0), Z, tol=0.15)
    assert t is not None, why
    assert set(t.differing) >= {0, 1} and len(t.differing) <= 3, t.differing
    assert t.tip == pytest.approx(r_tip, abs=0.05)
    assert t.root == pytest.approx(gears.pitch_radius(Z, M) - gears.DEDENDUM * M, abs=0.05)
