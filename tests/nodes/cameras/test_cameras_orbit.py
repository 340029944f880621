"""cameras.orbit: every camera looks at the bbox centre, sees the whole object, respects the frame's up."""

import math

import numpy as np
import pytest
import trimesh

from splatbridge import InputError
from splatbridge.artifacts import Mesh
from splatbridge.nodes.cameras.orbit import look_at, orbit, orbit_cameras


def _project(cams, pts):
    """(C, P, 2) pixel coordinates and (C, P) camera z of world points, straight from the pinhole model."""
    ph = np.concatenate([pts, np.ones((len(pts), 1))], 1)
    pc = np.einsum("cij,pj->cpi", cams.w2c, ph)[..., :3]
    u = cams.fx[:, None] * pc[..., 0] / pc[..., 2] + cams.cx[:, None]
    v = cams.fy[:, None] * pc[..., 1] / pc[..., 2] + cams.cy[:, None]
    return np.stack([u, v], -1), pc[..., 2]


def _box_mesh(frame):
    box = trimesh.creation.box(extents=[4.0, 1.0, 2.0])
    box.apply_translation([10.0, -3.0, 5.0])
    return Mesh(box.vertices, box.faces, frame=frame)


@pytest.mark.parametrize("frame", ["z_up", "y_up"])
@pytest.mark.parametrize("layout, elev", [("fibonacci", (-90, 90)), ("rings", (-90, 90)),
                                          ("fibonacci", (0, 90)), ("rings", (10, 60))])
def test_orbit_sees_centre_and_whole_object(frame, layout, elev):
    mesh = _box_mesh(frame)
    cams = orbit(mesh, n_views=13, layout=layout, width=80, height=60, fov_deg=40.0,
                 min_elevation_deg=elev[0], max_elevation_deg=elev[1])
    assert len(cams) == 13 and cams.frame == frame
    centre = 0.5 * (mesh.vertices.min(0) + mesh.vertices.max(0))
    uv, z = _project(cams, centre[None])
    np.testing.assert_allclose(uv[:, 0], np.broadcast_to([40.0, 30.0], (13, 2)), atol=1e-9)
    assert np.all(z > 0)
    # every vertex in front of the camera and inside the image
    uv, z = _project(cams, mesh.vertices)
    assert np.all(z > 0)
    assert np.all((uv[..., 0] > 0) & (uv[..., 0] < 80) & (uv[..., 1] > 0) & (uv[..., 1] < 60))
    # elevation of every camera centre inside the limits, measured against the frame's up axis
    up = np.array([0, 0, 1.0]) if frame == "z_up" else np.array([0, 1.0, 0])
    eyes = np.linalg.inv(cams.w2c)[:, :3, 3]
    d = eyes - centre
    el = np.degrees(np.arcsin(d @ up / np.linalg.norm(d, axis=1)))
    assert np.all(el >= elev[0] - 1e-9) and np.all(el <= elev[1] + 1e-9)
    # world up points up in the image (the OpenCV y axis points down)
    assert np.all(cams.w2c[:, 1, :3] @ up < 0)
    uv_up, _ = _project(cams, (centre + 0.1 * up)[None])
    assert np.all(uv_up[:, 0, 1] < 30.0)


def test_orbit_distance_is_tight():
    """distance_factor = 1 puts the bounding ball tangent to the narrower image border."""
    c, r = np.array([1.0, 2.0, 3.0]), 2.0
    cams = orbit_cameras(c, r, n_views=5, width=100, height=50, fov_deg=60.0, distance_factor=1.0)
    eyes = np.linalg.inv(cams.w2c)[:, :3, 3]
    f = 50 / math.tan(math.radians(30))
    half = math.atan(25 / f)
    np.testing.assert_allclose(np.linalg.norm(eyes - c, axis=1), r / math.sin(half), rtol=1e-12)
    assert cams.fx[0] == pytest.approx(f) and cams.fy[0] == pytest.approx(f)
    assert orbit_cameras(c, r, focal_px=123.0).fx[0] == 123.0


def test_layouts():
    d_fib = np.linalg.inv(orbit_cameras([0, 0, 0], 1.0, n_views=50).w2c)[:, :3, 3]
    d_fib /= np.linalg.norm(d_fib, axis=1, keepdims=True)
    # Fibonacci directions spread over the sphere: mean close to 0 and no two nearly equal
    assert np.linalg.norm(d_fib.mean(0)) < 0.05
    cos = d_fib @ d_fib.T - 2 * np.eye(50)
    assert cos.max() < math.cos(math.radians(15))
    rings = orbit_cameras([0, 0, 0], 1.0, n_views=10, layout="rings", n_rings=3, min_elevation_deg=0,
                          max_elevation_deg=90)
    z = np.round(np.linalg.inv(rings.w2c)[:, 2, 3], 9)
    assert len(np.unique(z)) == 3 and sorted(np.unique(z, return_counts=True)[1]) == [3, 3, 4]


def test_deterministic_and_poles():
    a = orbit_cameras([0, 0, 0], 1.0, n_views=8)
    b = orbit_cameras([0, 0, 0], 1.0, n_views=8)
    np.testing.assert_array_equal(a.w2c, b.w2c)
    # a single ring at the pole: the view direction is parallel to up, look_at must stay a rotation
    top = orbit_cameras([0, 0, 0], 1.0, n_views=1, layout="rings", n_rings=1, min_elevation_deg=90)
    r = top.w2c[0, :3, :3]
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(r[2], [0, 0, -1], atol=1e-12)


def test_look_at_axes():
    """Camera at (0, -5, 0) looking at the origin, z up: x right = +x, y down = -z, z forward = +y."""
    m = look_at([0, -5, 0], [0, 0, 0], [0, 0, 1])
    np.testing.assert_allclose(m[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-15)
    np.testing.assert_allclose(m @ [0, 0, 0, 1], [0, 0, 5, 1], atol=1e-15)


def test_orbit_bad_input():
    with pytest.raises(InputError, match="empty"):
        orbit(Mesh(np.zeros((0, 3)), np.zeros((0, 3))))
    with pytest.raises(InputError, match="radius"):
        orbit_cameras([0, 0, 0], 0.0)
    with pytest.raises(InputError, match="min_elevation_deg <= max_elevation_deg"):
        orbit_cameras([0, 0, 0], 1.0, min_elevation_deg=30, max_elevation_deg=10)
    with pytest.raises(InputError, match="n_rings"):
        orbit_cameras([0, 0, 0], 1.0, n_views=2, layout="rings", n_rings=3)
