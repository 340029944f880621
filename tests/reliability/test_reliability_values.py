"""NaN/inf and degenerate geometry: Gaussians, 3DGS PLYs holding NaN, meshes with zero-area faces or
non-manifold edges through mesh.load, and ops that need a clean mesh given one with no usable faces."""

import numpy as np
import pytest
import trimesh
from plyfile import PlyData, PlyElement

from _corrupt import expect_error
from splatbridge.artifacts import Gaussians, Mesh
from splatbridge.errors import InputError, NodeError
from splatbridge.nodes.mesh.io import load as mesh_load
from splatbridge.nodes.gaussians.ply import load_ply


def _arrays(n=20):
    rng = np.random.default_rng(2)
    return dict(means=rng.normal(size=(n, 3)), log_scales=rng.normal(size=(n, 3)) - 3,
                quats=rng.normal(size=(n, 4)), logit_opacities=rng.normal(size=n), sh=rng.normal(size=(n, 1, 3)))


@pytest.mark.parametrize("field", ["means", "log_scales", "quats", "logit_opacities", "sh"])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_gaussians_reject_non_finite(field, value):
    a = _arrays()
    a[field] = a[field].copy()
    a[field].reshape(20, -1)[[3, 7], 0] = value
    with pytest.raises(InputError) as ei:
        Gaussians(**a)
    assert f"'{field}' has 2 row(s) with NaN or inf" in str(ei.value)


def test_gaussians_reject_zero_quaternions():
    a = _arrays()
    a["quats"][[0, 5, 9]] = 0.0
    with pytest.raises(InputError, match="3 quaternion"):
        Gaussians(**a)


def _write_raw_3dgs_ply(path, a):
    """A 3DGS PLY written with plyfile directly (bypassing the artifact's validation)."""
    n = len(a["means"])
    names = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
             "rot_0", "rot_1", "rot_2", "rot_3"]
    cols = np.concatenate([a["means"], a["sh"][:, 0], a["logit_opacities"][:, None], a["log_scales"], a["quats"]], 1)
    rec = np.empty(n, [(k, "f4") for k in names])
    for i, k in enumerate(names):
        rec[k] = cols[:, i]
    PlyData([PlyElement.describe(rec, "vertex")]).write(str(path))


@pytest.mark.parametrize("field,value,words", [("means", np.nan, "position"), ("sh", np.inf, "sh"),
                                               ("log_scales", -np.inf, "scale"), ("logit_opacities", np.nan, "opacity"),
                                               ("quats", np.nan, "rotation"), ("quats", 0.0, "quaternion")])
def test_3dgs_ply_holding_nan_inf_or_zero_quats(tmp_path, field, value, words):
    a = _arrays()
    a[field].reshape(20, -1)[4] = value
    p = tmp_path / "bad.ply"
    _write_raw_3dgs_ply(p, a)
    expect_error(lambda: load_ply(path=str(p)), p, words, types=(InputError,))


def test_valid_raw_3dgs_ply_loads(tmp_path):
    a = _arrays()
    p = tmp_path / "ok.ply"
    _write_raw_3dgs_ply(p, a)
    g = load_ply(path=str(p))
    np.testing.assert_allclose(g.means, a["means"], rtol=1e-6)


# ---------------------------------------------------------------------------------------- meshes


def _tetra():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return v, f


def _write_obj(path, v, f):
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")


def test_mesh_artifact_rejects_nan():
    v, f = _tetra()
    v[2, 1] = np.nan
    with pytest.raises(InputError, match="'vertices' has 1 row"):
        Mesh(v, f)


