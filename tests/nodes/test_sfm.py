"""sfm.colmap on a capture splatbridge did not render (VTK, tests/support/captures.py): registered share, and
after a Sim(3) alignment (Umeyama, tests/support/captures.py) to the true cameras rotation error <= 1 degree and position
error <= 1 % of the scene size; normalisation (up, centre, known scale); the too-few-registered error."""

import math

import numpy as np
import pytest
from support import captures

from splatbridge import InputError, NodeError
from splatbridge.artifacts import RenderSet
from splatbridge.nodes.images.load import load
from splatbridge.nodes.sfm.colmap import colmap, points

pytestmark = pytest.mark.slow  # ~45 s on 2 cores: render 20 views, SIFT, matching, mapping

SIZE = dict(n_views=20, width=256, height=192)
RADIUS_MM = 190.0  # captures.make_capture default orbit radius (jittered ±5 % per view)


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    cap = captures.session_capture(tmp_path_factory, **SIZE)
    # the NeRF layout: masked photos (object over black) that keep the uncut photo for matching
    photos = load(path=str(cap.root / "nerf"), background=[0.0, 0.0, 0.0])
    assert photos.mask is not None and "unmasked_rgb" in photos.extras
    return cap, colmap(photos, camera_distance=RADIUS_MM, max_features=3000)


def test_sfm_matches_true_cameras(solved):
    cap, out = solved
    info = out.info
    assert info["registered"] >= 0.8 * info["total"] and info["total"] == len(cap.names)
    assert 0 < info["mean_reprojection_error_px"] < 1.0
    err = captures.camera_errors(cap, out.cameras.c2w, out.cameras.names)
    idx, s, R, est_c2w = err.idx, err.s, err.R, out.cameras.c2w
    assert err.rot_deg.max() <= 1.0, err.rot_deg
    assert err.pos_rel.max() <= 0.01, (err.pos.max(), cap.scene_size)
    # normalisation: up is the true +z (a rotation about z only), scale from camera_distance
    assert math.degrees(math.acos(min(1.0, R[2, 2]))) < 2.0
    assert abs(s - 1.0) < 0.02  # the true rig's mean distance is RADIUS_MM within its ±5 % jitter's mean
    centre = np.linalg.norm(est_c2w[:, :3, 3], axis=1).mean()
    assert abs(centre - RADIUS_MM) < 1e-6
    # intrinsics: the one shared focal length, undistorted (SIMPLE_RADIAL estimated k1 ~ 0)
    assert abs(out.cameras.fx[0] - cap.fx) < 0.02 * cap.fx
    # the masks went through the same undistortion: they still cover the true object's pixels
    truth = np.load(cap.root / "truth.npz")["mask"]
    assert out.mask.shape == out.rgb.shape[:3]
    for j, i in enumerate(idx[:3]):
        m = out.mask[j] > 0.5
        assert abs(m.sum() / truth[i].sum() - 1) < 0.05


def test_sfm_points_lie_on_the_scene(solved, tmp_path):
    """Sparse points, mapped into the true frame, lie on the part or the mat (z ~ 0); they and the info
    survive the RenderSet's save / load (the cache's path)."""
    import trimesh

    cap, out = solved
    out.save(tmp_path)
    back = RenderSet.load(tmp_path)
    assert back.info["registered"] == out.info["registered"]
    np.testing.assert_array_equal(back.extras["sfm_points"], out.extras["sfm_points"])
    sp = points(back)
    assert len(sp) > 200 and sp.colors is not None and sp.colors.shape == (len(sp), 3)
    p = captures.camera_errors(cap, out.cameras.c2w, out.cameras.names).to_true(sp.points)
    mesh = trimesh.load(cap.mesh_path)
    d_part = np.abs(trimesh.proximity.signed_distance(mesh, p))
    d = np.minimum(d_part, np.abs(p[:, 2] - captures.MAT_Z))
    assert np.median(d) < 0.5 and np.mean(d < 2.0) > 0.9, (np.median(d), np.mean(d < 2.0))


