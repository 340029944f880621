"""render.mesh against analytic truth: pinhole pixels, plane and sphere depth, normals, part ids, shading, AA."""

import numpy as np
import pytest
import trimesh

from splatbridge import InputError
from splatbridge.artifacts import Cameras, Mesh, RenderSet
from splatbridge.nodes.cameras.orbit import look_at, orbit_cameras
from splatbridge.nodes.render.mesh_render import MeshRaycaster, render_mesh

DEPTH_RTOL = 1e-4      # the bound vs analytic depth; float32 ray casting itself is ~1e-6
FLOAT32_RTOL = 1e-5    # against the exact (float64) intersection with the very triangle that was hit
SHADE_ATOL = 1e-5      # float32 colour arithmetic


def _cams(eye, target, W=48, H=40, f=50.0, up=(0, 0, 1)):
    return Cameras(look_at(eye, target, up)[None], f, f, W / 2, H / 2, W, H)


def _rays(cams: Cameras, i=0):
    """World eye (3,) and (H, W, 3) ray directions with camera z = 1 through the pixel centres."""
    H, W = cams.height, cams.width
    v, u = np.mgrid[0:H, 0:W] + 0.5
    dc = np.stack([(u - cams.cx[i]) / cams.fx[i], (v - cams.cy[i]) / cams.fy[i], np.ones_like(u)], -1)
    r = cams.w2c[i, :3, :3]
    return -r.T @ cams.w2c[i, :3, 3], dc @ r  # rows: Rᵀ dc


def _quad(x0, x1, y0, y1, z=0.0, flip=False):
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    return v, (f[:, ::-1] if flip else f)


def test_world_point_lands_on_predicted_pixel():
    """Camera at (0, -5, 0) looking at the origin (z up): OpenCV x = world x, y = -world z, z = world y.

    A point built to sit on pixel centre (40.5, 10.5) is covered by a tiny square; only that pixel sees it,
    at depth 5, and the ray cast from the eye through the point hits it at t = 1.
    """
    W, H, f = 64, 48, 60.0
    cams = _cams([0, -5, 0], [0, 0, 0], W, H, f)
    xc, yc = (40.5 - 32) / f * 5, (10.5 - 24) / f * 5
    P = np.array([xc, 0.0, -yc])  # world = (x_cam, z_cam - 5, -y_cam)
    pc = cams.w2c[0] @ [*P, 1]
    assert (f * pc[0] / pc[2] + 32, f * pc[1] / pc[2] + 24) == pytest.approx((40.5, 10.5), abs=1e-12)
    h = 0.3 * 5 / f  # 0.3 pixel at depth 5
    v = np.array([[P[0] - h, 0, P[2] - h], [P[0] + h, 0, P[2] - h], [P[0] + h, 0, P[2] + h], [P[0] - h, 0, P[2] + h]])
    mesh = Mesh(v, [[0, 1, 2], [0, 2, 3]])
    r = render_mesh(mesh, cams)
    assert r.alpha.sum() == 1.0 and r.alpha[0, 10, 40] == 1.0
    assert r.depth[0, 10, 40] == pytest.approx(5.0, rel=FLOAT32_RTOL)
    assert r.extras["face_id"][0, 10, 40] in (0, 1) and r.part_id[0, 10, 40] == 0
    np.testing.assert_allclose(r.normal[0, 10, 40], [0, -1, 0], atol=1e-6)  # faces the camera
    t, face, _ = MeshRaycaster(v, mesh.faces).cast([[0, -5, 0]], [P - [0, -5, 0]])
    assert t[0] == pytest.approx(1.0, rel=1e-6) and face[0] in (0, 1)


