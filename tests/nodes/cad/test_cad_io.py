"""STEP / GLB / mesh-file I/O: round trips keep names, count, colours; bad files give clear errors."""

import json
import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh

from splatbridge import InputError, NodeError
from splatbridge.artifacts import BRep, CadModel
from splatbridge.artifacts.cad import read_step_assembly
from splatbridge.cad_io import read_step_shape, write_step_shape
from splatbridge.nodes.cad import build_template, tessellate
from splatbridge.nodes.mesh.io import export_glb, load, mesh_defects
from splatbridge.nodes.cad.step import load_step, save_step


@pytest.fixture(scope="module")
def geneva():
    model = build_template("geneva_drive")
    return model, tessellate(model, tolerance=0.1, angular_tolerance=0.3)


def test_step_round_trip_keeps_names_count_colours_geometry(tmp_path, geneva):
    base, _ = geneva
    colors = [list(c) for c in base.colors]
    colors[1] = [0.123456, 0.5, 0.987654]
    model = CadModel(list(base.parts), list(base.labels), colors, name=base.name, params=base.params)
    out = save_step(model, path=str(tmp_path / "g.step"))
    assert out is model and not list(tmp_path.glob(".*tmp"))  # atomic: no temp file left
    back = load_step(path=str(tmp_path / "g.step"))
    assert back.labels == model.labels and len(back.parts) == 4
    np.testing.assert_allclose(back.colors, model.colors, atol=1e-6)
    for a, b in zip(model.parts, back.parts):
        assert b.volume == pytest.approx(a.volume, rel=1e-6)
        np.testing.assert_allclose(tuple(b.center()), tuple(a.center()), atol=1e-6)
    assert back.name == "geneva_drive"
    assert "PRODUCT('drive_wheel'" in (tmp_path / "g.step").read_text()


def test_step_labels_with_spaces_and_quotes(tmp_path):
    m = build_template("cone")
    two = CadModel([m.parts[0], build_template("torus_ring").parts[0]], ["my cone", "ring 'A'"], [[1, 0, 0], [0, 0, 1]])
    save_step(two, path=str(tmp_path / "x.stp"))
    assert read_step_assembly(tmp_path / "x.stp").labels == ["my cone", "ring 'A'"]


