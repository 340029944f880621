"""images.load on captures splatbridge did not make (VTK renders, tests/support/captures.py): NeRF-synthetic and
COLMAP text/binary round trips against the true cameras, masks and pixels; downscaling; undistortion through
pycolmap against the pinhole render; bad files named in the error."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from support import captures

from splatbridge import InputError
from splatbridge.artifacts.colmap import read_model
from splatbridge.nodes.images.load import load

SIZE = dict(n_views=20, width=256, height=192)  # as tests/nodes/test_sfm.py: one render per session


@pytest.fixture(scope="session")
def cap(tmp_path_factory):
    return captures.session_capture(tmp_path_factory, **SIZE)


def _index(names):
    return [int(Path(n).stem[2:]) for n in names]


def _png(path):
    return np.asarray(Image.open(path), np.float32) / 255.0


def test_nerf_round_trip(cap):
    rs = load(path=str(cap.root / "nerf"), background=[0.0, 1.0, 0.0])
    idx = _index(rs.cameras.names)
    assert sorted(idx) == list(range(len(cap.names)))
    assert rs.cameras.names[0].startswith("train/") and rs.cameras.names[-1].startswith("test/")
    np.testing.assert_allclose(rs.cameras.w2c, cap.w2c[idx], atol=1e-9)
    np.testing.assert_allclose(rs.cameras.fx, cap.fx, rtol=1e-12)  # from camera_angle_x
    np.testing.assert_allclose([rs.cameras.cx[0], rs.cameras.cy[0]], [cap.cx, cap.cy])
    truth = np.load(cap.root / "truth.npz")
    np.testing.assert_array_equal(rs.mask, truth["mask"][idx].astype(np.float32))
    # object pixels are the photo's, the rest the stated background (independent read of the RGB layout)
    full = _png(cap.root / "colmap" / "images" / cap.names[idx[0]])
    m = truth["mask"][idx[0]]
    np.testing.assert_allclose(rs.rgb[0][m], full[m], atol=1e-6)
    np.testing.assert_allclose(rs.rgb[0][~m], np.broadcast_to([0, 1, 0], full[~m].shape), atol=1e-6)
    train = load(path=str(cap.root / "nerf"), split="train")
    assert _index(train.cameras.names) == cap.train


def test_nerf_single_file_with_extensions_and_per_frame_intrinsics(cap, tmp_path):
    """One transforms.json, file_path with extension, per-frame fl_x/fl_y/cx/cy/w/h, JPG images."""
    doc = json.loads((cap.root / "nerf" / "transforms_train.json").read_text())
    for fr in doc["frames"]:
        stem = Path(fr["file_path"]).name
        Image.open(cap.root / "nerf" / "train" / f"{stem}.png").convert("RGB").save(tmp_path / f"{stem}.jpg", quality=95)
        fr["file_path"] = f"{stem}.jpg"
        fr.update(fl_x=cap.fx, fl_y=cap.fy, cx=cap.cx + 0.25, cy=cap.cy, w=cap.width, h=cap.height)
    del doc["camera_angle_x"]
    (tmp_path / "transforms.json").write_text(json.dumps(doc))
    rs = load(path=str(tmp_path), test_every=3, split="test")
    assert len(rs) == len(range(0, len(cap.train), 3)) and rs.mask is None
    np.testing.assert_allclose(rs.cameras.cx, cap.cx + 0.25)
    np.testing.assert_allclose(rs.cameras.w2c, cap.w2c[[cap.train[i] for i in range(0, len(cap.train), 3)]], atol=1e-9)


@pytest.mark.parametrize("kind", ["binary", "text"])
def test_colmap_round_trip(cap, tmp_path, kind):
    root = tmp_path / "c"
    shutil.copytree(cap.root / "colmap", root)
    drop = ".txt" if kind == "binary" else ".bin"
    for f in (root / "sparse" / "0").glob("*" + drop):
        f.unlink()
    rs = load(path=str(root), test_every=0)
    assert rs.cameras.names == cap.names and rs.mask is None
    np.testing.assert_allclose(rs.cameras.w2c, cap.w2c, atol=1e-12)
    np.testing.assert_allclose(rs.cameras.fx, cap.fx)
    np.testing.assert_allclose(rs.rgb[3], _png(cap.root / "colmap" / "images" / cap.names[3]), atol=1e-6)
    # independent reader: pycolmap's (COLMAP's own C++ reconstruction_io)
    pycolmap = pytest.importorskip("pycolmap")
    rec = pycolmap.Reconstruction(str(root / "sparse" / "0"))
    ours = {im.name: im.w2c for im in read_model(root / "sparse" / "0").images}
    for im in rec.images.values():
        np.testing.assert_allclose(ours[im.name][:3], im.cam_from_world().matrix(), atol=1e-9)


def test_downscale_uses_images_2_or_resizes(cap, tmp_path):
    root = tmp_path / "c"
    shutil.copytree(cap.root / "colmap", root)
    half = load(path=str(root), downscale=2, test_every=0)
    assert (half.cameras.width, half.cameras.height) == (cap.width // 2, cap.height // 2)
    np.testing.assert_allclose([half.cameras.fx[0], half.cameras.cx[0]], [cap.fx / 2, cap.cx / 2])
    full = _png(root / "images" / cap.names[0])
    np.testing.assert_allclose(half.rgb[0], full.reshape(cap.height // 2, 2, cap.width // 2, 2, 3).mean((1, 3)), atol=1e-6)
    (root / "images_2").mkdir()
    for n in cap.names:  # a marker image: the loader must take these files, not resize
        Image.new("RGB", (cap.width // 2, cap.height // 2), (255, 0, 0)).save(root / "images_2" / n)
    pre = load(path=str(root), downscale=2, test_every=0)
    np.testing.assert_allclose(pre.rgb[..., 0], 1.0)
    Image.new("RGB", (10, 10)).save(root / "images_2" / cap.names[5])
    with pytest.raises(InputError, match=r"images_2/r_005.png: 10x10 pixels.*declares 128x96"):
        load(path=str(root), downscale=2, test_every=0)


def _distort(img, K, k1):
    """The SIMPLE_RADIAL photo of a pinhole image: each distorted pixel samples the pinhole image at the
    undistorted point (fixed-point inversion of x_d = x_u (1 + k1 r_u²)), bilinear (scipy)."""
    from scipy.ndimage import map_coordinates

    H, W = img.shape[:2]
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    xd, yd = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
    xu, yu = xd.copy(), yd.copy()
    for _ in range(30):
        f = 1 + k1 * (xu ** 2 + yu ** 2)
        xu, yu = xd / f, yd / f
    pu, pv = xu * K[0, 0] + K[0, 2] - 0.5, yu * K[1, 1] + K[1, 2] - 0.5
    return np.stack([map_coordinates(img[..., c], [pv, pu], order=1, mode="nearest") for c in range(3)], -1)


def test_colmap_simple_radial_is_undistorted(cap, tmp_path):
    k1 = -0.08
    root = tmp_path / "c"
    (root / "images").mkdir(parents=True)
    (root / "sparse" / "0").mkdir(parents=True)
    shutil.copy(cap.root / "colmap" / "sparse" / "0" / "images.txt", root / "sparse" / "0")
    (root / "sparse" / "0" / "cameras.txt").write_text(
        f"1 SIMPLE_RADIAL {cap.width} {cap.height} {cap.fx!r} {cap.cx!r} {cap.cy!r} {k1!r}\n")
    for n in cap.names[:2]:
        img = _png(cap.root / "colmap" / "images" / n)
        Image.fromarray(np.round(_distort(img, cap.K, k1) * 255).astype(np.uint8)).save(root / "images" / n)
    for n in cap.names[2:]:
        shutil.copy(cap.root / "colmap" / "images" / n, root / "images" / n)
    rs = load(path=str(root), test_every=0)
    c = rs.cameras
    # map the undistorted view's interior pixels back into the true pinhole render and compare
    u, v = np.meshgrid(np.arange(10, c.width - 10) + 0.5, np.arange(10, c.height - 10) + 0.5)
    pu = (u - c.cx[0]) / c.fx[0] * cap.fx + cap.cx - 0.5
    pv = (v - c.cy[0]) / c.fy[0] * cap.fy + cap.cy - 0.5
    from scipy.ndimage import map_coordinates

    truth = _png(cap.root / "colmap" / "images" / cap.names[0])
    ref = np.stack([map_coordinates(truth[..., k], [pv, pu], order=1) for k in range(3)], -1)
    got = rs.rgb[0][10:c.height - 10, 10:c.width - 10]
    distorted = _png(root / "images" / cap.names[0])[10:c.height - 10, 10:c.width - 10]
    err, err_raw = np.abs(got - ref).mean(), np.abs(distorted[:got.shape[0], :got.shape[1]] - ref).mean()
    assert err < 0.03 and err < 0.5 * err_raw, (err, err_raw)


def test_bad_images_are_named(cap, tmp_path):
    root = tmp_path / "c"
    shutil.copytree(cap.root / "colmap", root)
    (root / "images" / cap.names[1]).unlink()
    with pytest.raises(InputError, match=r"r_001.png: image file not found"):
        load(path=str(root))
    (root / "images" / cap.names[1]).write_bytes(b"not a png")
    with pytest.raises(InputError, match=r"r_001.png: not a readable image"):
        load(path=str(root))
    Image.new("RGB", (cap.width + 2, cap.height)).save(root / "images" / cap.names[1])
    with pytest.raises(InputError, match=r"r_001.png: 258x192 pixels, but .* declares 256x192"):
        load(path=str(root))
    img = Image.open(cap.root / "colmap" / "images" / cap.names[1])
    exif = Image.Exif()
    exif[0x0112] = 6
    img.save(root / "images" / cap.names[1], exif=exif)
    with pytest.raises(InputError, match=r"r_001.png: EXIF orientation 6"):
        load(path=str(root))
    # greyscale and 16-bit PNGs are converted
    grey = np.asarray(img.convert("L"))
    Image.fromarray(grey).save(root / "images" / cap.names[1])
    Image.fromarray((grey.astype(np.uint16) * 257)).save(root / "images" / cap.names[2])
    assert Image.open(root / "images" / cap.names[2]).mode.startswith("I")
    rs = load(path=str(root), test_every=0)
    np.testing.assert_allclose(rs.rgb[1], np.repeat(grey[..., None] / 255.0, 3, -1), atol=1e-6)
    np.testing.assert_allclose(rs.rgb[2], rs.rgb[1], atol=1e-6)
    with pytest.raises(InputError, match=r"no such|does not exist"):
        load(path=str(tmp_path / "nothing"))


def test_renderset_with_mask_saves_and_old_files_load(cap, tmp_path):
    from splatbridge.artifacts import RenderSet

    rs = load(path=str(cap.root / "nerf"), split="test")
    rs.save(tmp_path)
    back = RenderSet.load(tmp_path)
    np.testing.assert_array_equal(back.mask, rs.mask)
    plain = RenderSet(rs.rgb, rs.alpha)
    (tmp_path / "p").mkdir()
    plain.save(tmp_path / "p")
    assert "mask" not in np.load(tmp_path / "p" / "renders.npz").files and RenderSet.load(tmp_path / "p").mask is None


def test_cameras_load_reads_binary_and_names_damage(cap, tmp_path):
    from splatbridge.nodes.cameras.io import load as cameras_load

    root = tmp_path / "c"
    shutil.copytree(cap.root / "colmap" / "sparse", root / "sparse")
    for f in (root / "sparse" / "0").glob("*.txt"):
        f.unlink()
    cams = cameras_load(path=str(root))
    assert cams.names == cap.names
    np.testing.assert_allclose(cams.w2c, cap.w2c, atol=1e-12)
    np.testing.assert_allclose([cams.fx[0], cams.fy[0], cams.cx[0], cams.cy[0]], [cap.fx, cap.fy, cap.cx, cap.cy])
    data = (root / "sparse" / "0" / "images.bin").read_bytes()
    (root / "sparse" / "0" / "images.bin").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"images.bin: .*(truncated|damaged)"):
        cameras_load(path=str(root))


def test_crop_to_hull_drops_surface_outside_the_masks(cap):
    """images.crop_to_hull on the capture's own masks: the true part (model.ply) survives whole, a floater box
    beside it (outside every mask that sees it) goes, and so does a box that is outside the hull in only some
    views; a small piece inside the hull stays unless only the largest component is kept. Independent truth:
    the VTK masks of the part."""
    import trimesh

    from splatbridge.artifacts import Mesh
    from splatbridge.nodes.images.hull import crop_to_hull, outside_hull

    photos = load(path=str(cap.root / "nerf"), background=[0.0, 0.0, 0.0])
    part = trimesh.load(cap.root / "model.ply")
    assert not outside_hull(np.asarray(part.vertices), photos, dilate_px=2.0).any()  # every vertex in every mask
    floater = trimesh.creation.box((10, 10, 10))
    floater.apply_translation((0, 0, 70))  # above the 40 mm part: outside the part's silhouettes
    skirt = trimesh.creation.box((4, 4, 4))
    skirt.apply_translation((40, 0, 2))  # on the mat beside the part
    inner = trimesh.creation.box((2, 2, 2))
    inner.apply_translation((-20, 0, 8))  # inside the base: inside every silhouette
    both = trimesh.util.concatenate([part, floater, skirt])
    mesh = Mesh(both.vertices, both.faces, units="mm")
    out = crop_to_hull(mesh, photos)
    assert len(out.faces) == len(part.faces)
    with_inner = trimesh.util.concatenate([part, floater, inner])
    mesh2 = Mesh(with_inner.vertices, with_inner.faces, units="mm")
    assert len(crop_to_hull(mesh2, photos).faces) == len(part.faces) + len(inner.faces)
    assert len(crop_to_hull(mesh2, photos, keep_components=1).faces) == len(part.faces)
    np.testing.assert_allclose(np.sort(out.vertices, axis=0), np.sort(part.vertices, axis=0))
    kept = crop_to_hull(mesh, photos, keep_components=0, min_views=len(photos) + 1)  # nothing is outside that often
    assert len(kept.faces) == len(both.faces)
    with pytest.raises(InputError, match="outside the masks' visual hull"):
        crop_to_hull(Mesh(floater.vertices, floater.faces, units="mm"), photos)
    # a keel under the part (inside the hull: no camera sees under the mat) is flattened onto a given floor
    keel = trimesh.creation.box((20, 20, 6))
    keel.apply_translation((0, 0, -2))
    low = crop_to_hull(Mesh(keel.vertices, keel.faces, units="mm"), photos, floor=0.0)
    assert low.vertices[:, 2].min() == 0.0 and low.vertices[:, 2].max() == 1.0


def test_colmap_split_lists(cap, tmp_path):
    """COLMAP layout with the dataset's own split lists ({train,test}_list.txt beside images/): split picks the
    listed views (by name, with or without extension), a missing list or an unknown name is an error."""
    root = tmp_path / "c"
    shutil.copytree(cap.root / "colmap", root)
    test_names = [cap.names[i] for i in (1, 5, 6)]
    (root / "test_list.txt").write_text("\n".join([test_names[0], Path(test_names[1]).stem, test_names[2]]) + "\n")
    rs = load(path=str(root), split="test")
    assert rs.cameras.names == test_names
    np.testing.assert_allclose(rs.cameras.w2c, cap.w2c[[1, 5, 6]], atol=1e-9)
    assert len(load(path=str(root), split="all")) == len(cap.names)
    with pytest.raises(InputError, match="split 'train' asked for"):
        load(path=str(root), split="train")
    (root / "train_list.txt").write_text("r_999.png\n")
    with pytest.raises(InputError, match=r"train_list.txt: 1 listed images are not in the model.*r_999"):
        load(path=str(root), split="train")
