"""gear_standards: a gear's loop from an offset surface recognised as the ISO 53 gear it is, and rebuilt as it.

The truth is build123d's own outline of nodes/cad/gears (ISO 53: 20°, addendum 1, dedendum 1.25 modules); the
loops are eroded (moved into the material) by a known distance, as an extracted surface is, and made noisy. The fit
sees neither the module nor the offset."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from splatbridge.nodes.cad import gears
from splatbridge.nodes.reverse.gear_standards import fit_standard, standard_teeth
from splatbridge.nodes.reverse.gear_teeth import fit_teeth, outline_runs

from test_reverse_gear_teeth import _noisy, _outline  # (pytest puts this folder on sys.path)

Z, M = 18, 2.0


def _eroded(P, depth, material_inside=True):
    """P moved by ``depth`` into the material along its normals (the loop encloses the material, or a hole)."""
    P = np.asarray(P, float)
    x, y = P[:, 0], P[:, 1]
    if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
        P = P[::-1]  # counter-clockwise: the right-hand normal points out of the enclosed region
    t = np.roll(P, -1, 0) - np.roll(P, 1, 0)
    out = np.c_[t[:, 1], -t[:, 0]] / np.linalg.norm(t, axis=1, keepdims=True)
    return P + (-depth if material_inside else depth) * out


def _free_then_standard(P, z, tol, internal, mm_per_unit=1.0):
    free, why = fit_teeth(P, (0.0, 0.0), z, tol=tol)
    assert free is not None, why
    return free, *fit_standard(P, free, tol, internal, mm_per_unit=mm_per_unit)


def test_an_eroded_external_gear_is_rebuilt_as_its_iso_gear():
    gear = gears.external_gear(Z, M, 5.0, backlash=0.1)
    truth = _outline(gear, 400)
    P = _noisy(_eroded(_outline(gear), 0.2), 0.05, seed=3)
    free, std, found = _free_then_standard(P, Z, 0.45, internal=False)  # the demo's tolerances: 0.41-0.46
    r = gears.pitch_radius(Z, M)
    assert free.tip < r + M - 0.15  # the free fit takes the erosion as the gear's shape
    assert std is not None, found
    assert found["module"] == M
    assert found["offset"] == pytest.approx(-0.2, abs=0.05)  # into the material
    assert (std.tip, std.root, std.base) == pytest.approx((r + M, r - 1.25 * M, r * math.cos(math.radians(20))), abs=1e-9)
    Q, _ = outline_runs(std)
    d = cKDTree(truth).query(Q)[0]  # the rebuilt outline against the CAD's (backlash 0.1 mm: 0.025 mm a flank)
    assert np.median(d) < 0.03 and d.max() < 0.08, (np.median(d), d.max())
    d_free = cKDTree(truth).query(outline_runs(free)[0])[0]
    assert np.median(d_free) > 0.15  # the free outline sits on the eroded surface


def test_an_eroded_ring_gear_keeps_its_own_tip_circle():
    z = 54
    tip = gears.ring_tip_radius(18, z, M)  # cut short of the standard r - m
    ring = gears.internal_gear(z, M, 5.0, 3 * M, tip_radius=tip)
    P = _noisy(_eroded(_outline(ring), 0.2, material_inside=False), 0.05, seed=4)
    free, std, found = _free_then_standard(P, z, 0.45, internal=True)
    assert std is not None, found
    assert found["module"] == M and found["offset"] == pytest.approx(-0.2, abs=0.05)
    assert std.tip == pytest.approx(gears.pitch_radius(z, M) + 1.25 * M)  # the ring's root circle
    assert std.root == pytest.approx(tip, abs=0.06)  # its tip circle: fitted, with the erosion taken off


def test_a_part_in_metres_gets_the_module_in_mm():
    P = _noisy(_eroded(_outline(gears.external_gear(Z, M, 5.0)), 0.2), 0.05, seed=5) / 1000.0
    _, std, found = _free_then_standard(P, Z, 0.45e-3, internal=False, mm_per_unit=1000.0)
    assert std is not None, found
    assert found["module"] == M and std.tip == pytest.approx((gears.pitch_radius(Z, M) + M) / 1000.0)


def test_gears_that_are_not_standard_keep_the_free_fit():
    r = gears.pitch_radius(Z, 1.9)  # a module no standard lists: 5 % off 2.0, 9 % off 1.75
    odd_module = gears._outline(Z, 1.9, math.pi / (2 * Z), r + 1.9, r - 1.25 * 1.9)
    r = gears.pitch_radius(Z, M)
    shifted = gears._outline(Z, M, math.pi / (2 * Z) + 0.01, r + 1.2 * M, r - 1.05 * M)  # a profile shift of 0.2 m
    for wire in (odd_module, shifted):
        u = np.linspace(0, 1, 40, endpoint=False)
        P = np.concatenate([np.array([tuple(v)[:2] for v in e.positions(u)]) for e in wire.order_edges()])
        free, std, found = _free_then_standard(_noisy(P, 0.05, seed=6), Z, 0.3, internal=False)
        assert std is None and "why" in found, found
        assert free.tip > r  # the free fit stands


def test_the_standard_outline_is_nodes_cad_gears_own():
    t = standard_teeth((0.0, 0.0), Z, 0.0, M)
    Q, _ = outline_runs(t)
    truth = _outline(gears.external_gear(Z, M, 5.0), 400)
    assert cKDTree(truth).query(Q)[0].max() < 0.01
