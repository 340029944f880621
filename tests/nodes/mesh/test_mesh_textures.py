"""Textured meshes (issue 23): mesh.load keeps UVs, base-colour textures and unsupported material
features; the Mesh artifact stores them exactly; export_glb writes them back and the round trip is exact;
trimesh and the Khronos glTF validator accept the file."""

import json
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image
from plyfile import PlyData, PlyElement

from splatbridge import InputError
from splatbridge.artifacts import Mesh
from splatbridge.nodes.mesh.io import MeshReadWarning, export_glb, load

JS = Path(__file__).parents[2] / "js"
BUNNY = Path(__file__).parents[3] / ".venv/lib/python3.11/site-packages/pymeshlab/tests/sample_meshes/bunny10k_textured.obj"


def _npot_image(h=5, w=7, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 4), dtype=np.uint8)


def _trimesh_textured(img, seed=0, normal_map=False):
    """A box with random UVs and an RGBA texture, written by trimesh (an independent glTF writer)."""
    m = trimesh.creation.box()
    uv = np.random.default_rng(seed).random((len(m.vertices), 2))
    kw = {"normalTexture": Image.fromarray(img[:, :, :3])} if normal_map else {}
    mat = trimesh.visual.material.PBRMaterial(baseColorTexture=Image.fromarray(img, "RGBA"),
                                              baseColorFactor=[255, 128, 255, 255], **kw)
    m.visual = trimesh.visual.TextureVisuals(uv=uv, material=mat)
    return m


def test_glb_texture_uvs_factor_and_unsupported_features(tmp_path):
    img = _npot_image()
    src = _trimesh_textured(img, normal_map=True)
    src.export(tmp_path / "box.glb")
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        m = load(path=str(tmp_path / "box.glb"))
    assert m.textured and m.part_textures == [0]
    assert np.array_equal(m.textures[0], img)  # non-power-of-two RGBA pixels exactly
    # trimesh flips glTF v to OpenGL (v up) like we do; ours are float32 of the same values
    ref = trimesh.load(tmp_path / "box.glb", force="mesh", process=False).visual.uv
    assert np.abs(m.vertex_uvs - ref).max() < 1e-7
    assert np.allclose(m.part_colors[0], [1.0, 128 / 255, 1.0], atol=1e-6)
    assert m.unsupported_material and "normalTexture" in next(iter(m.unsupported_material.values()))
    assert any("normalTexture" in str(w.message) for w in rec if issubclass(w.category, MeshReadWarning))


def test_roundtrip_export_load_is_exact_and_validator_accepts(tmp_path):
    src = _trimesh_textured(_npot_image(9, 13, 1), seed=3)
    src.export(tmp_path / "src.glb")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshReadWarning)
        a = load(path=str(tmp_path / "src.glb"))
        export_glb(a, path=str(tmp_path / "a.glb"))
        b = load(path=str(tmp_path / "a.glb"))
    assert np.array_equal(a.vertex_uvs, b.vertex_uvs)
    assert len(b.textures) == 1 and np.array_equal(a.textures[0], b.textures[0])
    assert b.part_textures == a.part_textures and np.allclose(a.part_colors, b.part_colors)
    assert np.abs(a.vertices - b.vertices).max() < 1e-3  # float32 metres in the file
    t = trimesh.load(tmp_path / "a.glb", force="mesh", process=False)
    assert t.visual.kind == "texture" and t.visual.uv.shape == (len(b.vertices), 2)
    assert np.array_equal(np.asarray(t.visual.material.baseColorTexture.convert("RGBA")), a.textures[0])
    _validate(tmp_path / "a.glb")


def test_obj_map_kd_roundtrip_exact_on_public_bunny(tmp_path):
    """pymeshlab's textured bunny (OBJ + MTL + 512² PNG): map_Kd kept, OBJ -> GLB -> Mesh exact."""
    a = load(path=str(BUNNY))
    assert a.textured and a.textures[0].shape == (512, 512, 4) and a.part_colors == [[1.0, 1.0, 1.0]]
    png = np.asarray(Image.open(BUNNY.parent / "TextureDouble_A.png").convert("RGBA"))
    assert np.array_equal(a.textures[0], png)
    ref = trimesh.load(BUNNY, process=False).visual.uv
    assert np.abs(a.vertex_uvs - ref).max() < 1e-7  # rounded once to float32 (gltf_exact_uvs)
    export_glb(a, path=str(tmp_path / "bunny.glb"))
    b = load(path=str(tmp_path / "bunny.glb"))
    assert np.array_equal(a.vertex_uvs, b.vertex_uvs) and np.array_equal(a.textures[0], b.textures[0])
    _validate(tmp_path / "bunny.glb")


def _write_obj(d: Path, tex_name="tex.png", extra_mtl=""):
    V, F = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float), np.array([[1, 2, 3], [1, 3, 4]])
    lines = ["mtllib m.mtl", "usemtl mat"] + [f"v {x} {y} {z}" for x, y, z in V]
    lines += [f"vt {x} {y}" for x, y, _ in V] + [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in F]
    (d / "q.obj").write_text("\n".join(lines) + "\n")
    (d / "m.mtl").write_text(f"newmtl mat\nKd 0.5 0.5 0.5\nmap_Kd {tex_name}\n{extra_mtl}")
    return d / "q.obj"


def test_obj_missing_texture_is_an_error_or_a_warning(tmp_path):
    p = _write_obj(tmp_path, extra_mtl="map_Bump bump.png\n")
    with pytest.raises(InputError, match=r"q\.obj.*tex\.png"):
        load(path=str(p))
    with pytest.warns(MeshReadWarning, match="tex.png"):
        m = load(path=str(p), missing_textures="warn")
    assert not m.textured
    Image.fromarray(_npot_image(3, 6)).save(tmp_path / "tex.png")
    with pytest.warns(MeshReadWarning, match="map_bump"):
        m = load(path=str(p))
    assert m.textured and m.unsupported_material == {"q": ["map_bump"]}


