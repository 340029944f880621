"""nodes/_triangles.closest_on_triangles (the one point-to-triangle query of repair and report) against
trimesh's closest_point, including points in every Voronoi region and a degenerate triangle."""

import numpy as np
import trimesh

from splatbridge.nodes._triangles import closest_on_triangles
from splatbridge.nodes.report.colouring import _point_triangle_distance


def test_closest_points_match_trimesh_in_every_region():
    rng = np.random.default_rng(7)
    T = rng.normal(size=(400, 3, 3))
    P = rng.normal(size=(400, 3)) * 2.0  # far and near: interior, edge and vertex regions all occur
    got = closest_on_triangles(P, T[:, 0], T[:, 1], T[:, 2])
    want = trimesh.triangles.closest_point(T, P)
    np.testing.assert_allclose(got, want, atol=1e-9)
    np.testing.assert_allclose(_point_triangle_distance(P, T[:, 0], T[:, 1], T[:, 2]),
                               np.linalg.norm(P - want, axis=1), atol=1e-9)


def test_degenerate_triangle_gives_the_nearest_point_of_its_segment():
    A, B = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    P = np.array([[0.5, 1.0, 0.0], [2.0, 0.5, 0.0], [-1.0, 0.0, 3.0]])
    got = closest_on_triangles(P, A, A.copy(), B)  # A == B: a segment
    np.testing.assert_allclose(got, [[0.5, 0, 0], [1, 0, 0], [0, 0, 0]], atol=1e-12)
