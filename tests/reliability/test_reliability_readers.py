"""Every reader given a truncated, garbage, empty, renamed, missing or folder path raises one InputError
naming the file: 3DGS PLY, meshes (PLY, STL ascii/binary, OBJ, GLB, OFF), STEP, transforms.json, COLMAP."""

import json

import numpy as np
import pytest
import trimesh

from _corrupt import PNG, expect_error, variants
from splatbridge.artifacts import Cameras, Gaussians, Mesh, read_gaussians_ply
from splatbridge.errors import InputError
from splatbridge.nodes.mesh.io import load as mesh_load
from splatbridge.nodes.cad.step import load_step
from splatbridge.nodes.gaussians.ply import load_ply, save_ply_fn
from splatbridge.nodes.cameras.io import load as cameras_load

ALL = ("empty", "trunc_head", "trunc_half", "trunc_tail", "flip", "random", "png")


def _gaussians(n=50):
    rng = np.random.default_rng(1)
    q = rng.normal(size=(n, 4))
    return Gaussians(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) - 3, q, rng.normal(size=n),
                     rng.normal(size=(n, 4, 3)))


# ---------------------------------------------------------------------------------------- 3DGS PLY


@pytest.mark.parametrize("kind", ALL)
def test_gaussians_ply_damaged(tmp_path, kind):
    good = tmp_path / "g.ply"
    save_ply_fn(_gaussians(), good)
    bad = variants(good, (kind,))[kind]
    expect_error(lambda: load_ply(path=str(bad)), bad, types=(InputError,))
    expect_error(lambda: read_gaussians_ply(bad), bad, types=(InputError,))


def test_gaussians_ply_missing_folder_and_mesh_ply(tmp_path):
    expect_error(lambda: load_ply(path=str(tmp_path / "nope.ply")), tmp_path / "nope.ply", "not found")
    d = tmp_path / "dir.ply"
    d.mkdir()
    expect_error(lambda: load_ply(path=str(d)), d, types=(InputError,))
    m = tmp_path / "mesh.ply"  # a valid PLY, but a mesh, not Gaussians
    trimesh.creation.box().export(m)
    expect_error(lambda: load_ply(path=str(m)), m, "missing 3DGS properties")


# ---------------------------------------------------------------------------------------- meshes


def _mesh_file(tmp_path, fmt):
    box = trimesh.creation.icosphere(subdivisions=2)
    name = {"stl_ascii": "m.stl", "stl_binary": "m.stl", "ply_ascii": "m.ply", "ply_binary": "m.ply"}.get(fmt, f"m.{fmt}")
    p = tmp_path / name
    if fmt == "stl_ascii":
        p.write_text(trimesh.exchange.stl.export_stl_ascii(box))
    elif fmt == "ply_ascii":
        p.write_bytes(trimesh.exchange.ply.export_ply(box, encoding="ascii"))
    else:
        box.export(p)
    assert len(mesh_load(path=str(p)).faces) == len(box.faces)  # the undamaged file loads
    return p


# formats with counts or lengths in a header: every truncation is detectable and must be an error
STRICT = ["ply_ascii", "ply_binary", "stl_binary", "glb", "off"]
# line formats without counts: a truncation at a line end is a valid smaller mesh; garbage still errors
LENIENT = ["obj", "stl_ascii"]


@pytest.mark.parametrize("fmt", STRICT + LENIENT)
@pytest.mark.parametrize("kind", ALL)
def test_mesh_load_damaged(tmp_path, fmt, kind):
    good = _mesh_file(tmp_path, fmt)
    bad = variants(good, (kind,))[kind]
    if fmt == "stl_binary" and kind == "flip":  # the 80-byte header is free text: damage the triangle count
        b = bytearray(bad.read_bytes())
        b[80:84] = (1234567).to_bytes(4, "little")
        bad.write_bytes(bytes(b))
    if fmt in LENIENT and kind in ("trunc_half", "trunc_tail"):
        try:
            m = mesh_load(path=str(bad))
        except InputError as exc:
            assert bad.name in str(exc)
        else:  # a smaller but valid mesh: finite, indices in range, fewer faces
            assert isinstance(m, Mesh) and np.isfinite(m.vertices).all() and 0 < len(m.faces) <= 320
        return
    expect_error(lambda: mesh_load(path=str(bad)), bad, types=(InputError,))


@pytest.mark.parametrize("ext", [".ply", ".stl", ".obj", ".glb", ".off"])
def test_mesh_load_missing_folder_png(tmp_path, ext):
    expect_error(lambda: mesh_load(path=str(tmp_path / f"nope{ext}")), tmp_path / f"nope{ext}", "not found")
    d = tmp_path / f"dir{ext}"
    d.mkdir()
    expect_error(lambda: mesh_load(path=str(d)), d, types=(InputError,))
    p = tmp_path / f"image{ext}"
    p.write_bytes(PNG)
    expect_error(lambda: mesh_load(path=str(p)), p, types=(InputError,))


