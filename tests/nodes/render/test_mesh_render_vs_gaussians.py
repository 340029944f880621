"""render.mesh and render.gaussians share one camera model: surfels sampled on a sphere match its mesh render."""

import numpy as np
import trimesh
from scipy.ndimage import binary_erosion

from splatbridge.artifacts import Gaussians, Mesh
from splatbridge.nodes.cameras.orbit import orbit_cameras
from splatbridge.nodes.render.mesh_render import render_mesh
from splatbridge.nodes.render.nodes import render_gaussians

CENTRE, RADIUS = np.array([0.3, -0.2, 0.1]), 1.0
# 3DGS gives every pixel of a splat its centre's depth, so on a surface inclined by θ the front-most
# neighbour (≈ 0.5-1 px away after the 0.3 px² low-pass) leads by ~ tan θ · footprint: compare where the
# sphere faces the camera within 18° (tan θ < 0.33, measured ≤ 0.5 %), loosely (5 %) within 60°
DEPTH_RTOL_HEAD_ON = 1e-2
DEPTH_RTOL_60DEG = 5e-2
CENTROID_TOL_PX = 0.1  # a half-pixel or axis-flip mismatch between the two camera models moves it 0.5 px+
SILHOUETTE_GROWTH_PX = 2  # the low-pass widens edge-on splats: the Gaussian silhouette is ~1 px larger


def _quat_z_to(n):
    """wxyz rotations taking +z to the unit vectors n (N, 3)."""
    z = np.array([0.0, 0, 1])
    axis = np.cross(z, n)
    s = np.linalg.norm(axis, axis=1)
    c = n @ z
    ang = np.arctan2(s, c)
    axis = np.where(s[:, None] > 1e-12, axis / np.maximum(s, 1e-12)[:, None], [1.0, 0, 0])
    return np.concatenate([np.cos(ang / 2)[:, None], np.sin(ang / 2)[:, None] * axis], 1)


def test_mesh_and_gaussian_renders_agree():
    ico = trimesh.creation.icosphere(subdivisions=5, radius=RADIUS)
    mesh = Mesh(ico.vertices + CENTRE, ico.faces, vertex_normals=ico.vertices / RADIUS)
    pts = trimesh.creation.icosphere(subdivisions=4).vertices  # 2562 unit vectors, spacing ~0.075
    s = 0.05
    g = Gaussians(CENTRE + RADIUS * pts, np.log(np.tile([s, s, 0.05 * s], (len(pts), 1))), _quat_z_to(pts),
                  np.full(len(pts), 6.0), np.zeros((len(pts), 1, 3)))
    cams = orbit_cameras(CENTRE, RADIUS, n_views=2, width=48, height=40, fov_deg=40.0, distance_factor=1.3)
    rm = render_mesh(mesh, cams, light="none")
    rg = render_gaussians(g, cams)
    for i in range(len(cams)):
        m_hit, g_hit = rm.alpha[i] > 0.5, rg.alpha[i] > 0.5
        assert np.all(g_hit[m_hit])  # the splats cover the whole mesh silhouette ...
        assert np.all(m_hit[g_hit] | ~binary_erosion(~m_hit, iterations=SILHOUETTE_GROWTH_PX)[g_hit])  # ... and hug it
        ys, xs = np.mgrid[0:40, 0:48] + 0.5
        cm = np.array([xs[m_hit].mean(), ys[m_hit].mean()])
        cg = np.array([(xs * rg.alpha[i]).sum(), (ys * rg.alpha[i]).sum()]) / rg.alpha[i].sum()
        assert np.abs(cm - cg).max() < CENTROID_TOL_PX
        # depth where the splats are opaque and the sphere faces the camera
        facing = -rm.normal[i] @ cams.w2c[i, 2, :3]
        for cos_min, tol in ((0.95, DEPTH_RTOL_HEAD_ON), (0.5, DEPTH_RTOL_60DEG)):
            sel = m_hit & (rg.alpha[i] > 0.99) & (facing > cos_min)
            assert sel.sum() > 80
            for depth in (rg.depth[i], rg.extras["median_depth"][i]):
                assert np.max(np.abs(depth[sel] - rm.depth[i][sel]) / rm.depth[i][sel]) < tol
        # normals agree too: the splats' shortest axes are sphere normals at points 1-2 spacings (4.3° each)
        # away from the pixel's surface point, so within ~9° (cos > 0.98)
        cos = np.einsum("ni,ni->n", rg.normal[i][sel] / np.linalg.norm(rg.normal[i][sel], axis=1, keepdims=True),
                        rm.normal[i][sel])
        assert cos.min() > 0.98