def test_sfm_too_few_registered_lists_images():
    rng = np.random.default_rng(0)
    flat = np.full((4, 64, 64, 3), 0.5, np.float32) + rng.normal(0, 1e-3, (4, 64, 64, 1)).astype(np.float32)
    with pytest.raises(NodeError, match=r"only 0 of 4 images registered.*r_000.png.*r_003.png"):
        colmap(RenderSet(flat, np.ones((4, 64, 64))))
    with pytest.raises(InputError, match="at least 3"):
        colmap(RenderSet(flat[:2], np.ones((2, 64, 64))))


def test_sfm_repeats(solved):
    """A second sfm.colmap on the same photos (one more SfM, ~5 s CPU) gives the same cameras: both runs register
    >= 80 % of the views, and the views both register agree after a Sim(3) of the centres within 0.1 % of the
    radius and 0.05 degrees. Not bit for bit, not always the same order: pycolmap's multi-threaded matching
    (measured: differences of 2.4e-7 when the order matches)."""
    cap, out = solved
    photos = load(path=str(cap.root / "nerf"), background=[0.0, 0.0, 0.0])
    again = colmap(photos, camera_distance=RADIUS_MM, max_features=3000)
    assert again.info["registered"] >= 0.8 * len(cap.names)
    first = dict(zip(out.cameras.names, out.cameras.c2w))
    second = dict(zip(again.cameras.names, again.cameras.c2w))
    common = [n for n in first if n in second]
    assert len(common) >= 0.8 * len(cap.names)
    A, B = np.stack([first[n] for n in common]), np.stack([second[n] for n in common])
    s, R, t = captures.umeyama(B[:, :3, 3], A[:, :3, 3])
    pos = np.linalg.norm((s * (R @ B[:, :3, 3].T)).T + t - A[:, :3, 3], axis=1)
    assert pos.max() < 1e-3 * RADIUS_MM, pos.max()
    cos = [(np.trace(A[i, :3, :3].T @ R @ B[i, :3, :3]) - 1) / 2 for i in range(len(common))]
    assert np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max() < 0.05
    assert abs(again.cameras.fx[0] / out.cameras.fx[0] - 1) < 1e-4


def test_sfm_support_plane_is_the_mat(solved):
    """floor='sfm' of images.crop_to_hull: the densest height band of the sparse points is the mat; mapped into
    the true frame it lies at the mat's height (captures.MAT_Z) within 0.5 mm, and crop_to_hull floors there."""
    import trimesh

    from splatbridge.artifacts import Mesh
    from splatbridge.nodes.images.hull import crop_to_hull, support_plane

    cap, out = solved
    err = captures.camera_errors(cap, out.cameras.c2w, out.cameras.names)
    h = support_plane(out.extras["sfm_points"])
    assert abs(err.to_true(np.array([[0.0, 0.0, h]]))[0, 2] - captures.MAT_Z) < 0.5
    part = trimesh.load(cap.mesh_path)
    V = (err.R.T @ (part.vertices - err.t).T).T / err.s  # the model in the SfM frame, 3 mm lower
    V[:, 2] -= 3.0 / err.s
    mesh = Mesh(V, np.asarray(part.faces), units="mm")
    a, b = crop_to_hull(mesh, out, floor="sfm"), crop_to_hull(mesh, out, floor=h)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    assert a.vertices[:, 2].min() == pytest.approx(h)
    no_points = RenderSet(out.rgb, out.alpha, cameras=out.cameras, mask=out.mask)
    with pytest.raises(InputError, match="sfm_points"):
        crop_to_hull(mesh, no_points, floor="sfm")
    np.testing.assert_array_equal(crop_to_hull(mesh, no_points, floor="auto").vertices,
                                  crop_to_hull(mesh, no_points).vertices)  # auto: no SfM points, no floor
