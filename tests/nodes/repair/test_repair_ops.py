"""repair.* ops on meshes with known defects; results checked with trimesh and manifold3d."""

import numpy as np
import pytest
import trimesh

from splatbridge import InputError, NodeError
from splatbridge.artifacts import Mesh
from splatbridge.nodes.repair.cleanup import close_holes, remove_non_manifold, remove_small_components, reorient
from splatbridge.nodes.repair.simplify import simplify
from splatbridge.nodes.repair.watertight import manifold_status, watertight


def _tm(m: Mesh) -> trimesh.Trimesh:
    return trimesh.Trimesh(m.vertices, m.faces, process=False)


def _sphere(sub=3, r=1.0, shift=(0, 0, 0)):
    s = trimesh.creation.icosphere(subdivisions=sub, radius=r)
    s.apply_translation(shift)
    return s


def test_remove_small_components_by_area_fraction():
    big, small = _sphere(3, 1.0), _sphere(1, 0.05, (3, 0, 0))
    both = trimesh.util.concatenate([big, small])
    m = Mesh(both.vertices, both.faces, face_part=np.r_[np.zeros(len(big.faces)), np.ones(len(small.faces))],
             part_names=["big", "small"])
    out = remove_small_components(m, min_area_fraction=0.01)
    assert len(out.faces) == len(big.faces) and np.all(out.face_part == 0)
    assert len(remove_small_components(m, min_area_fraction=0.0).faces) == len(both.faces)


def test_close_holes_restores_a_watertight_sphere():
    s = _sphere(3)
    cut = np.linalg.norm(s.triangles_center - [0, 0, 1], axis=1) < 0.3  # a cap-shaped hole
    holed = Mesh(s.vertices, s.faces[~cut])
    assert not _tm(holed).is_watertight
    out = close_holes(holed)
    t = _tm(out)
    assert t.is_watertight
    assert t.area == pytest.approx(s.area, rel=0.01)


def test_non_manifold_fin_is_removed():
    s = _sphere(2)
    a, b = s.faces[0, :2]
    V = np.vstack([s.vertices, [[2.0, 0, 0]]])
    m = Mesh(V, np.vstack([s.faces, [[a, b, len(V) - 1]]]))
    with pytest.raises(InputError, match="non-manifold"):
        close_holes(m)
    out = remove_non_manifold(m)
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(out.vertices, out.faces.astype(np.int32)))
    assert ms.get_topological_measures()["is_mesh_two_manifold"]


def test_reorient_fixes_flipped_and_inverted_faces():
    s = _sphere(2)
    F = s.faces[:, ::-1].copy()  # inside-out
    rng = np.random.default_rng(0)
    flip = rng.random(len(F)) < 0.2
    F[flip] = F[flip][:, ::-1]
    out = _tm(reorient(Mesh(s.vertices, F)))
    assert out.is_winding_consistent and out.volume == pytest.approx(s.volume, rel=1e-9)


def test_watertight_pymeshlab_path_and_manifold3d_agrees_with_trimesh():
    s = _sphere(3)
    cut = np.linalg.norm(s.triangles_center - [1, 0, 0], axis=1) < 0.25
    m = Mesh(s.vertices, s.faces[~cut], face_part=np.zeros((~cut).sum()), part_names=["p"])
    assert manifold_status(m.vertices, m.faces) != "NoError"
    out = watertight(m)
    assert _tm(out).is_watertight and manifold_status(out.vertices, out.faces) == "NoError"
    assert _tm(out).volume == pytest.approx(s.volume, rel=0.02)


def test_tetwild_boundary_of_two_overlapping_spheres_is_one_closed_surface(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # fTetWild drops a debug STL into the cwd: it must be cleaned up
    a, b = _sphere(2), _sphere(2, 1.0, (1.0, 0, 0))
    both = trimesh.util.concatenate([a, b])  # closed pieces, but they intersect: not a valid solid
    out = watertight(Mesh(both.vertices, both.faces), method="tetwild", tetwild_edge_length=0.05)
    assert manifold_status(out.vertices, out.faces) == "NoError"
    t = _tm(out)
    assert t.is_watertight and t.is_winding_consistent and t.volume > 0
    lens = np.pi / 12 * (4 + 1) * (2 - 1) ** 2  # sphere-sphere overlap, r = 1, d = 1: pi (4r + d)(2r - d)^2 / 12
    union_volume = 2 * (4 / 3 * np.pi) - lens
    assert t.volume == pytest.approx(union_volume, rel=0.05)  # icosphere facets + envelope
    assert list(tmp_path.iterdir()) == []  # nothing left in the working directory


def test_tetwild_tries_again_when_its_boundary_is_non_manifold(monkeypatch):
    """fTetWild is not deterministic; a boundary with an edge of 4 faces (two spheres touching at an edge-like
    seam, here two tetrahedra sharing one edge) is retried, and the error after the last try lists every try."""
    from splatbridge.nodes.repair import watertight as wt

    good = _sphere(2)
    # two closed tetrahedra sharing the edge (0, 1): 4 faces on that edge, watertight otherwise
    V = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3], [0, 1, 4], [0, 5, 1], [0, 4, 5], [1, 5, 4]])
    assert wt.watertight_problems(V, F)  # the test's bad boundary really is rejected
    calls = []

    def fake(V_in, F_in, eps, edge):
        calls.append(1)
        return (V, F) if len(calls) == 1 else (good.vertices, good.faces)

    monkeypatch.setattr(wt, "tet_boundary", fake)
    with pytest.warns(UserWarning, match="try 2"):
        out = watertight(Mesh(good.vertices, good.faces), method="tetwild")
    assert len(calls) == 2 and len(out.faces) == len(good.faces) and _tm(out).is_watertight
    calls.clear()
    monkeypatch.setattr(wt, "tet_boundary", lambda *a: (calls.append(1), (V, F))[1])
    with pytest.raises(NodeError, match=r"try 1\).*try 2\).*try 3\)"):
        watertight(Mesh(good.vertices, good.faces), method="tetwild")
    assert len(calls) == wt.TETWILD_TRIES == 3


def test_simplify_reaches_the_budget_and_stays_close():
    s = _sphere(4)
    m = Mesh(s.vertices, s.faces)
    out = simplify(m, target_faces=1000)
    assert len(out.faces) <= 1000
    r = np.linalg.norm(out.vertices, axis=1)
    assert np.abs(r - 1).max() < 0.02
    assert _tm(out).is_watertight


def test_empty_inputs_and_empty_results_raise():
    with pytest.raises(InputError, match="no faces"):
        simplify(Mesh(np.zeros((0, 3)), np.zeros((0, 3))))
    from splatbridge.nodes.repair.meshset import like

    s = _sphere(1)
    with pytest.raises(NodeError, match="removed every face"):
        like(Mesh(s.vertices, s.faces), s.vertices, np.zeros((0, 3), np.int64), "repair.test")
