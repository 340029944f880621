"""fit.sdf end to end on a ray-cast sphere: radius within 0.5 %, and the same bytes for the same seed."""

import numpy as np
import pytest

from splatbridge.nodes._native import warp as _warp

_warp()

from splatbridge.artifacts import Mesh  # noqa: E402
from splatbridge.nodes.cameras.orbit import orbit  # noqa: E402
from splatbridge.nodes.extract.marching_cubes import marching_cubes  # noqa: E402
from splatbridge.nodes.fit.sdf import sdf as fit_sdf_node  # noqa: E402
from splatbridge.nodes.render.mesh_render import render_mesh  # noqa: E402

RADIUS = 20.0
# small enough for CI: 8 views of 48², a 4-level grid
TINY = dict(rays=256, max_samples=32, n_levels=4, log2_table=14, finest_resolution=64, occupancy_resolution=32,
            hidden=32, hull_steps=100, volume_resolution=64, threads=2)


@pytest.fixture(scope="module")
def sphere_views():
    import trimesh

    tm = trimesh.creation.icosphere(subdivisions=5, radius=RADIUS)
    mesh = Mesh(np.asarray(tm.vertices), np.asarray(tm.faces))
    cams = orbit(mesh, n_views=8, width=48, height=48)
    return mesh, cams, render_mesh(mesh, cams)


@pytest.mark.slow
def test_sphere_radius_error_below_half_percent(sphere_views):
    _, cams, target = sphere_views
    # 1 thread: results depend on the thread count, and one thread costs the least CPU on a shared machine.
    # Measured (fit.sdf v3, seeds 0 / 1): mesh mean radius -0.11 / -0.09 %, spread (std) 0.41 / 0.45 %
    # (v2, no surface loss: +0.02 / +0.14 %, std 1.2 %; v1, band too wide for max_samples: +1.9 %, std 3.2 %).
    vol = fit_sdf_node(target, cams, steps=200, seed=0, **dict(TINY, threads=1))
    assert vol.quantity == "sdf" and vol.values.shape == (64, 64, 64)
    m = marching_cubes(vol, keep_components=1)
    # the radius is measured on the extracted mesh (vertices of extract.marching_cubes at 64³), not on rays
    r = np.linalg.norm(m.vertices, axis=1)  # the icosphere is centred at the origin
    # icosphere level 5: its vertices at R, face centres at R(1 - 1.2e-4); reference radius R
    assert abs(r.mean() - RADIUS) / RADIUS < 0.005
    assert r.std() / RADIUS < 0.01
    # the SDF is a distance: |grad| ~ 1 near the surface (finite differences of the output grid)
    gx, gy, gz = np.gradient(vol.values, vol.voxel_size)
    near = np.abs(vol.values) < 2 * vol.voxel_size
    assert abs(np.median(np.sqrt(gx ** 2 + gy ** 2 + gz ** 2)[near]) - 1.0) < 0.1


def test_same_seed_same_bytes(sphere_views):
    _, cams, target = sphere_views
    kw = dict(TINY, volume_resolution=32, hull_steps=5, occupancy_every=4)
    a = fit_sdf_node(target, cams, steps=12, seed=3, **kw)
    b = fit_sdf_node(target, cams, steps=12, seed=3, **kw)
    c = fit_sdf_node(target, cams, steps=12, seed=4, **kw)
    assert a.values.tobytes() == b.values.tobytes()
    assert a.values.tobytes() != c.values.tobytes()


def test_cameras_from_target_and_clear_errors(sphere_views):
    from splatbridge import InputError

    _, cams, target = sphere_views
    with pytest.raises(InputError, match="fit.sdf: cameras has 7 views, target has 8"):
        fit_sdf_node(target, type(cams)(cams.w2c[:7], cams.fx[:7], cams.fy[:7], cams.cx[:7], cams.cy[:7],
                                         cams.width, cams.height), steps=1, **TINY)
    with pytest.raises(InputError, match="init='gaussians' needs the 'gaussians' input"):
        fit_sdf_node(target, steps=1, init="gaussians", **TINY)
