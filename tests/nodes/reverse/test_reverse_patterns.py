"""patterns: a profile's rotational symmetry found and its repeats averaged (reverse.prisms' fold)."""

import math

import numpy as np
import pytest
from matplotlib.path import Path as MPath
from scipy.spatial import cKDTree

from splatbridge.nodes.reverse.patterns import fold_profile, strongest_harmonic, symmetry_order
from splatbridge.nodes.reverse.prisms import field_loops, nest_loops

PX = 0.05
BAND = 1.0


def _toothed(n, centre, *, noise=0.0, seed=0, m=6000, notch=False):
    """(M, 2) closed curve: a rounded n-toothed wheel (radius 10 +- 1.2) about centre, each repeat with its own
    smooth radial scatter (std ~noise); notch: one 1 mm deep, 0.8 mm wide cut in the first tooth."""
    th = np.linspace(0, 2 * math.pi, m, endpoint=False)
    r = 10 + 1.2 * np.tanh(3 * np.cos(n * th))
    if noise:
        rng = np.random.default_rng(seed)
        for k in range(2, 40):  # harmonics that are not multiples of n: unlike from tooth to tooth
            if k % n:
                r += noise * math.sqrt(2 / 38) * rng.normal() * np.cos(k * th + rng.uniform(0, 2 * math.pi))
    if notch:
        r = np.where(np.abs(((th + math.pi) % (2 * math.pi)) - math.pi) < 0.04, r - 1.0, r)
    return np.c_[centre[0] + r * np.cos(th), centre[1] + r * np.sin(th)]


def _field(P, lo, shape):
    """Signed distance (positive inside) of the pixel centres to the closed polygon P, clipped at +-BAND."""
    H, W = shape
    jj, ii = np.meshgrid(np.arange(W), np.arange(H))
    G = np.c_[lo[0] + (jj.ravel() + 0.5) * PX, lo[1] + (ii.ravel() + 0.5) * PX]
    seg = np.r_[P, P[:1]]
    t = np.linspace(0, 1, 8, endpoint=False)
    dense = (seg[:-1, None, :] + t[None, :, None] * (seg[1:] - seg[:-1])[:, None, :]).reshape(-1, 2)
    d = np.minimum(cKDTree(dense).query(G)[0], BAND)
    inside = MPath(P).contains_points(G)
    return np.where(inside, d, -d).reshape(H, W)


def _setup(P):
    lo = P.min(0) - 2 * BAND
    shape = tuple((np.ceil((P.max(0) + 2 * BAND - lo) / PX)).astype(int)[::-1])
    f = _field(P, lo, shape)
    return f, lo, nest_loops(field_loops(f, lo, PX), min_area=(10 * PX) ** 2)


def _distances(loops, truth):
    """(median, 90th percentile) distance of the loops' points to the true curve."""
    d = cKDTree(truth).query(np.concatenate(loops))[0]
    return float(np.median(d)), float(np.quantile(d, 0.9))


def test_a_noisy_toothed_profile_is_found_twelve_fold_and_folding_divides_its_scatter():
    c = np.array([3.2, -1.7])
    truth = _toothed(12, c)
    f, lo, nested = _setup(_toothed(12, c, noise=0.12, seed=1))
    g, info = fold_profile(f, lo, PX, nested, BAND)
    assert info is not None and info["order"] == 12
    # the centre: the area centroid refined by the symmetry, within a fifth of a pixel
    assert np.linalg.norm(np.array(info["centre"]) - c) < 0.2 * PX
    before = _distances([L for o, hs in nested for L in (o, *hs)], truth)
    after = _distances([L for o, hs in nest_loops(field_loops(g, lo, PX), (10 * PX) ** 2) for L in (o, *hs)], truth)
    assert before[0] > 0.025 and before[1] > 0.1  # the scatter is there to remove
    # it lies in harmonics that are not multiples of 12: the 12 rotations cancel it, except where one repeat's
    # excursion exceeds 4 scatters (kept as its own, as a keyway would be: 3 % of the pixels here)
    assert after[0] < before[0] / 2.5 and after[1] < before[1] / 2.5
    assert info["unique"] < 0.05
    # the repeats' scatter is the noisy outline's own (its distance to the truth), and the noise left its sqrt(12)th
    assert 0.5 * before[0] < info["scatter"] < 3 * before[0]
    assert info["noise"] == pytest.approx(info["scatter"] / math.sqrt(12))


def test_a_unique_notch_is_kept_and_not_copied_to_the_other_teeth():
    c = np.array([0.0, 0.0])
    f, lo, nested = _setup(_toothed(8, c, noise=0.05, seed=2, notch=True))
    g, info = fold_profile(f, lo, PX, nested, BAND)
    assert info is not None and info["order"] == 8

    def value(field, ang, r):
        j = int((c[0] + r * math.cos(ang) - lo[0]) / PX)
        i = int((c[1] + r * math.sin(ang) - lo[1]) / PX)
        return field[i, j]

    # inside the notch (the first tooth's tip, 0.5 mm below its outline): outside the part before and after
    assert value(f, 0.0, 10.7) < 0 and value(g, 0.0, 10.7) < 0
    # the same spot on every other tooth stays inside the part
    for k in range(1, 8):
        assert value(g, 2 * math.pi * k / 8, 10.7) > 0


def test_shapes_without_a_rotational_symmetry_are_not_folded():
    # an L-shaped plate: no n-fold symmetry
    L = np.array([(0, 0), (20, 0), (20, 6), (7, 6), (7, 14), (0, 14)], float)
    P = np.concatenate([np.linspace(L[i], L[(i + 1) % len(L)], 400, endpoint=False) for i in range(len(L))])
    f, lo, nested = _setup(P)
    g, info = fold_profile(f, lo, PX, nested, BAND)
    assert info is None and g is f


def test_a_rectangle_is_two_fold():
    R = np.array([(0, 0), (16, 0), (16, 9), (0, 9)], float)
    P = np.concatenate([np.linspace(R[i], R[(i + 1) % 4], 500, endpoint=False) for i in range(4)])
    f, lo, nested = _setup(P)
    outer, holes = nested[0]
    c = outer.mean(0)
    r = np.linalg.norm(outer - c, axis=1)
    n, match = symmetry_order(f, lo, PX, c, strongest_harmonic(f, lo, PX, c, float(r.min()), float(r.max())))
    assert n == 2 and match < 0.05