def test_mesh_load_unknown_suffix(tmp_path):
    p = tmp_path / "m.xyz"
    p.write_text("1 2 3\n")
    expect_error(lambda: mesh_load(path=str(p)), p, "unsupported mesh format")


# ---------------------------------------------------------------------------------------- STEP


@pytest.fixture(scope="module")
def step_bytes(tmp_path_factory):
    from build123d import Box

    from splatbridge.artifacts import CadModel
    from splatbridge.cad_io import write_step_assembly

    p = tmp_path_factory.mktemp("step") / "box.step"
    write_step_assembly(CadModel([Box(10, 20, 30)], ["box"], [[0.2, 0.4, 0.6]]), p)
    return p.read_bytes()


@pytest.mark.parametrize("kind", ALL + ("no_data",))
def test_step_damaged(tmp_path, step_bytes, kind):
    good = tmp_path / "box.step"
    good.write_bytes(step_bytes)
    assert load_step(path=str(good)).labels == ["box"]
    if kind == "no_data":  # a well-formed header with an empty DATA section
        head = step_bytes.split(b"DATA;")[0]
        bad = tmp_path / "nodata.step"
        bad.write_bytes(head + b"DATA;\nENDSEC;\nEND-ISO-10303-21;\n")
    else:
        bad = variants(good, (kind,))[kind]
    expect_error(lambda: load_step(path=str(bad)), bad, types=(InputError,))


def test_step_missing_and_folder(tmp_path):
    expect_error(lambda: load_step(path=str(tmp_path / "no.step")), tmp_path / "no.step", "not found")
    d = tmp_path / "d.step"
    d.mkdir()
    expect_error(lambda: load_step(path=str(d)), d, "not a file")


# ---------------------------------------------------------------------------------------- cameras


def _cameras(n=3):
    w2c = np.tile(np.eye(4), (n, 1, 1))
    w2c[:, 2, 3] = np.arange(n) + 5.0
    return Cameras(w2c, 100.0, 100.0, 32.0, 24.0, 64, 48, [f"r_{i:03d}.png" for i in range(n)])


@pytest.mark.parametrize("kind", ALL)
def test_transforms_json_damaged(tmp_path, kind):
    from splatbridge.artifacts.cameras import write_transforms_json

    good = tmp_path / "transforms.json"
    write_transforms_json(_cameras(), good)
    assert len(cameras_load(path=str(good))) == 3
    bad = variants(good, (kind,))[kind]
    expect_error(lambda: cameras_load(path=str(bad), format="transforms_json"), bad, types=(InputError,))
    bad.replace(good)  # the same bytes found through format=auto in the folder
    expect_error(lambda: cameras_load(path=str(tmp_path)), good, types=(InputError,))


@pytest.mark.parametrize("doc", [[], {"frames": []}, {"frames": [{"file_path": "a.png"}]},
                                 {"frames": [{"file_path": "a", "transform_matrix": [[1, 0], [0, 1]]}], "fl_x": 10},
                                 {"camera_angle_x": "wide", "frames": [{"file_path": "a", "transform_matrix": np.eye(4).tolist()}]},
                                 {"camera_angle_x": 0.7, "w": 10, "h": 10, "frames": [{"file_path": "a", "transform_matrix": [[float("nan")] * 4] * 4}]}],
                         ids=["list", "no_frames", "no_matrix", "bad_matrix", "bad_fov", "nan_matrix"])
def test_transforms_json_wrong_content(tmp_path, doc):
    p = tmp_path / "transforms.json"
    p.write_text(json.dumps(doc).replace("NaN", "NaN"))
    expect_error(lambda: cameras_load(path=str(p)), p, types=(InputError,))


@pytest.mark.parametrize("which", ["cameras.txt", "images.txt"])
@pytest.mark.parametrize("kind", ["empty", "trunc_half", "flip", "random", "png"])
def test_colmap_text_damaged(tmp_path, which, kind):
    from splatbridge.artifacts.cameras import write_colmap_text

    folder = tmp_path / "sparse" / "0"
    folder.mkdir(parents=True)
    write_colmap_text(_cameras(), folder)
    assert len(cameras_load(path=str(tmp_path))) == 3
    good = folder / which
    bad = variants(good, (kind,))[kind]
    bad.replace(good)
    expect_error(lambda: cameras_load(path=str(tmp_path), format="colmap"), good, types=(InputError,))


def test_cameras_missing_and_empty_folder(tmp_path):
    expect_error(lambda: cameras_load(path=str(tmp_path / "none")), tmp_path / "none", types=(InputError,))
    expect_error(lambda: cameras_load(path=str(tmp_path)), tmp_path, types=(InputError,))
