"""render.mesh with textures (issue 23): perspective-correct UVs and bilinear lookup against an analytic
ray-plane reference, trilinear mip at the pixel footprint, lit = albedo × Lambert, unlit option."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from splatbridge import InputError
from splatbridge.artifacts import Cameras
from splatbridge.nodes.cameras.orbit import look_at
from splatbridge.nodes.mesh.texture import bilinear, mip_pyramid
from splatbridge.nodes.render.mesh_render import render_mesh

_spec = importlib.util.spec_from_file_location("texkit", Path(__file__).parent / "texkit.py")
texkit = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(texkit)

SIZE = 10.0
FLOAT32_ATOL = 2e-4  # float32 hit barycentrics × texel gradients (≤ 255/texel · 1e-6)


def _oblique_camera(W=64, H=48, f=40.0):
    """Looking down at the plane z = 0 at ~55° from the normal: depth varies 2× across the image."""
    eye = np.array([5.0, -6.0, 7.5])
    return Cameras(look_at(eye, np.array([5.0, 5.0, 0.0]), (0, 0, 1))[None], f, f, W / 2, H / 2, W, H), eye


def _plane_hits(cams, eye):
    """(H, W, 3) analytic world hits of the pixel-centre rays with z = 0, (H, W) ray scale to the hit."""
    H, W = cams.height, cams.width
    v, u = np.mgrid[0:H, 0:W] + 0.5
    dc = np.stack([(u - cams.cx[0]) / cams.fx[0], (v - cams.cy[0]) / cams.fy[0], np.ones_like(u)], -1)
    d = dc @ cams.w2c[0, :3, :3]
    t = -eye[2] / d[..., 2]
    return eye + t[..., None] * d


def test_textured_plane_is_perspective_correct_and_bilinear():
    """A 12×9 texture (footprint < 1 texel everywhere: level 0) on a two-triangle plane: every pixel equals
    the bilinear texel lookup at the analytic hit's uv; affine screen-space UVs would be far off."""
    rng = np.random.default_rng(0)
    tex = np.dstack([rng.integers(0, 256, (9, 12, 3), dtype=np.uint8), np.full((9, 12), 255, np.uint8)])
    m = texkit.textured_plane(tex, n=1, size=SIZE, factor=(1.0, 0.5, 1.0))
    cams, eye = _oblique_camera()
    rs = render_mesh(m, cams, light="none")
    hit = _plane_hits(cams, eye)
    inside = (hit[..., 0] > 0.05) & (hit[..., 0] < SIZE - 0.05) & (hit[..., 1] > 0.05) & (hit[..., 1] < SIZE - 0.05)
    assert inside.sum() > 500 and (rs.alpha[0][inside] == 1).all()
    want = bilinear(mip_pyramid(tex)[0], hit[inside][:, :2] / SIZE)[:, :3] * np.array([1.0, 0.5, 1.0])
    assert np.abs(rs.rgb[0][inside] - want).max() < FLOAT32_ATOL
    # the same pixels with UVs interpolated affinely in screen space (no perspective division)
    P = cams.w2c[0]
    corners = np.array([[0, 0, 0], [SIZE, 0, 0], [SIZE, SIZE, 0]], float)
    cc = corners @ P[:3, :3].T + P[:3, 3]
    px = np.stack([cams.fx[0] * cc[:, 0] / cc[:, 2] + cams.cx[0], cams.fy[0] * cc[:, 1] / cc[:, 2] + cams.cy[0]], 1)
    yy, xx = np.nonzero(inside)
    T = np.column_stack([px[1] - px[0], px[2] - px[0]])
    ab = np.linalg.solve(T, np.stack([xx + 0.5 - px[0, 0], yy + 0.5 - px[0, 1]]))
    affine_uv = np.column_stack([ab[0] + ab[1], ab[1]])  # uv of the corners: (0,0), (1,0), (1,1)
    affine = bilinear(mip_pyramid(tex)[0], affine_uv)[:, :3] * np.array([1.0, 0.5, 1.0])
    lower = hit[inside][:, 0] > hit[inside][:, 1]  # pixels of the triangle (0,0)-(1,0)-(1,1)
    assert np.abs(affine[lower] - want[lower]).max() > 50 * FLOAT32_ATOL


def test_fine_texture_is_prefiltered_by_pixel_footprint_and_lighting_multiplies_albedo():
    tex = texkit.checker_texture(512, 512, 128)  # 4 texels per cell, cells ≪ a pixel at this distance
    m = texkit.textured_plane(tex, n=2, size=SIZE)
    cams, eye = _oblique_camera(W=40, H=30, f=25.0)
    unlit = render_mesh(m, cams, light="none")
    hit = unlit.alpha[0] == 1
    assert np.abs(unlit.rgb[0][hit] - 0.5).max() < 0.15  # mip average, not 0 / 1 aliasing
    lit = render_mesh(m, cams, light="fixed", light_dir=(0.0, 0.0, 1.0), ambient=0.3)
    assert np.allclose(lit.rgb[0][hit], unlit.rgb[0][hit] * 1.0, atol=1e-5)  # normal ∥ light: factor 1
    lit2 = render_mesh(m, cams, light="fixed", light_dir=(1.0, 0.0, 0.0), ambient=0.3)
    assert np.allclose(lit2.rgb[0][hit], unlit.rgb[0][hit] * 0.3, atol=1e-5)  # grazing light: ambient only


def test_color_source_texture_requires_a_texture():
    V, F, _ = texkit.grid_plane(1, SIZE)
    from splatbridge.artifacts import Mesh

    cams, _ = _oblique_camera(8, 6, 5.0)
    with pytest.raises(InputError, match="no base-colour texture"):
        render_mesh(Mesh(V, F), cams, color_source="texture")
