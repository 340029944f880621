"""repair.watertight and its checks: manifold3d 3.x (status) and 4.x (ManifoldError) code paths, each auto
stage (surgery, minus failing components, voxel re-meshing), and never a non-watertight result."""

import enum
import sys
import types
import warnings

import numpy as np
import pytest
import trimesh

from splatbridge import NodeError
from splatbridge.artifacts import Mesh
from splatbridge.nodes.repair import watertight as wt
from splatbridge.nodes.repair.checks import edge_counts, manifold_status, non_manifold_vertices, watertight_problems
from splatbridge.nodes.repair.voxel import closest_points, voxel_remesh


def _sphere(sub=3, r=1.0, shift=(0, 0, 0)):
    s = trimesh.creation.icosphere(subdivisions=sub, radius=r)
    s.apply_translation(shift)
    return s


def _holed_sphere(sub=3):
    s = _sphere(sub)
    cut = np.linalg.norm(s.triangles_center - [1, 0, 0], axis=1) < 0.25
    return s, s.faces[~cut]


def _tm(m):
    return trimesh.Trimesh(m.vertices, m.faces, process=False)


# ------------------------------------------------------------------------------------------ manifold3d


def _installed_raises() -> bool:
    import manifold3d

    return hasattr(manifold3d, "ManifoldError")


def test_installed_manifold3d_real_code_path():
    """The installed manifold3d, unfaked: 3.x answers through status(), 4.x raises ManifoldError; either
    way the adapter gives the same names."""
    import manifold3d as m3

    s, holed = _holed_sphere()
    raw = m3.Mesh(vert_properties=s.vertices.astype(np.float32), tri_verts=holed.astype(np.uint32))
    if _installed_raises():  # 4.x
        with pytest.raises(m3.ManifoldError) as e:
            m3.Manifold(raw).status()
        assert e.value.code == m3.Error.NotManifold
    else:  # 3.x
        assert m3.Manifold(raw).status() == m3.Error.NotManifold
    assert manifold_status(s.vertices, holed) == "NotManifold"
    assert manifold_status(s.vertices, s.faces) == "NoError"
    assert manifold_status(s.vertices, np.r_[s.faces, [[0, 1, len(s.vertices) + 5]]]) == "VertexOutOfBounds"
    assert manifold_status(s.vertices, s.faces[:0]) == "Empty"


class _Error(enum.Enum):  # manifold3d.Error's members used here, same names
    NoError = 0
    NotManifold = 2
    VertexOutOfBounds = 3


def _verdict(mesh) -> _Error:
    F = np.asarray(mesh.tri_verts, np.int64)
    if F.max() >= len(mesh.vert_properties):
        return _Error.VertexOutOfBounds
    return _Error.NoError if edge_counts(F) == (0, 0) else _Error.NotManifold


_MESSAGES = {_Error.NotManifold: "Not manifold", _Error.VertexOutOfBounds: "Vertex index out of bounds"}


def _fake_manifold3d(raising: bool, lazy: bool = False) -> types.ModuleType:
    """A stand-in for manifold3d: 3.x (status() returns the error) or 4.x (ManifoldError with .code, raised by
    the constructor, or with ``lazy`` by the first call that evaluates the result), as manifold3d 4.0.0 does:
    ``ManifoldError('Not manifold')``, ``.code == Error.NotManifold``, a subclass of Exception."""
    mod = types.ModuleType("manifold3d")
    mod.Error = _Error

    class Mesh:
        def __init__(self, vert_properties, tri_verts):
            self.vert_properties, self.tri_verts = vert_properties, tri_verts

    if raising:
        class ManifoldError(Exception):
            def __init__(self, message, code):
                super().__init__(message)
                self.code = code

        mod.ManifoldError = ManifoldError

    class Manifold:
        def __init__(self, mesh):
            self._st = _verdict(mesh)
            if raising and not lazy:
                self._check()

        def _check(self):
            if raising and self._st is not _Error.NoError:
                raise mod.ManifoldError(_MESSAGES[self._st], self._st)

        def status(self):
            self._check()
            return self._st

        def is_empty(self):
            self._check()
            return False

    mod.Mesh, mod.Manifold = Mesh, Manifold
    return mod


