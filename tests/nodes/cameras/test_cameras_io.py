"""Camera files: transforms.json and COLMAP text round trips, independent conversions, bad input."""

import json
import math

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from splatbridge import InputError
from splatbridge.artifacts import Cameras
from splatbridge.artifacts.cameras import read_colmap_text, read_transforms_json, write_colmap_text, write_transforms_json
from splatbridge.artifacts.frames import rotmat_to_quat_wxyz
from splatbridge.nodes.cameras.io import load, save

# a round trip inverts one rigid transform (or converts R -> q -> R) in float64: a few ulp of the largest
# entry; 1e-12 of the scene scale is far above that and far below anything a camera could notice
ROUNDTRIP_ATOL = 1e-12


def _random_cameras(C=7, shared=True, seed=0, frame="z_up"):
    rng = np.random.default_rng(seed)
    rots = Rotation.random(C, random_state=seed).as_matrix()
    # include rotations that stress the quaternion branches: identity, 180° about each axis
    rots[:4] = [np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])][: min(4, C)]
    w2c = np.tile(np.eye(4), (C, 1, 1))
    w2c[:, :3, :3] = rots
    w2c[:, :3, 3] = rng.normal(scale=100.0, size=(C, 3))
    if shared:
        fx, fy, cx, cy = 300.123456789, 301.5, 64.0, 48.25
    else:
        fx, fy = rng.uniform(100, 400, C), rng.uniform(100, 400, C)
        cx, cy = rng.uniform(30, 70, C), rng.uniform(20, 50, C)
    return Cameras(w2c, fx, fy, cx, cy, 128, 96, [f"view_{i:02d}.png" for i in range(C)], frame)


def _assert_same(a: Cameras, b: Cameras):
    scale = max(1.0, np.abs(a.w2c).max())
    np.testing.assert_allclose(b.w2c, a.w2c, rtol=0, atol=ROUNDTRIP_ATOL * scale)
    for k in ("fx", "fy", "cx", "cy"):
        np.testing.assert_array_equal(getattr(b, k), getattr(a, k))  # written with repr: bit exact
    assert (b.width, b.height, b.names, b.frame) == (a.width, a.height, a.names, a.frame)


@pytest.mark.parametrize("shared", [True, False])
def test_transforms_json_round_trip(tmp_path, shared):
    cams = _random_cameras(shared=shared, frame="y_up")
    write_transforms_json(cams, tmp_path / "transforms.json")
    back = read_transforms_json(tmp_path / "transforms.json")
    _assert_same(cams, back)
    # twice round is stable too
    write_transforms_json(back, tmp_path / "t2.json")
    _assert_same(cams, read_transforms_json(tmp_path / "t2.json"))


def test_transforms_json_holds_c2w_opengl(tmp_path):
    """Independent truth: transform_matrix = inv(w2c) with the y and z camera axes negated."""
    cams = _random_cameras()
    write_transforms_json(cams, tmp_path / "transforms.json")
    doc = json.loads((tmp_path / "transforms.json").read_text())
    for i, fr in enumerate(doc["frames"]):
        expect = np.linalg.inv(cams.w2c[i])
        expect[:3, 1:3] *= -1
        np.testing.assert_allclose(np.array(fr["transform_matrix"]), expect, atol=1e-12 * 100)
        assert fr["file_path"] == f"images/{cams.names[i]}"
    assert doc["fl_x"] == cams.fx[0] and doc["w"] == 128 and doc["h"] == 96
    assert math.isclose(doc["camera_angle_x"], 2 * math.atan(64 / cams.fx[0]))
    # an OpenGL camera looks down its -z: the world point 1 unit in front is c2w @ (0, 0, -1)
    c2w = np.array(doc["frames"][0]["transform_matrix"])
    p = c2w @ [0, 0, -1, 1]
    cam_p = cams.w2c[0] @ p
    np.testing.assert_allclose(cam_p[:3], [0, 0, 1], atol=1e-9)


