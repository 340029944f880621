"""sample.curvature: density on curved faces exceeds planes by 1 + k·|κ| (±15 %), exact and mesh curvature."""

import numpy as np
import pytest
import trimesh

from splatbridge.artifacts import Mesh
from splatbridge.nodes.cad import build_template, tessellate
from splatbridge.nodes.sample import curvature_sample, face_curvature
from splatbridge.nodes.sample.surface import face_geometry


def _shaft_like():
    """A cylinder r=5 (side = CAD face 1, caps = planes 0/2) with a box r-independent part: hand cad_faces."""
    cyl = trimesh.creation.cylinder(radius=5.0, height=40.0, sections=96)
    box = trimesh.creation.box((30.0, 30.0, 4.0))
    box.apply_translation((0, 0, -22.0))
    V = np.concatenate([cyl.vertices, box.vertices])
    F = np.concatenate([cyl.faces, box.faces + len(cyl.vertices)])
    nz = np.concatenate([cyl.face_normals[:, 2], box.face_normals[:, 2]])
    # box: one planar CAD face per side (axis index * 2 + sign)
    bn = box.face_normals
    box_side = np.argmax(np.abs(bn), axis=1) * 2 + (bn[np.arange(len(bn)), np.argmax(np.abs(bn), axis=1)] > 0)
    cad_id = np.concatenate([np.where(np.abs(nz[:len(cyl.faces)]) > 0.99, np.where(nz[:len(cyl.faces)] > 0, 0, 2), 1),
                             3 + box_side])
    cad = [{"type": "plane", "part": 0, "params": {}},
           {"type": "cylinder", "part": 0, "params": {"origin": [0, 0, 0], "axis": [0, 0, 1], "radius": 5.0}},
           {"type": "plane", "part": 0, "params": {}}] + [{"type": "plane", "part": 1, "params": {}}] * 6
    part = np.repeat([0, 1], [len(cyl.faces), len(box.faces)])
    return Mesh(V, F, face_part=part, face_cad_id=cad_id, cad_faces=cad, part_names=["shaft", "block"])


def _ratios(mesh, samples, kappa):
    _, areas = face_geometry(mesh)
    types = mesh.face_surface_type
    plane = types == "plane"
    d_plane = np.isin(samples.face_id, np.flatnonzero(plane)).sum() / areas[plane].sum()
    out = []
    for cid in np.unique(mesh.face_cad_id):
        sel = mesh.face_cad_id == cid
        if types[sel][0] == "plane":
            continue
        dens = np.isin(samples.face_id, np.flatnonzero(sel)).sum() / areas[sel].sum()
        expected = 1 + np.average(kappa[sel], weights=areas[sel]) * samples_k
        out.append((dens / d_plane, expected))
    return out


samples_k = 20.0


@pytest.mark.parametrize("source", ["auto", "mesh"])
def test_density_ratio_on_cylinder(source):
    mesh = _shaft_like()
    kappa = face_curvature(mesh, source)
    side = mesh.face_cad_id == 1
    # mesh estimate from corner normals is exact for a cylinder's side: 1/r
    np.testing.assert_allclose(kappa[side], 0.2, rtol=0.02)
    assert np.all(kappa[~side] < 1e-9)
    s = curvature_sample(mesh, n=6000, k=samples_k, source=source, seed=1)
    assert len(s) == 6000
    for ratio, expected in _ratios(mesh, s, kappa):
        assert expected == pytest.approx(5.0, rel=0.02)
        assert ratio == pytest.approx(expected, rel=0.15)


def test_sphere_mesh_curvature():
    tm = trimesh.creation.icosphere(subdivisions=3, radius=2.0)
    kappa = face_curvature(Mesh(tm.vertices, tm.faces), "mesh")
    np.testing.assert_allclose(kappa, 0.5, rtol=0.1)


def test_flanged_shaft_cylinders_and_cone():
    mesh = tessellate(build_template("flanged_shaft"), tolerance=0.1)
    kappa = face_curvature(mesh)
    for i, f in enumerate(mesh.cad_faces):
        if f["type"] == "cylinder":
            np.testing.assert_allclose(kappa[mesh.face_cad_id == i], 1.0 / f["params"]["radius"])
    s = curvature_sample(mesh, n=12000, k=samples_k, seed=2)
    checked = 0
    for ratio, expected in _ratios(mesh, s, kappa):
        assert ratio == pytest.approx(expected, rel=0.15)
        checked += 1
    assert checked >= 4  # 4 cylinder faces + the chamfer cone at least
