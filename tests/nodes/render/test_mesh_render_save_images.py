"""render.save_images: a training folder other trainers read (RGBA PNG, transforms.json, COLMAP), atomic."""

import json

import numpy as np
import pytest
import trimesh
from PIL import Image
from plyfile import PlyData

from splatbridge import InputError
from splatbridge.artifacts import Metrics, Mesh, RenderSet
from splatbridge.artifacts.cameras import read_colmap_text, read_transforms_json
from splatbridge.nodes.cameras.orbit import orbit_cameras
from splatbridge.nodes.render.images import save_images, straight_rgba
from splatbridge.nodes.render.mesh_render import render_mesh

QUANT = 1.5 / 255  # 8-bit straight colour and 8-bit alpha, recomposited: at most ~1 step each way
BG = (0.2, 0.3, 0.4)


@pytest.fixture(scope="module")
def sphere():
    s = trimesh.creation.icosphere(subdivisions=4, radius=2.0)
    mesh = Mesh(s.vertices + [1.0, 2.0, 3.0], s.faces, part_colors=[[0.8, 0.5, 0.1]])
    cams = orbit_cameras([1.0, 2.0, 3.0], 2.0, n_views=4, width=40, height=32)
    return mesh, render_mesh(mesh, cams, supersample=3, background=BG)


def test_training_folder(tmp_path, sphere):
    mesh, r = sphere
    out = tmp_path / "data"
    receipt = save_images(r, path=str(out), n_points=500)
    assert isinstance(receipt, Metrics) and receipt["n_images"] == 4 and receipt["n_points"] == 500
    assert receipt.provenance["path"] == str(out.resolve())
    names = r.cameras.names
    assert sorted(p.name for p in (out / "images").iterdir()) == sorted(names)
    # RGBA, straight colour: composited over the render's background it gives the render back
    for i, n in enumerate(names):
        im = Image.open(out / "images" / n)
        assert im.mode == "RGBA" and im.size == (40, 32)
        a = np.asarray(im, np.float32) / 255
        comp = a[..., :3] * a[..., 3:] + (1 - a[..., 3:]) * np.array(BG)
        assert np.abs(comp - r.rgb[i]).max() < QUANT
        assert np.abs(a[..., 3] - r.alpha[i]).max() <= 0.5 / 255 + 1e-6
    partial = (r.alpha > 0) & (r.alpha < 1)
    assert partial.any()  # anti-aliased edges were exercised
    # both camera files hold the render's cameras and point at the images
    for cams in (read_transforms_json(out / "transforms.json"), read_colmap_text(out / "sparse" / "0")):
        np.testing.assert_allclose(cams.w2c, r.cameras.w2c, atol=1e-12 * 10)
        assert cams.names == names and (cams.width, cams.height) == (40, 32)
        np.testing.assert_array_equal(cams.fx, r.cameras.fx)
    doc = json.loads((out / "transforms.json").read_text())
    assert all((out / fr["file_path"]).is_file() for fr in doc["frames"])
    assert doc["ply_file_path"] == "sparse_pc.ply"
    # points3D: back-projected depths lie on the sphere (within the tessellation's sagitta)
    rows = [ln.split() for ln in (out / "sparse/0/points3D.txt").read_text().splitlines() if ln and ln[0] != "#"]
    pts = np.array([[float(v) for v in row[1:4]] for row in rows])
    assert len(pts) == 500
    dist = np.linalg.norm(pts - [1.0, 2.0, 3.0], axis=1)
    tm = mesh.to_trimesh()
    r_in = np.min(np.abs(np.einsum("fi,fi->f", tm.face_normals, tm.triangles[:, 0] - [1.0, 2.0, 3.0])))
    assert dist.min() > r_in - 1e-5 and dist.max() < 2.0 + 1e-5
    ply = PlyData.read(str(out / "sparse_pc.ply"))["vertex"].data
    np.testing.assert_allclose(np.stack([ply["x"], ply["y"], ply["z"]], 1), pts, atol=1e-5)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp dirs left


def test_replaced_atomically_and_overwrite_flag(tmp_path, sphere):
    _, r = sphere
    out = tmp_path / "data"
    (out / "images").mkdir(parents=True)
    (out / "stale.txt").write_text("old")
    save_images(r, path=str(out), n_points=10)
    assert not (out / "stale.txt").exists() and (out / "transforms.json").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["data"]
    with pytest.raises(InputError, match="overwrite"):
        save_images(r, path=str(out), overwrite=False)


def test_background_inferred_or_refused(tmp_path, sphere):
    _, r = sphere
    rgb = r.rgb.copy()
    rgb[0, 0, 0] = [1.0, 1.0, 1.0]  # one empty pixel of another colour: background is ambiguous
    bad = RenderSet(rgb, r.alpha, r.depth, r.normal, r.part_id, r.cameras)
    assert bad.alpha[0, 0, 0] == 0
    with pytest.raises(InputError, match="background"):
        save_images(bad, path=str(tmp_path / "x"))
    save_images(bad, path=str(tmp_path / "x"), background=BG, n_points=0)
    assert (tmp_path / "x" / "sparse/0/points3D.txt").is_file() and not (tmp_path / "x" / "sparse_pc.ply").exists()


def test_straight_rgba_inverts_compositing():
    rng = np.random.default_rng(0)
    c, a = rng.uniform(size=(8, 8, 3)), rng.uniform(0.05, 1, size=(8, 8))
    bg = np.array([0.9, 0.1, 0.5])
    rgb = c * a[..., None] + (1 - a[..., None]) * bg
    out = straight_rgba(rgb.astype(np.float32), a.astype(np.float32), bg) / 255.0
    assert np.abs(out[..., :3] - c).max() <= 0.5 / 255 / 0.05 + 1e-6
    assert np.abs(out[..., 3] - a).max() <= 0.5 / 255 + 1e-7


def test_bad_input(tmp_path, sphere):
    _, r = sphere
    with pytest.raises(InputError, match="no cameras"):
        save_images(RenderSet(r.rgb, r.alpha), path=str(tmp_path / "a"))
    empty = RenderSet(r.rgb, np.zeros_like(r.alpha), r.depth, cameras=r.cameras)
    with pytest.raises(InputError, match="every view is empty"):
        save_images(empty, path=str(tmp_path / "b"))
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        save_images(r, path=str(tmp_path / "file"))