@pytest.mark.parametrize("shared", [True, False])
def test_colmap_round_trip(tmp_path, shared):
    cams = _random_cameras(shared=shared)
    files = write_colmap_text(cams, tmp_path)
    assert files == ["cameras.txt", "images.txt", "points3D.txt"]
    back = read_colmap_text(tmp_path, frame="z_up")
    _assert_same(cams, back)
    n_cam_lines = [ln for ln in (tmp_path / "cameras.txt").read_text().splitlines() if ln and ln[0] != "#"]
    assert len(n_cam_lines) == (1 if shared else len(cams))


def test_colmap_quaternion_is_w2c_scipy(tmp_path):
    """Independent truth: scipy's quaternion of the w2c rotation (xyzw), up to sign."""
    cams = _random_cameras()
    write_colmap_text(cams, tmp_path)
    lines = [ln for ln in (tmp_path / "images.txt").read_text().splitlines() if ln and ln[0] != "#"]
    assert len(lines) == len(cams)  # the empty POINTS2D lines are there but blank
    for i, ln in enumerate(lines):
        tok = ln.split()
        q = np.array([float(t) for t in tok[1:5]])
        ref = Rotation.from_matrix(cams.w2c[i, :3, :3]).as_quat()  # x y z w
        ref = np.array([ref[3], *ref[:3]])
        assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-12
        np.testing.assert_array_equal([float(t) for t in tok[5:8]], cams.w2c[i, :3, 3])
        assert tok[9] == cams.names[i]


def test_quaternion_branches():
    for r in Rotation.random(200, random_state=3).as_matrix():
        q = rotmat_to_quat_wxyz(r)
        assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-15
        np.testing.assert_allclose(Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix(), r, atol=1e-14)


def test_colmap_points_written(tmp_path):
    cams = _random_cameras(C=2)
    pts = np.array([[1.5, -2.0, 3.25], [0.1, 0.2, 0.3]])
    write_colmap_text(cams, tmp_path, points=pts, colors=np.array([[255, 0, 10], [1, 2, 3]]))
    rows = [ln.split() for ln in (tmp_path / "points3D.txt").read_text().splitlines() if ln and ln[0] != "#"]
    np.testing.assert_array_equal([[float(v) for v in r[1:4]] for r in rows], pts)
    assert [r[4:7] for r in rows] == [["255", "0", "10"], ["1", "2", "3"]]


def test_nerf_synthetic_file_without_size(tmp_path):
    """NeRF-synthetic: camera_angle_x only, size from the image, ./train/r_0 means train/r_0.png."""
    (tmp_path / "train").mkdir()
    Image.new("RGBA", (40, 30)).save(tmp_path / "train" / "r_0.png")
    c2w = np.eye(4)
    c2w[:3, 3] = [0, 0, 4.0]  # OpenGL camera at z=4 looking down -z at the origin
    doc = {"camera_angle_x": 0.6911112070083618, "frames": [{"file_path": "./train/r_0", "rotation": 0.0,
                                                             "transform_matrix": c2w.tolist()}]}
    (tmp_path / "transforms_train.json").write_text(json.dumps(doc))
    cams = load(path=str(tmp_path))
    assert (cams.width, cams.height, cams.names) == (40, 30, ["r_0.png"])
    f = 20 / math.tan(0.6911112070083618 / 2)
    assert cams.fx[0] == pytest.approx(f, rel=1e-15) and cams.fy[0] == pytest.approx(f, rel=1e-15)
    assert (cams.cx[0], cams.cy[0]) == (20.0, 15.0)
    np.testing.assert_allclose(cams.w2c[0] @ [0, 0, 0, 1], [0, 0, 4, 1], atol=1e-15)  # origin 4 ahead


