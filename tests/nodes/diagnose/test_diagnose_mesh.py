"""Mesh checks (holes, non-manifold edges, fragments, faceting) on constructed clean and bad meshes."""

import numpy as np
import pytest
import trimesh

from diag_cases import sphere_mesh, to_mesh
from splatbridge.artifacts import Mesh
from splatbridge.nodes.diagnose import nodes as D

ICO = trimesh.creation.icosphere(subdivisions=3, radius=10)


def _fired(m, check):
    return m.values[f"{check}.fired"]


def test_clean_sphere_is_quiet():
    m = D.diagnose_mesh(sphere_mesh())
    assert m.values["n_symptoms"] == 0 and m.notes == []
    assert m.values["holes.n_loops"] == 0 and m.values["non_manifold.n_non_manifold_edges"] == 0


def test_holes_count_loops_and_length():
    # remove two faces far apart: two boundary loops, each the perimeter of the removed triangle
    far = int(np.argmax(np.linalg.norm(ICO.triangles_center - ICO.triangles_center[0], axis=1)))
    keep = np.ones(len(ICO.faces), bool)
    keep[[0, far]] = False
    m = D.holes(Mesh(ICO.vertices, ICO.faces[keep]))
    assert _fired(m, "holes") and m.values["holes.n_loops"] == 2 and m.values["holes.n_boundary_edges"] == 6
    tri = ICO.triangles[[0, far]]
    perim = sum(np.linalg.norm(t[[1, 2, 0]] - t, axis=1).sum() for t in tri)
    diag = np.linalg.norm(ICO.extents)
    assert m.values["holes.boundary_length_rel"] == pytest.approx(perim / diag, rel=1e-9)
    assert "## Diagnosis: Holes in the mesh" in m.notes[0]


def test_duplicated_seam_vertices_are_not_holes():
    """A per-face tessellation duplicates vertices on seams; welding must make it closed again."""
    box = trimesh.creation.box()
    v = box.vertices[box.faces].reshape(-1, 3)  # every triangle has its own three vertices
    f = np.arange(len(v)).reshape(-1, 3)
    m = D.holes(Mesh(v, f))
    assert not _fired(m, "holes")


def test_non_manifold_fin():
    e = ICO.edges_unique[0]
    v = np.vstack([ICO.vertices, [[0, 0, 25.0]]])
    f = np.vstack([ICO.faces, [[e[0], e[1], len(ICO.vertices)]]])
    m = D.non_manifold(Mesh(v, f))
    assert _fired(m, "non_manifold") and m.values["non_manifold.n_non_manifold_edges"] == 1
    assert not _fired(D.non_manifold(sphere_mesh()), "non_manifold")


def test_fragments():
    small = trimesh.creation.icosphere(subdivisions=1, radius=0.5)
    small.apply_translation([30, 0, 0])
    m = D.mesh_fragments(to_mesh(trimesh.util.concatenate([ICO, small])))
    assert _fired(m, "mesh_fragments") and m.values["mesh_fragments.n_fragments"] == 1
    assert m.values["mesh_fragments.fragment_area_fraction"] == pytest.approx(small.area / (small.area + ICO.area), rel=1e-9)
    # the same small sphere as its own part is a part, not a fragment
    both = trimesh.util.concatenate([ICO, small])
    part = np.r_[np.zeros(len(ICO.faces)), np.ones(len(small.faces))].astype(np.int32)
    m2 = D.mesh_fragments(Mesh(both.vertices, both.faces, face_part=part, part_names=["body", "pin"]))
    assert not _fired(m2, "mesh_fragments")