@pytest.mark.parametrize("fmt", ["ply", "stl", "off"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_mesh_load_nan_inf_vertices(tmp_path, bad, fmt):
    v, f = _tetra()
    v[1, 0] = bad
    p = tmp_path / f"m.{fmt}"
    trimesh.Trimesh(v, f, process=False).export(p)
    expect_error(lambda: mesh_load(path=str(p)), p, "NaN or inf", types=(InputError,))


def test_mesh_load_nan_text_in_obj(tmp_path):
    v, f = _tetra()
    p = tmp_path / "m.obj"
    _write_obj(p, v, f)
    p.write_text(p.read_text().replace("v 1.0 0.0 0.0", "v nan 0.0 0.0"))
    expect_error(lambda: mesh_load(path=str(p)), p, types=(InputError,))


def test_mesh_load_degenerate_and_non_manifold_counts(tmp_path):
    v, f = _tetra()
    v = np.vstack([v, [[2, 0, 0], [3, 0, 0], [0, 5, 5]]])      # 4, 5, 6
    f = np.vstack([f, [[1, 4, 5]],                              # collinear: zero area
                   [[0, 1, 1]],                                 # repeated index
                   [[0, 1, 6]]])                                # a third face on edge 0-1: non-manifold
    p = tmp_path / "m.ply"
    trimesh.Trimesh(v, f, process=False).export(p)
    msg = expect_error(lambda: mesh_load(path=str(p)), p, types=(InputError,))
    assert "2 degenerate" in msg and "1 non-manifold edge" in msg and "of 7 faces" in msg and "allow_defects" in msg
    m = mesh_load(path=str(p), allow_defects=True)  # passes unchanged for a repair node
    np.testing.assert_array_equal(m.faces, f)
    np.testing.assert_allclose(m.vertices, v)


def test_mesh_load_all_degenerate_stl(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], float)
    f = np.array([[0, 1, 2], [1, 2, 3]])
    p = tmp_path / "flat.stl"
    trimesh.Trimesh(v, f, process=False).export(p)
    expect_error(lambda: mesh_load(path=str(p)), p, "2 degenerate", types=(InputError,))


def test_mesh_load_no_faces(tmp_path):
    p = tmp_path / "pts.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    expect_error(lambda: mesh_load(path=str(p)), p, types=(InputError,))


# ---------------------------------------------------------- downstream ops that need a clean mesh


def _degenerate_mesh():
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], float)
    return Mesh(v, np.array([[0, 1, 2], [0, 0, 3]]))


def _faceless_mesh():
    return Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float), np.zeros((0, 3), np.int64))


def _cams():
    from splatbridge.nodes.cameras.orbit import orbit

    return orbit(Mesh(*_tetra()), n_views=2, width=16, height=16)


def _poisson(m):
    from splatbridge.nodes.sample.poisson import poisson_disk

    return poisson_disk(m, n=50)


def _render(m):
    from splatbridge.nodes.render.mesh_render import render_mesh

    return render_mesh(m, _cams(), threads=1)


def _evaluate(m):
    from splatbridge.nodes.evaluate.mesh_metrics import evaluate_mesh

    return evaluate_mesh(m, Mesh(*_tetra()), n_samples=200, quality=False)


def _evaluate_ref(m):
    from splatbridge.nodes.evaluate.mesh_metrics import evaluate_mesh

    return evaluate_mesh(Mesh(*_tetra()), m, n_samples=200, quality=False)


OPS = {"sample.poisson_disk": _poisson, "render.mesh": _render, "evaluate.mesh(pred)": _evaluate,
       "evaluate.mesh(reference)": _evaluate_ref}


@pytest.mark.parametrize("mesh", ["all_degenerate", "no_faces"])
@pytest.mark.parametrize("op", list(OPS))
def test_ops_refuse_meshes_without_area(op, mesh):
    m = _degenerate_mesh() if mesh == "all_degenerate" else _faceless_mesh()
    with pytest.raises(Exception) as ei:
        OPS[op](m)
    msg = str(ei.value)
    assert isinstance(ei.value, (InputError, NodeError)), f"{type(ei.value).__name__}: {msg}"
    assert msg.startswith(op.split("(")[0] + ":") and len(msg) < 1000, msg
    assert ("zero" in msg and "area" in msg) if mesh == "all_degenerate" else "no faces" in msg, msg