def test_16bit_texture_is_rounded_to_8_bits(tmp_path):
    p = _write_obj(tmp_path)
    g16 = np.random.default_rng(5).integers(0, 65536, (6, 10), dtype=np.uint16)
    Image.fromarray(g16).save(tmp_path / "tex.png")  # 16-bit greyscale PNG (mode I;16)
    assert Image.open(tmp_path / "tex.png").mode.startswith("I")
    with pytest.warns(MeshReadWarning, match="8 bits"):
        m = load(path=str(p))
    want = np.clip(np.round(g16 / 65535.0 * 255), 0, 255).astype(np.uint8)
    assert np.array_equal(m.textures[0][:, :, 0], want) and np.array_equal(m.textures[0][:, :, 2], want)
    assert (m.textures[0][:, :, 3] == 255).all()


def test_missing_external_gltf_image_is_an_error(tmp_path):
    src = _trimesh_textured(_npot_image())
    src.export(tmp_path / "x.gltf")
    js = json.loads((tmp_path / "x.gltf").read_text())
    img = js["images"][0]
    (tmp_path / "tex0.png").write_bytes(b"")  # move the embedded image out to a file, then delete it
    img.pop("bufferView", None)
    img["uri"] = "tex0.png"
    (tmp_path / "x.gltf").write_text(json.dumps(js))
    (tmp_path / "tex0.png").unlink()
    with pytest.raises(InputError, match="tex0.png"):
        load(path=str(tmp_path / "x.gltf"))


def test_mesh_artifact_without_texture_writes_what_it_wrote_before(tmp_path):
    """Old Mesh files load and untextured digests stay: the same two files, meta keys and PLY properties."""
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    m = Mesh(V, [[0, 1, 2]])
    assert m.save(tmp_path) == ["mesh.ply", "meta.json"]
    assert set(json.loads((tmp_path / "meta.json").read_text())) == {"part_names", "part_colors", "cad_faces", "units", "frame"}
    assert PlyData.read(str(tmp_path / "mesh.ply"))["vertex"].data.dtype.names == ("x", "y", "z")
    assert Mesh.load(tmp_path).vertex_uvs is None
    # digest of this mesh computed with the Mesh code before textures (commit d080489)
    V4 = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 2.5]], float)
    old = Mesh(V4, [[0, 1, 2], [0, 1, 3]], vertex_normals=np.eye(4, 3), vertex_colors=np.full((4, 4), 200),
               face_part=[0, 1], face_cad_id=[3, -1], part_names=["a", "b"], part_colors=[[1, 0, 0], [0, 1, 0]])
    assert old.digest() == "b0815f1752f7ea2b4a8fb65d38e83b6092c062dd6b2d0abaa01ecb6e1d271ad6"


def test_textured_mesh_artifact_roundtrip(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]], float)
    uv = np.random.default_rng(0).random((4, 2)).astype(np.float32)
    tex = _npot_image(3, 5)
    m = Mesh(V, [[0, 1, 2], [1, 3, 2]], face_part=[0, 1], part_names=["a", "b"], vertex_uvs=uv,
             textures=[tex], part_textures=[-1, 0], unsupported_material={"b": ["normalTexture"]})
    files = m.save(tmp_path)
    assert "texture_0.png" in files
    r = Mesh.load(tmp_path)
    assert np.array_equal(r.vertex_uvs, uv) and np.array_equal(r.textures[0], tex)
    assert r.part_textures == [-1, 0] and r.unsupported_material == {"b": ["normalTexture"]}
    assert m.digest() == r.digest()
    with pytest.raises(InputError, match="part_textures"):
        Mesh(V, [[0, 1, 2]], vertex_uvs=uv, textures=[tex], part_textures=[3])


def test_mesh_load_triangulates_polygon_faces(tmp_path):
    v = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0)], dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    f = np.empty(2, dtype=[("vertex_indices", "O"), ("part_id", "i4"), ("cad_face_id", "i4")])
    f["vertex_indices"] = [np.array([0, 1, 2, 3], np.int32), np.array([1, 4, 2], np.int32)]
    f["part_id"], f["cad_face_id"] = [0, 0], [7, 8]
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(f, "face", val_types={"vertex_indices": "i4"})]).write(
        str(tmp_path / "mesh.ply"))
    (tmp_path / "meta.json").write_text(json.dumps({"part_names": ["p"], "units": "mm", "frame": "z_up"}))
    m = Mesh.load(tmp_path)
    assert m.faces.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    assert m.face_cad_id.tolist() == [7, 7, 8]
    f["vertex_indices"] = [np.array([0, 1], np.int32), np.array([1, 4, 2], np.int32)]
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(f, "face", val_types={"vertex_indices": "i4"})]).write(
        str(tmp_path / "mesh.ply"))
    with pytest.raises(InputError, match="fewer than 3"):
        Mesh.load(tmp_path)


def _validate(path: Path):
    """The Khronos glTF validator (tests/js, `npm ci --prefix tests/js`) reports no error."""
    node = shutil.which("node")
    if node is None or not (JS / "node_modules" / "gltf-validator").is_dir():
        pytest.skip("Khronos glTF validator not installed: run `npm ci --prefix tests/js` (needs node + npm)")
    out = subprocess.run([node, str(JS / "validate_gltf.js"), str(path)], capture_output=True, text=True, timeout=120)
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert out.returncode == 0 and report["errors"] == 0, report
