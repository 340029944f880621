"""Tangent contacts for reverse.brep (issue 17): one pair search (cells.tangent_pairs) serves both the cell
complex and brep.tangent_cuts; the two sides of a thin wall (parallel, close, normals opposed) are no
tangent contact. Synthetic samples with exact geometry as the reference."""

import numpy as np

from splatbridge.nodes.reverse import brep as B
from splatbridge.nodes.reverse import cells as C


def _plane_item(X, n, idx):
    n = np.asarray(n, float)
    return {"type": "plane", "params": {"normal": n.tolist(), "d": float(-(n @ X[idx[0]]))}, "inliers": idx.tolist()}


def _fillet_on_floor(r=5.0, step=0.25):
    """The floor z = 0 (x < 0) and a quarter cylinder of radius r (axis along y at x = 0, z = r) tangent to
    it along the line x = 0, z = 0; outward normals; returns points, normals, items."""
    g = np.arange(-20, 0, step)
    y = np.arange(0, 10, step)
    F = np.array([(x, yy, 0.0) for x in g for yy in y])
    Fn = np.tile([0, 0, -1.0], (len(F), 1))
    t = np.arange(0, np.pi / 2, step / r)
    Cp = np.array([(r * np.sin(a), yy, r - r * np.cos(a)) for a in t for yy in y])
    Cn = np.array([(np.sin(a), 0.0, -np.cos(a)) for a in t for yy in y])
    P, N = np.r_[F, Cp], np.r_[Fn, Cn]
    fi, ci = np.arange(len(F)), np.arange(len(F), len(P))
    cyl = {"type": "cylinder", "params": {"point": [0.0, 0.0, r], "axis": [0.0, 1.0, 0.0], "radius": r},
           "inliers": ci.tolist()}
    return P, N, [_plane_item(P, [0, 0, -1.0], fi), cyl]


def test_fillet_is_a_tangent_pair_and_its_cut_passes_through_the_contact_line():
    P, N, items = _fillet_on_floor()
    pairs = C.tangent_pairs(items, P, N, 1.0)
    assert pairs == [(0, 1)]
    (a, b, ia, ib), = C.tangent_pairs(items, P, N, 1.0, contacts=True)
    assert (a, b) == (0, 1) and len(ia) == len(ib) > 3
    assert np.all(np.linalg.norm(P[ia] - P[ib], axis=1) <= 1.0)  # contacts within the reach
    cuts = B.tangent_cuts(items, P, N, 1.0)
    assert [c[0] for c in cuts] == [0, 1]  # one cut per side of the one pair
    (_, o, n), (_, o2, n2) = cuts
    assert np.allclose(o, o2) and np.allclose(n, -n2)
    assert abs(o[0]) < 0.5 and abs(o[2]) < 0.5  # at the contact line x = 0, z = 0 (sample step 0.25)
    assert abs(n[0]) > 0.95  # the cut plane separates floor (x < 0) from fillet (x > 0)
    assert n[0] > 0  # pointing away from primitive 0, the floor


def test_the_two_sides_of_a_thin_wall_are_no_tangent_pair():
    g = np.arange(0, 10, 0.25)
    top = np.array([(x, y, 1.0) for x in g for y in g])
    bot = top - [0, 0, 1.0]  # 1 unit below: within the reach, normals antiparallel (outward on both sides)
    P = np.r_[top, bot]
    N = np.r_[np.tile([0, 0, 1.0], (len(top), 1)), np.tile([0, 0, -1.0], (len(bot), 1))]
    items = [_plane_item(P, [0, 0, 1.0], np.arange(len(top))),
             _plane_item(P, [0, 0, -1.0], np.arange(len(top), len(P)))]
    assert C.tangent_pairs(items, P, N, 1.5) == []
    assert B.tangent_cuts(items, P, N, 1.5) == []
    N[len(top):] *= -1  # same orientation: two parallel sheets touching within reach count as tangent
    assert C.tangent_pairs(items, P, N, 1.5) == [(0, 1)]