def test_nodes_save_and_load(tmp_path):
    cams = _random_cameras(C=3)
    receipt = save(cams, path=str(tmp_path / "out"))
    assert receipt["n_cameras"] == 3 and "sparse/0/images.txt" in receipt.provenance["files"]
    _assert_same(cams, load(path=str(tmp_path / "out")))  # auto: transforms.json wins
    _assert_same(cams, load(path=str(tmp_path / "out"), format="colmap"))
    _assert_same(cams, load(path=str(tmp_path / "out" / "sparse" / "0" / "images.txt")))
    # the artifact's own save/load goes through the same writers
    cams.save(tmp_path)
    _assert_same(cams, Cameras.load(tmp_path))


# ---------------------------------------------------------------------------------------------- bad files


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


def _good_doc():
    return {"fl_x": 100.0, "fl_y": 100.0, "cx": 32.0, "cy": 32.0, "w": 64, "h": 64,
            "frames": [{"file_path": "images/a.png", "transform_matrix": np.eye(4).tolist()}]}


@pytest.mark.parametrize("mutate, expect", [
    (lambda d: d.pop("frames"), "'frames'"),
    (lambda d: d.update(frames=[]), "'frames'"),
    (lambda d: d["frames"][0].pop("transform_matrix"), "frames[0].transform_matrix"),
    (lambda d: d["frames"][0].update(transform_matrix=[[1, 0, 0], [0, 1, 0]]), "transform_matrix must be a 4x4"),
    (lambda d: d["frames"][0].update(transform_matrix=[[1, 0, 0, "x"]] * 4), "frames[0].transform_matrix"),
    (lambda d: d["frames"][0].update(transform_matrix=np.diag([2.0, 2, 2, 1]).tolist()), "not orthonormal"),
    (lambda d: d["frames"][0].update(transform_matrix=np.diag([1.0, 1, -1, 1]).tolist()), "det"),
    (lambda d: d["frames"][0]["transform_matrix"][0].__setitem__(3, float("nan")), "NaN"),
    (lambda d: d["frames"][0].pop("file_path"), "frames[0].file_path"),
    (lambda d: [d.pop("fl_x"), d.pop("fl_y")], "'fl_x' or 'camera_angle_x'"),
    (lambda d: [d.pop("fl_x"), d.pop("fl_y"), d.update(camera_angle_x=0.8, camera_angle_y=5.0)], "camera_angle_y"),
    (lambda d: d.update(w=-3), "'w'/'h' must be positive integers"),
    (lambda d: d.update(k1=0.1), "distortion 'k1'"),
    (lambda d: d.update(camera_model="OPENCV_FISHEYE"), "camera_model"),
    (lambda d: d.update(fl_x="big"), "fl_x"),
    (lambda d: d.update(frame="x_up"), "'frame'"),
])
def test_bad_transforms_json(tmp_path, mutate, expect):
    d = _good_doc()
    mutate(d)
    p = _write(tmp_path, "transforms.json", json.dumps(d))
    with pytest.raises(InputError) as e:
        read_transforms_json(p)
    assert str(p) in str(e.value) and expect in str(e.value)


@pytest.mark.parametrize("text", [b"", b"\x89PNG\r\n\x1a\n\x00\x00garbage", b'{"frames": [{"file_pa', b"[1, 2, 3]"])
def test_garbage_or_truncated_transforms_json(tmp_path, text):
    p = _write(tmp_path, "transforms.json", text)
    with pytest.raises(InputError, match="transforms.json"):
        read_transforms_json(p)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_transforms_json(tmp_path / "nope.json")
    with pytest.raises(InputError, match="cameras.txt: file not found"):
        read_colmap_text(tmp_path)
    with pytest.raises(InputError, match="no such file"):
        load(path=str(tmp_path / "missing"))
    with pytest.raises(InputError, match="found no transforms.json"):
        load(path=str(tmp_path))