@pytest.mark.parametrize("flip", [False, True])
def test_plane_depth_mask_and_normal(flip):
    v, f = _quad(-1.5, 2.0, -1.0, 1.2, flip=flip)
    cams = _cams([1.0, -3.0, 4.0], [0.5, 0.3, 0.0])
    r = render_mesh(Mesh(v, f), cams, light="none")
    eye, d = _rays(cams)
    t = -eye[2] / d[..., 2]  # plane z = 0; d has camera z = 1 so t is the camera depth
    p = eye + t[..., None] * d
    inside = (p[..., 0] > -1.5) & (p[..., 0] < 2.0) & (p[..., 1] > -1.0) & (p[..., 1] < 1.2) & (t > 0)
    # a band of 1e-4 around the border may go either way in float32
    band = (np.abs(p[..., 0] + 1.5) < 1e-4) | (np.abs(p[..., 0] - 2) < 1e-4) | (np.abs(p[..., 1] + 1) < 1e-4) | (
        np.abs(p[..., 1] - 1.2) < 1e-4)
    hit = r.alpha[0] > 0
    assert inside.sum() > 300 and (~inside).sum() > 100  # the border is in view
    assert np.array_equal(hit[~band], inside[~band])
    rel = np.abs(r.depth[0][hit] - t[hit]) / t[hit]
    assert rel.max() < DEPTH_RTOL and rel.max() < FLOAT32_RTOL
    np.testing.assert_allclose(r.normal[0][hit], np.broadcast_to([0, 0, 1.0], (hit.sum(), 3)), atol=1e-6)
    assert np.all(r.depth[0][~hit] == 0) and np.all(r.part_id[0][~hit] == -1)
    assert np.all(r.extras["face_id"][0][~hit] == -1)


def _sphere(subdiv=6, centre=(0.2, -0.1, 0.3), radius=1.0, normals=True):
    s = trimesh.creation.icosphere(subdivisions=subdiv, radius=radius)
    v = s.vertices + centre
    return Mesh(v, s.faces, vertex_normals=(s.vertices / radius) if normals else None), np.array(centre), radius


def _sphere_depth(eye, d, c, r):
    """Analytic first hit of rays eye + t d on the sphere |x - c| = r (nan where missed)."""
    oc = eye - c
    a = np.einsum("...i,...i", d, d)
    b = np.einsum("...i,i", d, oc)
    disc = b * b - a * (oc @ oc - r * r)
    return np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / a, np.nan)


@pytest.fixture(scope="module")
def sphere_render():
    mesh, c, rad = _sphere()
    cams = orbit_cameras(c, rad, n_views=2, width=64, height=64, fov_deg=40.0)
    return mesh, c, rad, cams, render_mesh(mesh, cams, light="none")


def test_sphere_depth_matches_analytic(sphere_render):
    mesh, c, rad, cams, r = sphere_render
    tm = mesh.to_trimesh()
    # the triangles lie between the circumscribed sphere (radius) and the inscribed one (min plane distance)
    r_in = np.min(np.abs(np.einsum("fi,fi->f", tm.face_normals, tm.triangles[:, 0] - c)))
    for i in range(len(cams)):
        eye, d = _rays(cams, i)
        t_out, t_in = _sphere_depth(eye, d, c, rad), _sphere_depth(eye, d, c, r_in)
        hit = r.alpha[i] > 0
        assert np.array_equal(hit & np.isnan(t_out), np.zeros_like(hit))  # nothing outside the sphere
        assert np.all(hit[~np.isnan(t_in)])                              # everything inside it is hit
        # away from grazing rays (|cos| > 0.3) the depth is the analytic sphere depth
        p = eye + t_out[..., None] * d
        n = (p - c) / rad
        cosi = np.abs(np.einsum("hwi,hwi->hw", n, d)) / np.linalg.norm(d, axis=-1)
        sel = hit & ~np.isnan(t_out) & (cosi > 0.3)
        rel = np.abs(r.depth[i][sel] - t_out[sel]) / t_out[sel]
        assert sel.sum() > 1000 and rel.max() < DEPTH_RTOL
        # and exactly (float64) the depth of the triangle it reports, everywhere
        fid = r.extras["face_id"][i][hit]
        a = tm.triangles[fid, 0]
        nf = tm.face_normals[fid]
        t_face = np.einsum("ni,ni->n", nf, a - eye) / np.einsum("ni,ni->n", nf, d[hit])
        assert np.max(np.abs(r.depth[i][hit] - t_face) / t_face) < FLOAT32_RTOL