@pytest.mark.parametrize("raising,lazy", [(False, False), (True, False), (True, True)], ids=["3.x-status", "4.x-raise", "4.x-lazy-raise"])
def test_manifold_adapter_on_each_manifold3d_behaviour(monkeypatch, raising, lazy):
    monkeypatch.setitem(sys.modules, "manifold3d", _fake_manifold3d(raising, lazy))
    s, holed = _holed_sphere(2)
    assert manifold_status(s.vertices, s.faces) == "NoError"
    assert manifold_status(s.vertices, holed) == "NotManifold"
    assert manifold_status(s.vertices, np.r_[s.faces, [[0, 1, 10_000]]]) == "VertexOutOfBounds"
    problems = watertight_problems(s.vertices, holed)
    assert problems[0] == "manifold3d rejects it (status NotManifold)"


def test_manifold_adapter_lets_other_errors_through(monkeypatch):
    fake = _fake_manifold3d(raising=True)

    def boom(self, mesh):
        raise TypeError("bad arguments")

    monkeypatch.setattr(fake.Manifold, "__init__", boom)
    monkeypatch.setitem(sys.modules, "manifold3d", fake)
    s = _sphere(1)
    with pytest.raises(TypeError, match="bad arguments"):  # a bug is not a verdict on the mesh
        manifold_status(s.vertices, s.faces)


def test_watertight_repairs_under_manifold3d_4x_behaviour(monkeypatch):
    """issue 14: with manifold3d 4.x the demo died with `ManifoldError: Not manifold` inside repair.watertight."""
    monkeypatch.setitem(sys.modules, "manifold3d", _fake_manifold3d(raising=True))
    s, holed = _holed_sphere()
    out = wt.watertight(Mesh(s.vertices, holed))
    assert watertight_problems(out.vertices, out.faces) == []
    assert _tm(out).volume == pytest.approx(s.volume, rel=0.02)


# ------------------------------------------------------------------------------------------ checks


def _two_cubes_sharing_a_corner():
    b = trimesh.creation.box()
    V = np.vstack([b.vertices, b.vertices + 1.0])
    F = np.vstack([b.faces, b.faces + 8])
    i = int(np.argmin(np.linalg.norm(b.vertices - 0.5, axis=1)))
    j = 8 + int(np.argmin(np.linalg.norm(b.vertices + 0.5, axis=1)))
    F[F == j] = i
    return V, F, i


def test_watertight_problems_names_each_failed_check():
    b = trimesh.creation.box()
    assert watertight_problems(b.vertices, b.faces) == []
    assert watertight_problems(b.vertices, b.faces[1:]) == [
        "manifold3d rejects it (status NotManifold)",
        "trimesh: not watertight (3 boundary edge(s), 0 edge(s) shared by more than 2 faces)"]
    assert watertight_problems(b.vertices, b.faces[:, ::-1]) == ["trimesh: volume -1 is not positive (the surface faces inward)"]
    F = b.faces.copy()
    F[0] = F[0, ::-1]
    assert watertight_problems(b.vertices, F) == [
        "manifold3d rejects it (status NotManifold)",
        "trimesh: winding is not consistent (neighbouring faces disagree on orientation)"]
    V, F, pinch = _two_cubes_sharing_a_corner()  # manifold3d accepts a pinch point; pymeshlab and we do not
    assert list(non_manifold_vertices(F)) == [pinch]
    assert watertight_problems(V, F) == ["1 non-manifold vertex(es) (faces around them form more than one fan)"]
    assert watertight_problems(b.vertices, b.faces[:0]) == ["the mesh has no faces"]


def test_closest_points_match_trimesh():
    s = _sphere(2)
    P = np.random.default_rng(0).normal(size=(500, 3)) * 1.5
    ref, _, _ = trimesh.proximity.closest_point(s, P)
    assert np.abs(closest_points(s.vertices, s.faces, P) - ref).max() < 1e-12


# ------------------------------------------------------------------------------------------ the node