GOOD_CAMS = "# c\n1 PINHOLE 64 48 100.0 100.0 32.0 24.0\n"
GOOD_IMGS = "# i\n1 1.0 0.0 0.0 0.0 0.0 0.0 5.0 1 a.png\n\n"


@pytest.mark.parametrize("cams_txt, imgs_txt, where, expect", [
    ("1 PINHOLE 64 48 100.0 100.0 32.0\n", GOOD_IMGS, "cameras.txt", "needs 4 PARAMS"),
    ("1 OPENCV_FISHEYE 64 48 1 1 1 1 0 0 0 0\n", GOOD_IMGS, "cameras.txt", "MODEL 'OPENCV_FISHEYE'"),
    ("1 OPENCV 64 48 100 100 32 24 0.1 0 0 0\n", GOOD_IMGS, "cameras.txt", "nonzero distortion"),
    ("1 PINHOLE 64 48 100.0 abc 32.0 24.0\n", GOOD_IMGS, "cameras.txt", "line 1 PARAMS: expected numbers"),
    ("1 PINHOLE 64 x 100.0 100.0 32.0 24.0\n", GOOD_IMGS, "cameras.txt", "WIDTH and HEIGHT must be integers"),
    ("# only a comment\n", GOOD_IMGS, "cameras.txt", "no cameras"),
    (GOOD_CAMS, "1 1.0 0.0 0.0 0.0 0.0 0.0 1 a.png\n\n", "images.txt", "line 1: expected 'IMAGE_ID"),
    (GOOD_CAMS, "1 2.0 0.0 0.0 0.0 0.0 0.0 5.0 1 a.png\n\n", "images.txt", "unit length"),
    (GOOD_CAMS, "1 1.0 0.0 0.0 0.0 nan 0.0 5.0 1 a.png\n\n", "images.txt", "NaN"),
    (GOOD_CAMS, "1 1.0 0.0 0.0 0.0 0.0 0.0 5.0 7 a.png\n\n", "images.txt", "CAMERA_ID 7"),
    (GOOD_CAMS, "# nothing\n", "images.txt", "no images"),
    (GOOD_CAMS, b"\xff\xfe\x00binary", "images.txt", "not a text file"),
])
def test_bad_colmap(tmp_path, cams_txt, imgs_txt, where, expect):
    _write(tmp_path, "cameras.txt", cams_txt)
    _write(tmp_path, "images.txt", imgs_txt)
    with pytest.raises(InputError) as e:
        read_colmap_text(tmp_path)
    assert str(tmp_path / where) in str(e.value) and expect in str(e.value)


def test_colmap_reads_points2d_lines_and_simple_pinhole(tmp_path):
    """Files from COLMAP itself carry POINTS2D lines; SIMPLE_PINHOLE has one focal length."""
    _write(tmp_path, "cameras.txt", "1 SIMPLE_PINHOLE 64 48 90.5 32 24\n")
    _write(tmp_path, "images.txt", "1 1 0 0 0 0 0 5 1 a.png\n10.0 12.0 -1 3.0 4.0 5\n"
                                   "2 0 1 0 0 1 2 3 1 b.png\n1.0 1.0 -1\n")
    cams = read_colmap_text(tmp_path)
    assert cams.names == ["a.png", "b.png"] and cams.fx[0] == cams.fy[0] == 90.5
    np.testing.assert_array_equal(cams.w2c[1], [[1, 0, 0, 1], [0, -1, 0, 2], [0, 0, -1, 3], [0, 0, 0, 1]])


def test_errors_listed_together(tmp_path):
    d = _good_doc()
    d["frames"].append({"file_path": "b.png", "transform_matrix": "nope"})
    d["frames"].append({"transform_matrix": np.eye(4).tolist()})
    p = _write(tmp_path, "transforms.json", json.dumps(d))
    with pytest.raises(InputError) as e:
        read_transforms_json(p)
    msg = str(e.value)
    assert "2 problems" in msg and "frames[1].transform_matrix" in msg and "frames[2].file_path" in msg