def test_sphere_normals_match_analytic(sphere_render):
    mesh, c, rad, cams, r = sphere_render
    eye, d = _rays(cams, 0)
    hit = r.alpha[0] > 0
    p = eye + r.depth[0][..., None].astype(np.float64) * d
    n_true = (p - c) / np.linalg.norm(p - c, axis=-1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip(np.einsum("hwi,hwi->hw", r.normal[0], n_true), -1, 1)))[hit]
    # interpolated analytic vertex normals: far closer than one facet (this also pins the barycentric order)
    assert ang.max() < 0.05
    # face normals (no vertex normals): exactly the hit face's normal, within one facet of the truth
    mesh_fn = Mesh(mesh.vertices, mesh.faces)
    r2 = render_mesh(mesh_fn, cams.subset([0]), light="none")
    fid = r2.extras["face_id"][0][hit]
    fn = mesh_fn.to_trimesh().face_normals[fid]
    np.testing.assert_allclose(r2.normal[0][hit], fn, atol=1e-5)
    facet = np.degrees(np.max(np.arccos(np.clip(np.einsum("fi,fi->f", mesh_fn.to_trimesh().face_normals,
                                                          (mesh_fn.to_trimesh().triangles_center - c) / rad), -1, 1))))
    ang2 = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", r2.normal[0][hit], n_true[hit]), -1, 1)))
    assert ang.mean() < ang2.mean() and ang2.max() < 2 * facet + 0.05


def test_normals_face_the_camera_from_inside():
    mesh, c, rad = _sphere(subdiv=3, normals=False)
    cams = Cameras(look_at(c, c + [1.0, 0, 0], [0, 0, 1])[None], 30.0, 30.0, 16, 16, 32, 32)
    r = render_mesh(mesh, cams)
    eye, d = _rays(cams)
    assert np.all(r.alpha == 1)
    assert np.all(np.einsum("hwi,hwi->hw", r.normal[0], d) < 0)  # pointing back at the camera (inward)


def _two_boxes():
    a = trimesh.creation.box(extents=[1, 1, 1])
    a.apply_translation([-0.8, 0, 0])
    b = trimesh.creation.box(extents=[1, 1, 1.6])
    b.apply_translation([0.8, 0.3, 0])
    v = np.concatenate([a.vertices, b.vertices])
    f = np.concatenate([a.faces, b.faces + len(a.vertices)])
    part = np.r_[np.zeros(len(a.faces)), np.ones(len(b.faces))]
    boxes = [(a.bounds[0], a.bounds[1]), (b.bounds[0], b.bounds[1])]
    mesh = Mesh(v, f, face_part=part, part_names=["left", "right"], part_colors=[[0.9, 0.1, 0.2], [0.1, 0.8, 0.3]])
    return mesh, boxes