def test_step_keeps_every_label_of_parts_sharing_one_brep(tmp_path):
    import build123d as bd

    cone = build_template("cone").parts[0]
    model = CadModel([cone, cone.moved(bd.Location((100, 0, 0))), cone.moved(bd.Location((0, 100, 0)))],
                     ["a", "b", "c"], [[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    save_step(model, path=str(tmp_path / "s.step"))
    back = read_step_assembly(tmp_path / "s.step")
    assert back.labels == ["a", "b", "c"]
    np.testing.assert_allclose([tuple(p.center()) for p in back.parts], [tuple(p.center()) for p in model.parts], atol=1e-6)
    # parts keep local frame + placement through STEP: the three copies still tessellate identically
    mesh = tessellate(back)
    per_part = [mesh.faces[mesh.face_part == i] - mesh.faces[mesh.face_part == i].min() for i in range(3)]
    np.testing.assert_array_equal(per_part[0], per_part[1])
    np.testing.assert_array_equal(per_part[0], per_part[2])


def test_cad_model_artifact_round_trip_and_stable_digest(tmp_path, geneva):
    model, _ = geneva
    files = model.save(tmp_path)
    assert sorted(files) == ["model.step", "parts.json"]
    back = CadModel.load(tmp_path)
    assert back.labels == model.labels and back.params == model.params and back.name == model.name
    assert model.digest() == model.digest() == back.digest()  # STEP header timestamp does not count
    # a part moved in place after loading is written anew, not from the loaded file's bytes
    import build123d as bd

    back.parts[1].move(bd.Location((10, 0, 0)))
    (tmp_path / "moved").mkdir()
    back.save(tmp_path / "moved")
    moved = read_step_assembly(tmp_path / "moved" / "model.step")
    assert moved.parts[1].center().X == pytest.approx(model.parts[1].center().X + 10, abs=1e-6)


def test_brep_step_round_trip(tmp_path):
    solid = build_template("flanged_shaft").parts[0]
    BRep(solid, {"is_solid": True}).save(tmp_path)
    back = BRep.load(tmp_path)
    assert back.shape.volume == pytest.approx(solid.volume, rel=1e-9)
    assert len(back.shape.faces()) == 10
    write_step_shape(solid, tmp_path / "s.step")
    assert read_step_shape(tmp_path / "s.step").area == pytest.approx(solid.area, rel=1e-9)


@pytest.mark.parametrize("content, message", [
    (b"", "empty file"),
    (b"solid cube\nendsolid\n", "not a STEP file"),
    (b"ISO-10303-21;\nHEADER;\nFILE_DESCRIPTION(('x'),'2;1');\nENDSEC;\nDATA;\n#1=CARTESIAN_POINT(", "not a readable STEP"),
    (b"ISO-10303-21;\nHEADER;\nFILE_DESCRIPTION((''),'2;1');\nFILE_NAME('a','',(''),(''),'','','');\n"
     b"FILE_SCHEMA(('AUTOMOTIVE_DESIGN'));\nENDSEC;\nDATA;\nENDSEC;\nEND-ISO-10303-21;\n", "no shapes"),
])
def test_corrupt_step_gives_clear_error(tmp_path, content, message):
    p = tmp_path / "bad.step"
    p.write_bytes(content)
    for reader in (read_step_assembly, read_step_shape):
        with pytest.raises(InputError, match=message) as err:
            reader(p)
        assert str(p) in str(err.value)
    with pytest.raises(InputError, match="file not found"):
        load_step(path=str(tmp_path / "missing.step"))


def test_truncated_real_step_file(tmp_path, geneva):
    save_step(geneva[0], path=str(tmp_path / "g.step"))
    data = (tmp_path / "g.step").read_bytes()
    (tmp_path / "cut.step").write_bytes(data[: len(data) // 3])
    with pytest.raises(InputError, match="cut.step"):
        read_step_assembly(tmp_path / "cut.step")


def _glb_json(path):
    data = Path(path).read_bytes()
    n = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20:20 + n])


def test_glb_round_trip_names_count_colours(tmp_path, geneva):
    model, mesh = geneva
    p = tmp_path / "g.glb"
    assert export_glb(mesh, path=str(p)) is mesh
    scene = trimesh.load(str(p))
    assert isinstance(scene, trimesh.Scene) and len(scene.graph.nodes_geometry) == 4
    js = _glb_json(p)
    assert [n["name"] for n in js["nodes"]] == ["o1.1", "o1.2", "o1.3", "o1.4"]
    assert [n["extras"]["label"] for n in js["nodes"]] == model.labels
    for node, rgb in zip(js["nodes"], model.colors):
        mat = js["materials"][js["meshes"][node["mesh"]]["primitives"][0]["material"]]
        np.testing.assert_allclose(mat["pbrMetallicRoughness"]["baseColorFactor"][:3], rgb, atol=1e-7)
    # glTF is metres, Y-up; loading converts back to Z-up millimetres
    assert np.max(np.abs(scene.bounds)) < 1.0
    back = load(path=str(p))
    assert back.part_names == model.labels
    np.testing.assert_allclose(back.part_colors, model.colors, atol=1e-7)
    np.testing.assert_allclose(back.vertices.min(0), mesh.vertices.min(0), atol=1e-3)
    np.testing.assert_allclose(back.vertices.max(0), mesh.vertices.max(0), atol=1e-3)
    assert len(back.faces) == len(mesh.faces)
    np.testing.assert_array_equal(np.bincount(back.face_part), np.bincount(mesh.face_part))


def test_glb_export_refuses_empty_and_bad_path(tmp_path, geneva):
    mesh = geneva[1]
    with pytest.raises(InputError, match=".glb"):
        export_glb(mesh, path=str(tmp_path / "x.gltf"))
    (tmp_path / "keep.glb").write_bytes(b"x")
    with pytest.raises(InputError, match="exists"):
        export_glb(mesh, path=str(tmp_path / "keep.glb"), overwrite=False)


@pytest.mark.parametrize("ext", ["ply", "stl", "obj", "off", "glb"])
def test_mesh_load_formats(tmp_path, ext):
    tm = trimesh.creation.icosphere(subdivisions=2, radius=2.0)
    p = tmp_path / f"s.{ext}"
    tm.export(str(p))
    mesh = load(path=str(p), units="m" if ext != "glb" else "auto")
    assert len(mesh.faces) == len(tm.faces)
    assert mesh_defects(mesh.vertices, mesh.faces)["boundary_edges"] == 0  # STL soup welded
    r = np.linalg.norm(mesh.vertices, axis=1)
    np.testing.assert_allclose(r, 2000.0, rtol=1e-5)  # metres -> mm
    assert mesh.units == "mm" and mesh.frame == "z_up"
    assert load(path=str(p), units="mm", scale=0.5).vertices.max() == pytest.approx(tm.vertices.max() * 0.5, rel=1e-5)


def test_mesh_load_reports_defects_with_counts(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1], [2, 0, 0]], float)
    f = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [0, 1, 5]])  # edge 0-1 shared by 4 faces; face 3 is flat
    trimesh.Trimesh(v, f, process=False).export(str(tmp_path / "nm.ply"))
    with pytest.raises(InputError, match=r"1 degenerate .* 1 non-manifold edge"):
        load(path=str(tmp_path / "nm.ply"))
    kept = load(path=str(tmp_path / "nm.ply"), allow_defects=True)
    assert len(kept.faces) == 4
    d = mesh_defects(kept.vertices, kept.faces)
    assert d["non_manifold_edges"] == 1 and d["degenerate_faces"] == 1


def test_mesh_load_bad_files(tmp_path):
    (tmp_path / "e.ply").write_bytes(b"")
    with pytest.raises(InputError, match="empty file"):
        load(path=str(tmp_path / "e.ply"))
    (tmp_path / "g.stl").write_bytes(b"\x00garbage" * 3)
    with pytest.raises(InputError, match="g.stl"):
        load(path=str(tmp_path / "g.stl"))
    with pytest.raises(InputError, match="unsupported mesh format"):
        load(path=str(tmp_path / "x.fbx"))
    with pytest.raises(InputError, match="file not found"):
        load(path=str(tmp_path / "nope.obj"))
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    with pytest.raises(InputError, match="NaN"):
        load(path=str(tmp_path / "nan.obj"))
    (tmp_path / "pts.ply").write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                                      "property float z\nend_header\n0 0 0\n")
    with pytest.raises(InputError, match="pts.ply"):
        load(path=str(tmp_path / "pts.ply"))


def test_save_step_detects_lost_labels(tmp_path, geneva, monkeypatch):
    import splatbridge.nodes.cad.step as step

    real = step.read_step_assembly

    def lossy(path):
        m = real(path)
        m.labels[2] = "part_3"
        return m

    monkeypatch.setattr(step, "read_step_assembly", lossy)
    with pytest.raises(NodeError, match="labels lost.*drive_pin"):
        save_step(geneva[0], path=str(tmp_path / "g.step"))
