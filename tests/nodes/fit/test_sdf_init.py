"""fit.sdf ``init=gaussians``: the SDF pre-fitted to the Gaussians' opacity field starts closer to a
non-spherical part than the analytic sphere does (Chamfer of the extracted surface after one step)."""

import numpy as np
import pytest

from splatbridge.nodes._native import warp as _warp

_warp()

from splatbridge.artifacts import Mesh  # noqa: E402
from splatbridge.nodes.cameras.orbit import orbit  # noqa: E402
from splatbridge.nodes.evaluate.mesh_metrics import compare  # noqa: E402
from splatbridge.nodes.extract.marching_cubes import marching_cubes  # noqa: E402
from splatbridge.nodes.fit.sdf import sdf as fit_sdf_node  # noqa: E402
from splatbridge.nodes.gaussians.initialize import from_samples  # noqa: E402
from splatbridge.nodes.render.mesh_render import render_mesh  # noqa: E402
from splatbridge.nodes.sample.poisson import poisson_disk  # noqa: E402

TINY = dict(rays=128, max_samples=32, n_levels=4, log2_table=12, finest_resolution=64, occupancy_resolution=32,
            hidden=32, volume_resolution=48, threads=1, steps=1, seed=0)


@pytest.fixture(scope="module")
def box_scene():
    import trimesh

    tm = trimesh.creation.box(extents=(40.0, 24.0, 12.0))  # flat: far from any sphere
    mesh = Mesh(np.asarray(tm.vertices), np.asarray(tm.faces))
    cams = orbit(mesh, n_views=8, width=48, height=48)
    g = from_samples(poisson_disk(mesh, n=4000, seed=0))
    return mesh, cams, render_mesh(mesh, cams), g


def _chamfer(vol, mesh):
    m = marching_cubes(vol, keep_components=1)
    return compare(m.vertices, m.faces, mesh.vertices, mesh.faces, n_samples=5000, seed=0,
                   tau_fractions=[0.01])["chamfer_l1_rel"]


def test_gaussians_init_starts_closer_than_the_sphere(box_scene):
    mesh, cams, target, g = box_scene
    c_sphere = _chamfer(fit_sdf_node(target, cams, init="sphere", **TINY), mesh)
    c_gauss = _chamfer(fit_sdf_node(target, cams, g, init="gaussians", init_steps=150, **TINY), mesh)
    # measured (fit.sdf v2): sphere 7.89 %, gaussians 1.72 % of the diagonal (Chamfer-L1, 5000 samples)
    assert c_gauss < 0.5 * c_sphere
    assert c_gauss < 0.025