def _slab(eye, d, lo, hi):
    """Ray/box entry t (inf where missed) and the distance of the entry point to the box's edges."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - eye) / d, (hi - eye) / d
    tn, tf = np.minimum(t0, t1).max(-1), np.maximum(t0, t1).min(-1)
    hit = (tn <= tf) & (tf > 0)
    return np.where(hit, tn, np.inf)


def test_part_ids_and_part_colours():
    mesh, boxes = _two_boxes()
    cams = _cams([0.5, -4.0, 2.0], [0, 0, 0], W=64, H=48, f=55.0)
    r = render_mesh(mesh, cams, light="none", background=(0.0, 0.0, 1.0))
    eye, d = _rays(cams)
    t = np.stack([_slab(eye, d, lo, hi) for lo, hi in boxes])
    # rays within 1e-3 (scene units) of passing a box edge may flip: perturb the box and drop disagreements
    t_big = np.stack([_slab(eye, d, lo - 1e-3, hi + 1e-3) for lo, hi in boxes])
    t_small = np.stack([_slab(eye, d, lo + 1e-3, hi - 1e-3) for lo, hi in boxes])
    expect = np.where(np.isinf(t.min(0)), -1, np.argmin(t, 0))
    robust = (np.where(np.isinf(t_big.min(0)), -1, np.argmin(t_big, 0)) == expect) & (
        np.where(np.isinf(t_small.min(0)), -1, np.argmin(t_small, 0)) == expect)
    assert robust.mean() > 0.9 and {-1, 0, 1} <= set(np.unique(expect[robust]))
    assert np.array_equal(r.part_id[0][robust], expect[robust])
    np.testing.assert_allclose(r.depth[0][robust & (expect >= 0)], t.min(0)[robust & (expect >= 0)], rtol=FLOAT32_RTOL)
    # flat colours: exactly the part colours, the background where nothing is hit
    for pid, col in ((0, [0.9, 0.1, 0.2]), (1, [0.1, 0.8, 0.3]), (-1, [0, 0, 1])):
        sel = r.part_id[0] == pid
        np.testing.assert_allclose(r.rgb[0][sel], np.broadcast_to(col, (sel.sum(), 3)), atol=1e-6)
    # face ids belong to the right part; the hit point lies inside the reported triangle
    hit = r.part_id[0] >= 0
    fid = r.extras["face_id"][0][hit]
    assert np.array_equal(mesh.face_part[fid], r.part_id[0][hit])
    tri = mesh.vertices[mesh.faces[fid]]
    p = eye + r.depth[0][hit][:, None].astype(np.float64) * d[hit]
    bary = trimesh.triangles.points_to_barycentric(tri, p)
    assert bary.min() > -1e-4
    assert r.part_names == ["left", "right"] and r.cameras is cams


def test_lambert_headlight_and_fixed():
    v, f = _quad(-3, 3, -3, 3)
    cams = _cams([0.5, -2.0, 2.5], [0, 0, 0])
    eye, d = _rays(cams)
    cos_view = -d[..., 2] / np.linalg.norm(d, axis=-1)  # n = +z faces the camera above: n·(-d̂)
    grey = 0.7
    r = render_mesh(Mesh(v, f), cams, light="headlight", ambient=0.25)
    hit = r.alpha[0] > 0
    assert hit.all()
    np.testing.assert_allclose(r.rgb[0][..., 0], grey * (0.25 + 0.75 * cos_view), atol=SHADE_ATOL)
    L = np.array([0.3, -0.2, 0.8])
    r = render_mesh(Mesh(v, f), cams, light="fixed", light_dir=tuple(L), ambient=0.1)
    np.testing.assert_allclose(r.rgb[0], grey * (0.1 + 0.9 * L[2] / np.linalg.norm(L)), atol=SHADE_ATOL)
    r = render_mesh(Mesh(v, f), cams, light="fixed", light_dir=(0, 0, -1.0), ambient=0.1)  # light from below
    np.testing.assert_allclose(r.rgb[0], grey * 0.1, atol=SHADE_ATOL)


def test_vertex_colours_interpolate_linearly():
    """A linear colour field over one big triangle is reproduced exactly by barycentric interpolation."""
    v = np.array([[-4.0, -4, 0], [4, -4, 0], [0, 4, 0]])
    col = np.array([[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 255]], np.uint8)
    cams = _cams([0.3, -0.2, 3.0], [0, 0, 0], W=32, H=32, f=40, up=(0, 1, 0))
    r = render_mesh(Mesh(v, [[0, 1, 2]], vertex_colors=col), cams, light="none")
    eye, d = _rays(cams)
    p = eye + (-eye[2] / d[..., 2])[..., None] * d
    hit = r.alpha[0] > 0
    bary = trimesh.triangles.points_to_barycentric(np.repeat(v[None], hit.sum(), 0), p[hit])
    np.testing.assert_allclose(r.rgb[0][hit], bary, atol=1e-5)


def test_supersampling_coverage():
    """A plane edge on image column u = 20.3: with 4x4 samples column 20 is 1/4 covered."""
    W = H = 32
    f, z = 40.0, 2.0
    cams = _cams([0, 0, z], [0, 0, 0], W, H, f, up=(0, 1, 0))  # looking down -z; image x = world x
    x_edge = (20.3 - 16) / f * z
    v, faces = _quad(-5, x_edge, -5, 5)
    mesh = Mesh(v, faces, part_colors=[[1.0, 1.0, 1.0]])
    r = render_mesh(mesh, cams, supersample=4, light="none", background=(0.2, 0.4, 0.6))
    a = r.alpha[0]
    assert np.all(a[:, :20] == 1) and np.all(a[:, 20] == 0.25) and np.all(a[:, 21:] == 0)
    edge = 0.25 + 0.75 * np.array([0.2, 0.4, 0.6])
    np.testing.assert_allclose(r.rgb[0][:, 20], np.broadcast_to(edge, (H, 3)), atol=1e-6)
    assert np.all(r.depth[0][:, 20] == 0) and np.all(r.part_id[0][:, 20] == -1)  # centre ray misses
    np.testing.assert_allclose(r.depth[0][:, :20], z, rtol=FLOAT32_RTOL)
    # odd factor: 3x3 samples at 1/6, 1/2, 5/6 -> one of three columns covered
    r3 = render_mesh(mesh, cams, supersample=3, light="none")
    assert np.allclose(r3.alpha[0][:, 20], 1 / 3)


def test_threads_do_not_change_the_result():
    mesh, _, _ = _sphere(subdiv=3)
    for cams in (orbit_cameras([0.2, -0.1, 0.3], 1.0, n_views=5, width=24, height=20),
                 orbit_cameras([0.2, -0.1, 0.3], 1.0, n_views=1, width=24, height=20)):  # row bands
        outs = [render_mesh(mesh, cams, threads=t, supersample=2) for t in (1, 2, 3)]
        for o in outs[1:]:
            for k in ("rgb", "alpha", "depth", "normal", "part_id"):
                assert np.array_equal(getattr(o, k), getattr(outs[0], k)), k
            assert np.array_equal(o.extras["face_id"], outs[0].extras["face_id"])


def test_renderset_layout(tmp_path):
    mesh, _, _ = _sphere(subdiv=2)
    cams = orbit_cameras([0.2, -0.1, 0.3], 1.0, n_views=3, width=20, height=16)
    r = render_mesh(mesh, cams)
    assert r.rgb.shape == (3, 16, 20, 3) and r.rgb.dtype == np.float32 and r.alpha.shape == (3, 16, 20)
    assert r.depth.dtype == np.float32 and r.normal.shape == (3, 16, 20, 3)
    assert r.part_id.dtype == np.int32 and r.extras["face_id"].dtype == np.int32
    assert r.rgb.min() >= 0 and r.rgb.max() <= 1
    r.save(tmp_path)
    back = RenderSet.load(tmp_path)
    assert np.array_equal(back.depth, r.depth) and np.array_equal(back.extras["face_id"], r.extras["face_id"])


def test_bad_input():
    cams = orbit_cameras([0, 0, 0], 1.0, n_views=1, width=8, height=8)
    with pytest.raises(InputError, match="no faces"):
        render_mesh(Mesh(np.zeros((3, 3)), np.zeros((0, 3))), cams)
    v, f = _quad(-1, 1, -1, 1)
    with pytest.raises(InputError, match="vertex_colors"):
        render_mesh(Mesh(v, f), cams, color_source="vertex")
    with pytest.raises(InputError, match="part_colors"):
        render_mesh(Mesh(v, f, part_colors=[[1.0, 0.0]]), cams)
    with pytest.raises(InputError, match="light_dir"):
        render_mesh(Mesh(v, f), cams, light_dir=(0.0, 0.0, 0.0))
