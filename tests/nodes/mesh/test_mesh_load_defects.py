"""mesh.load never drops or keeps a defect silently: an InputError with counts, or with allow_defects a
MeshReadWarning with the same counts (issue 14: an OBJ face of two indices loaded as a smaller mesh)."""

import warnings

import numpy as np
import pytest
import trimesh

from splatbridge import InputError
from splatbridge.nodes.mesh.io import MeshReadWarning, load, mesh_defects

TETRA_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def _quiet_load(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean file loads without any warning
        return load(**kw)


def test_clean_obj_loads_without_warning(tmp_path):
    (tmp_path / "t.obj").write_text(TETRA_OBJ)
    m = _quiet_load(path=str(tmp_path / "t.obj"))
    assert len(m.faces) == 4 and mesh_defects(m.vertices, m.faces)["duplicate_faces"] == 0


def test_obj_face_with_two_indices_is_an_error_naming_the_line(tmp_path):
    p = tmp_path / "short.obj"
    p.write_text(TETRA_OBJ + "f 1 2\nf 3\n")  # lines 9 and 10
    with pytest.raises(InputError, match=r"short\.obj: 2 face\(s\) with fewer than 3 vertex indices \(line 9, 10\)"):
        load(path=str(p))
    with pytest.warns(MeshReadWarning, match=r"dropped 2 face\(s\) with fewer than 3 vertex indices \(line 9, 10\)"):
        m = load(path=str(p), allow_defects=True)
    assert len(m.faces) == 4


def test_ply_face_with_two_indices_is_named_not_called_truncation(tmp_path):
    p = tmp_path / "short.ply"
    p.write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
                 "element face 5\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
                 "3 0 2 1\n3 0 1 3\n2 0 1\n3 0 3 2\n3 1 2 3\n")
    with pytest.raises(InputError, match=r"1 face\(s\) with fewer than 3 vertex indices \(face 3\)"):
        load(path=str(p))
    with pytest.warns(MeshReadWarning, match=r"dropped 1 face\(s\) with fewer than 3 vertex indices"):
        assert len(load(path=str(p), allow_defects=True).faces) == 4


def test_nan_vertices_are_dropped_with_their_faces_only_when_allowed(tmp_path):
    p = tmp_path / "nan.obj"
    p.write_text(TETRA_OBJ.replace("v 0 0 1", "v 0 0 1\nv nan 0 0") + "f 1 2 5\nf 2 3 5\n")
    with pytest.raises(InputError, match=r"1 vertex\(es\) with NaN or inf coordinates and the 2 face\(s\) using them"):
        load(path=str(p))
    with pytest.warns(MeshReadWarning, match=r"dropped 1 vertex\(es\) with NaN or inf coordinates and the 2 face\(s\)"):
        m = load(path=str(p), allow_defects=True)
    assert m.vertices.shape == (4, 3) and len(m.faces) == 4 and np.isfinite(m.vertices).all()
    assert mesh_defects(m.vertices, m.faces)["boundary_edges"] == 0  # the tetrahedron, intact


def test_duplicate_faces_are_counted_and_kept_only_when_allowed(tmp_path):
    p = tmp_path / "dup.obj"
    p.write_text(TETRA_OBJ + "f 1 3 2\nf 2 1 3\n")  # the same triangle twice more, once rewound
    with pytest.raises(InputError, match=r"2 duplicate face\(s\)"):
        load(path=str(p))
    with pytest.warns(MeshReadWarning, match=r"kept as is \(allow_defects\): .*2 duplicate face\(s\) .* of 6 faces"):
        m = load(path=str(p), allow_defects=True)
    assert len(m.faces) == 6 and mesh_defects(m.vertices, m.faces)["duplicate_faces"] == 2


def test_scene_nodes_without_triangles_are_reported(tmp_path):
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(), node_name="box")
    scene.add_geometry(trimesh.PointCloud(np.random.default_rng(0).random((5, 3))), node_name="dots")
    p = tmp_path / "s.glb"
    scene.export(str(p))
    with pytest.warns(MeshReadWarning, match=r"skipped 1 scene node\(s\) holding no triangle mesh: dots \(PointCloud\)"):
        m = load(path=str(p))
    assert m.part_names == ["box"] and len(m.faces) == 12
