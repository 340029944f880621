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