def _cad_cylinder(sections: int, radius: float = 5.0) -> Mesh:
    cyl = trimesh.creation.cylinder(radius=radius, height=10, sections=sections)
    side = np.abs(cyl.face_normals[:, 2]) < 0.5
    cad_id = np.where(side, 0, np.where(cyl.face_normals[:, 2] > 0, 1, 2))
    faces = [{"type": "cylinder", "part": 0, "params": {"origin": [0, 0, 0], "axis": [0, 0, 1], "radius": radius}},
             {"type": "plane", "part": 0, "params": {}}, {"type": "plane", "part": 0, "params": {}}]
    return Mesh(cyl.vertices, cyl.faces, face_cad_id=cad_id, cad_faces=faces)


@pytest.mark.parametrize("sections, fires", [(12, True), (24, True), (48, False), (128, False)])
def test_faceting_measures_the_segment_angle(sections, fires):
    m = D.faceting(_cad_cylinder(sections))
    assert m.values["faceting.facet_angle_p95_deg"] == pytest.approx(360.0 / sections, abs=1e-6)
    assert m.values["faceting.sagitta_rel_radius"] == pytest.approx(1 - np.cos(np.pi / sections), rel=1e-6)
    assert _fired(m, "faceting") is fires


def test_faceting_on_a_sphere_face():
    ico = trimesh.creation.icosphere(subdivisions=1, radius=3)  # coarse: ~32° between neighbours
    mesh = Mesh(ico.vertices, ico.faces, face_cad_id=np.zeros(len(ico.faces), np.int32),
                cad_faces=[{"type": "sphere", "part": 0, "params": {"center": [0, 0, 0], "radius": 3}}])
    assert _fired(D.faceting(mesh), "faceting")
    fine = trimesh.creation.icosphere(subdivisions=4, radius=3)
    mesh = Mesh(fine.vertices, fine.faces, face_cad_id=np.zeros(len(fine.faces), np.int32),
                cad_faces=[{"type": "sphere", "part": 0, "params": {"center": [0, 0, 0], "radius": 3}}])
    assert not _fired(D.faceting(mesh), "faceting")


def test_faceting_without_cad_faces_is_not_applicable():
    m = D.faceting(sphere_mesh())
    assert not _fired(m, "faceting") and m.tables["checks"][0]["applicable"] is False


def _pymeshlab_measures(mesh: Mesh) -> dict:
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(mesh.vertices, mesh.faces))
    return ms.get_topological_measures()


def test_topology_agrees_with_pymeshlab():
    rng = np.random.default_rng(0)
    # 4 holes from removed faces that share no vertex
    chosen, used = [], set()
    for f in rng.permutation(len(ICO.faces)):
        if used.isdisjoint(ICO.faces[f]) and not any(
                used & set(ICO.faces[g]) for g in ICO.face_adjacency[np.any(ICO.face_adjacency == f, 1)].ravel()):
            chosen.append(f)
            used |= set(ICO.faces[f])
        if len(chosen) == 4:
            break
    keep = np.ones(len(ICO.faces), bool)
    keep[chosen] = False
    holed = Mesh(ICO.vertices, ICO.faces[keep])
    ref = _pymeshlab_measures(holed)
    ours = D.diagnose_mesh(holed).values
    assert ours["holes.n_loops"] == ref["number_holes"] == 4
    assert ours["holes.n_boundary_edges"] == ref["boundary_edges"]
    assert ours["mesh_fragments.n_components"] == ref["connected_components_number"] == 1
    e = ICO.edges_unique[5]
    fin = Mesh(np.vstack([ICO.vertices, [[0, 0, 25.0]]]), np.vstack([ICO.faces, [[e[0], e[1], len(ICO.vertices)]]]))
    # reference: trimesh's per-face edges, counted independently (pymeshlab's non_two_manifold_edges for this
    # fin varied with what ran earlier in the same worker process: 1 alone, 3 after other pymeshlab tests)
    tm = trimesh.Trimesh(fin.vertices, fin.faces, process=False)
    _, counts = np.unique(np.sort(tm.edges, axis=1), axis=0, return_counts=True)
    assert D.non_manifold(fin).values["non_manifold.n_non_manifold_edges"] == int((counts > 2).sum()) == 1