def test_surgery_path_closes_a_hole_without_warning():
    s, holed = _holed_sphere()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = wt.watertight(Mesh(s.vertices, holed, face_part=np.zeros(len(holed)), part_names=["p"]))
    assert watertight_problems(out.vertices, out.faces) == []
    t = _tm(out)
    assert t.is_watertight and t.is_winding_consistent and t.volume == pytest.approx(s.volume, rel=0.02)


def _sphere_and_stray_triangle():
    s = _sphere(3)
    V = np.vstack([s.vertices, [[3, 0, 0], [3.1, 0, 0], [3, 0.1, 0]]])
    F = np.vstack([s.faces, [[len(s.vertices), len(s.vertices) + 1, len(s.vertices) + 2]]])
    return s, Mesh(V, F)


def test_failing_small_component_is_dropped_and_reported():
    """A lone triangle (as a TSDF leaves) cannot be closed: dropped, with counts in the warning."""
    s, m = _sphere_and_stray_triangle()
    with pytest.warns(UserWarning, match=r"dropped 1 of 2 connected component\(s\) .*: 1 of 1281 faces, 0\.040% of the area"):
        out = wt.watertight(m)
    assert len(out.faces) == len(s.faces) and watertight_problems(out.vertices, out.faces) == []
    assert np.abs(np.linalg.norm(out.vertices, axis=1) - 1).max() < 1e-9  # the sphere itself untouched


def test_no_drop_allowed_fails_naming_the_check():
    _, m = _sphere_and_stray_triangle()
    with pytest.raises(NodeError) as e:
        wt.watertight(m, method="pymeshlab", max_drop_area_fraction=0)
    assert "pymeshlab surgery: manifold3d rejects it (status NotManifold); trimesh: not watertight (3 boundary edge(s)" in str(e.value)


def test_auto_falls_back_to_voxels_when_surgery_fails():
    _, m = _sphere_and_stray_triangle()
    with pytest.warns(UserWarning, match="re-meshed from voxels"):
        out = wt.watertight(m, max_drop_area_fraction=0, voxel_resolution=96)
    assert watertight_problems(out.vertices, out.faces) == []
    t = _tm(out)
    assert t.volume == pytest.approx(4 / 3 * np.pi, rel=0.03)  # the sphere, plus a flat slab from the triangle


def test_voxel_path_gives_the_union_of_overlapping_spheres():
    a, b = _sphere(3), _sphere(3, 1.0, (1.0, 0, 0))
    both = trimesh.util.concatenate([a, b])  # closed pieces that intersect: no valid solid as they are
    out = wt.watertight(Mesh(both.vertices, both.faces), method="voxel", voxel_resolution=128)
    assert watertight_problems(out.vertices, out.faces) == []
    lens = np.pi / 12 * (4 + 1) * (2 - 1) ** 2  # sphere-sphere overlap, r = 1, d = 1
    assert _tm(out).volume == pytest.approx(2 * (4 / 3 * np.pi) - lens, rel=0.03)
    assert len(trimesh.Trimesh(out.vertices, out.faces).split(only_watertight=False)) == 1


def test_voxel_remesh_is_within_a_fraction_of_a_voxel_of_the_surface():
    s = _sphere(4)
    V, F, info = voxel_remesh(s.vertices, s.faces, voxel=2 / 64)
    assert watertight_problems(V, F) == [] and info["solid_fraction"] > 5  # a filled ball, not a shell
    assert np.abs(np.linalg.norm(V, axis=1) - 1).max() < 0.01 * 2 / 64 + 2e-3  # on the icosphere's facets


def test_a_result_failing_any_check_is_never_returned(monkeypatch):
    s, holed = _holed_sphere(2)
    monkeypatch.setattr(wt, "_pymeshlab_path", lambda mesh, k: (s.vertices, holed))
    monkeypatch.setattr(wt, "voxel_remesh", lambda V, F, voxel: (s.vertices, holed, {"voxel": voxel, "solid_fraction": 5.0}))
    with pytest.raises(NodeError) as e:
        wt.watertight(Mesh(s.vertices, holed))
    msg = str(e.value)
    assert "pymeshlab surgery: manifold3d rejects it (status NotManifold); trimesh: not watertight" in msg
    assert "voxel re-meshing at" in msg and msg.count("not watertight") >= 2
