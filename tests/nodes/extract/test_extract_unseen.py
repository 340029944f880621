"""extract.tsdf's fill_unseen: Gaussians that no camera observes enter the TSDF as oriented disks, so the
mesh also covers surfaces outside every line of sight. Reference: an analytic sphere seen from above only."""

import numpy as np
import pytest

import extract_testkit as K
from splatbridge.artifacts import Cameras, Gaussians, Mesh
from splatbridge.nodes.extract import fusion
from splatbridge.nodes.extract.tsdf import tsdf

R = 20.0  # sphere radius, mm


def _sphere_gaussians(n: int, seed: int = 0) -> Gaussians:
    """Flat Gaussians on a Fibonacci sphere of radius R: shortest axis = outward normal (as from_samples)."""
    from scipy.spatial.transform import Rotation

    i = np.arange(n) + 0.5
    phi, theta = np.arccos(1 - 2 * i / n), np.pi * (1 + 5**0.5) * i
    nrm = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)
    a = np.where(np.abs(nrm[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    t1 = np.cross(nrm, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    q = Rotation.from_matrix(np.stack([t1, np.cross(nrm, t1), nrm], 2)).as_quat()
    s = 1.2 * np.sqrt(4 * np.pi * R**2 / n)
    ls = np.log(np.array([[s, s, 0.1 * s]])).repeat(n, 0)
    return Gaussians(R * nrm, ls, np.concatenate([q[:, 3:], q[:, :3]], 1), np.full(n, 4.0), np.zeros((n, 1, 3)),
                     units="mm")


def _top_cameras(n: int = 6, size: int = 64) -> Cameras:
    """Cameras above the sphere (elevation 50-70°): the lower part of the sphere is seen by none."""
    w2c = []
    for k in range(n):
        el, az = np.radians(50 + 20 * (k % 2)), 2 * np.pi * k / n
        eye = 4 * R * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        w2c.append(K.look_at(eye, np.zeros(3)))
    f = 0.5 * size / np.tan(np.radians(20))
    return Cameras(np.stack(w2c), f, f, size / 2, size / 2, size, size)


@pytest.fixture(scope="module")
def scene():
    return _sphere_gaussians(6000), _top_cameras()


def _radial_error(m: Mesh) -> np.ndarray:
    return np.abs(np.linalg.norm(m.vertices, axis=1) - R)


def test_unseen_points_is_the_hidden_cap(scene):
    """Points below the cameras' horizon (z < -R sin 20° minus a margin) are unseen; points on top are seen."""
    g, cams = scene
    z = np.linspace(-R, R, 9)
    P = np.stack([np.sqrt(R**2 - z**2), np.zeros_like(z), z], 1)
    # exact depth of the sphere, ray-cast, so the test does not depend on the rasteriser
    depth, alpha = _raycast_sphere(cams)
    K_ = np.stack([cams.fx, cams.fy, cams.cx, cams.cy], 1)
    un = fusion.unseen_points(P, depth, alpha, cams.w2c, K_, tol=0.5)
    assert un[z < -0.5 * R].all() and not un[z > 0.5 * R].any()


def _raycast_sphere(cams: Cameras):
    C, H, W = len(cams), cams.height, cams.width
    D, A = np.zeros((C, H, W), np.float32), np.zeros((C, H, W), np.float32)
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    for c in range(C):
        d_cam = np.stack([(u - cams.cx[c]) / cams.fx[c], (v - cams.cy[c]) / cams.fy[c], np.ones_like(u)], -1)
        Rw = cams.w2c[c, :3, :3]
        o = -Rw.T @ cams.w2c[c, :3, 3]
        d = d_cam @ Rw  # world direction (unnormalised, camera z = 1)
        a, b, cc = (d * d).sum(-1), 2 * (d @ o), o @ o - R**2
        disc = b * b - 4 * a * cc
        hit = disc > 0
        t = np.where(hit, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), 0)
        D[c], A[c] = np.where(hit, t, 0), hit
    return D, A


def test_fill_unseen_closes_the_sphere(scene):
    """With fill_unseen the hidden cap (z < -0.5 R, below every camera's horizon) is meshed: every reference
    point there lies within 0.8 voxel of a vertex and the cap's vertices within 0.3 voxel of the sphere
    (the disks' planar signed distance; sagitta ~0.15 voxel); without it the cap has no surface at all."""
    from scipy.spatial import cKDTree

    g, cams = scene
    voxel = 2 * R / 48
    ref = _sphere_gaussians(4000, seed=1).means
    ref = ref[ref[:, 2] < -0.5 * R]
    full = tsdf(g, cams, voxel_size=voxel, render_scale=1.0)
    part = tsdf(g, cams, voxel_size=voxel, render_scale=1.0, fill_unseen=False)
    d_full = cKDTree(full.vertices).query(ref)[0]
    d_part = cKDTree(part.vertices).query(ref)[0]
    assert d_full.max() < 0.8 * voxel, d_full.max() / voxel
    assert np.median(d_part) > 0.1 * R  # nothing there without the fill
    cap = full.vertices[:, 2] < -0.6 * R
    assert cap.sum() > 100
    assert _radial_error(full)[cap].max() < 0.3 * voxel, _radial_error(full)[cap].max() / voxel
    assert full.vertices[:, 2].min() < -0.98 * R


def test_integrate_points_plane():
    """Oriented points on the plane z = 0.3 in an empty volume: the marched surface is that plane (to 1e-3 of
    a voxel, the zero of a linear signed distance), normals up."""
    vs = 0.1
    vol = fusion.BrickVolume(np.zeros(3), vs, np.array([32, 32, 32]), np.zeros((0, 3), np.int32),
                             np.ones((0, 8, 8, 8), np.float32), np.zeros((0, 8, 8, 8), np.float32), 4 * vs)
    g = np.arange(0.8, 2.4, 0.05)
    P = np.stack(np.meshgrid(g, g, [0.3], indexing="ij"), -1).reshape(-1, 3)
    N = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    fusion.integrate_points(vol, P, N, np.full(len(P), 2 * vs))
    V, F = fusion.extract_surface(vol)
    assert len(F) > 100
    assert np.abs(V[:, 2] - 0.3).max() < 1e-3 * vs
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert (n[:, 2] > 0).all()  # outward = along the points' normals


def _empty_volume(vs: float, n: int, origin, trunc_voxels: float = 4.0) -> fusion.BrickVolume:
    return fusion.BrickVolume(np.asarray(origin, np.float64), vs, np.array([n, n, n]), np.zeros((0, 3), np.int32),
                              np.ones((0, 8, 8, 8), np.float32), np.zeros((0, 8, 8, 8), np.float32), trunc_voxels * vs)


def _cube_samples(h: float, step: float):
    """Oriented samples on the six faces of the cube [-h, h]³ (cell centres of a grid of ``step``, so none
    sits on an edge with two normals), exact outward normals."""
    g = np.arange(-h + 0.5 * step, h, step)
    a, b = (x.ravel() for x in np.meshgrid(g, g, indexing="ij"))
    P, N = [], []
    for axis in range(3):
        for sgn in (-1.0, 1.0):
            p = np.zeros((len(a), 3))
            p[:, axis], p[:, (axis + 1) % 3], p[:, (axis + 2) % 3] = sgn * h, a, b
            n = np.zeros(3)
            n[axis] = sgn
            P.append(p)
            N.append(np.tile(n, (len(a), 1)))
    return np.concatenate(P), np.concatenate(N)


def _cube_distance(V: np.ndarray, h: float) -> np.ndarray:
    q = np.abs(V) - h
    return np.abs(np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(1), 0))


def test_integrate_nearest_cube_has_no_fins():
    """Exact oriented samples of a cube: the nearest-point signed distance (Hoppe 1992) marches to the cube,
    every vertex within 0.3 voxel of its surface, edges included. The disk vote (integrate_points, every disk
    covering a voxel votes with its own plane), on the same samples, grows fins past the edges: > 1 voxel."""
    vs, h = 0.1, 1.0
    P, N = _cube_samples(h, 0.1)
    r = np.full(len(P), 2 * vs)
    errs = {}
    for name, fn in (("nearest", fusion.integrate_nearest), ("disks", fusion.integrate_points)):
        vol = fn(_empty_volume(vs, 32, [-1.6] * 3), P, N, r)
        V, F = fusion.extract_surface(vol)
        assert len(F) > 1000
        errs[name] = _cube_distance(V, h).max() / vs
    assert errs["nearest"] < 0.3, errs
    assert errs["disks"] > 1.0, errs  # the failure nearest removes (if this fails, the test lost its point)


def test_integrate_points_weight_and_band():
    """weights=3 equals integrating each point three times; a band of 1 voxel writes only voxels within one
    voxel of the plane (and still marches to it)."""
    vs = 0.1
    g = np.arange(0.8, 2.4, 0.05)
    P = np.stack(np.meshgrid(g, g, [0.3], indexing="ij"), -1).reshape(-1, 3)
    N = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    r = np.full(len(P), 2 * vs)
    a = fusion.integrate_points(_empty_volume(vs, 32, [0, 0, 0]), P, N, r, weights=3.0)
    b = fusion.integrate_points(_empty_volume(vs, 32, [0, 0, 0]), np.repeat(P, 3, 0), np.repeat(N, 3, 0),
                                np.repeat(r, 3))
    assert np.allclose(a.weight, b.weight) and np.allclose(a.tsdf, b.tsdf, atol=1e-6)
    c = fusion.integrate_points(_empty_volume(vs, 32, [0, 0, 0]), P, N, r, band=vs)
    z = c.origin[2] + vs * (8 * c.brick_coords[:, 2, None, None, None] + np.arange(8)[None, None, None, :])
    zz = np.broadcast_to(z, c.weight.shape)
    assert zz[c.weight > 0].min() >= 0.3 - vs - 1e-9 and zz[c.weight > 0].max() <= 0.3 + vs + 1e-9
    V, _ = fusion.extract_surface(c)
    assert np.abs(V[:, 2] - 0.3).max() < 1e-3 * vs


def test_observed_counts_match_unseen_points(scene):
    """observed_counts == 0 exactly where unseen_points is True; the sphere's top is seen by all 6 cameras,
    its hidden cap by none."""
    g, cams = scene
    depth, alpha = _raycast_sphere(cams)
    K_ = np.stack([cams.fx, cams.fy, cams.cx, cams.cy], 1)
    P = g.means
    cnt = fusion.observed_counts(P, depth, alpha, cams.w2c, K_, tol=0.5)
    assert np.array_equal(cnt == 0, fusion.unseen_points(P, depth, alpha, cams.w2c, K_, tol=0.5))
    assert cnt.max() <= len(cams)
    # near the top a pixel's depth spreads by its footprint x tan(view angle); a looser tol sees all 6
    assert (fusion.observed_counts(P[P[:, 2] > 0.95 * R], depth, alpha, cams.w2c, K_, tol=1.5) == len(cams)).all()
    assert (cnt[P[:, 2] < -0.5 * R] == 0).all()


def test_fill_unseen_views_and_nearest(scene):
    """unseen_views=6 (every Gaussian a disk, nearest-point SDF, weight 30): the sphere's vertices follow the
    Gaussians' own disks where the six 64² top views graze it: 90 % within 0.4 voxel of the sphere, against
    > 1 voxel with the v3 fill (only the hidden Gaussians); antialiased with surfel depth is refused by name."""
    from splatbridge.errors import InputError

    g, cams = scene
    voxel = 2 * R / 48
    kw = dict(voxel_size=voxel, render_scale=1.0, mode="3dgs")
    m = tsdf(g, cams, unseen_views=6, seen_tol_voxels=1.5, unseen_sdf="nearest", unseen_weight=30.0,
             unseen_band_voxels=2.0, **kw)
    base = tsdf(g, cams, **kw)
    p90, p90_base = (np.percentile(_radial_error(x), 90) / voxel for x in (m, base))
    assert p90 < 0.4 and p90_base > 1.0, (p90, p90_base)
    assert m.vertices[:, 2].min() < -0.98 * R
    with pytest.raises(InputError, match="antialiased"):
        tsdf(g, cams, voxel_size=voxel, mode="surfel", antialiased=True)
