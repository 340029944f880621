"""extract.marching_cubes against analytic volumes: radius, enclosed volume, orientation, resampling, errors."""

import numpy as np
import pytest

from splatbridge import InputError, NodeError
from splatbridge.artifacts import Volume
from splatbridge.nodes.extract.marching_cubes import marching_cubes


def _sphere_volume(n=48, r=10.0, half=14.0, quantity="sdf"):
    g = np.linspace(-half, half, n)
    X = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1) + np.array([1.0, -2.0, 3.0])
    d = np.linalg.norm(X - np.array([1.0, -2.0, 3.0]), axis=-1) - r
    values = d if quantity == "sdf" else np.exp(-np.maximum(d, -5) / 2.0)  # density: high inside
    return Volume(values.astype(np.float32), np.array([1.0 - half, -2.0 - half, 3.0 - half]), 2 * half / (n - 1),
                  None, quantity)


def _enclosed(V, F):
    return np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6.0


@pytest.mark.parametrize("quantity", ["sdf", "density"])
def test_sphere_radius_and_orientation(quantity):
    vol = _sphere_volume(quantity=quantity)
    level = None if quantity == "sdf" else float(np.exp(0.0))  # the r = 10 shell of the density
    m = marching_cubes(vol, level=level)
    r = np.linalg.norm(m.vertices - np.array([1.0, -2.0, 3.0]), axis=1)
    voxel = vol.voxel_size
    assert abs(r.mean() - 10.0) < 0.02 * voxel * 10 and r.std() < 0.1 * voxel
    # counter-clockwise from outside: positive enclosed volume close to 4/3 pi r^3
    assert _enclosed(m.vertices, m.faces) == pytest.approx(4 / 3 * np.pi * 1000, rel=0.01)


def test_resolution_resamples_the_grid():
    vol = _sphere_volume(n=32)
    coarse = marching_cubes(vol)
    fine = marching_cubes(vol, resolution=96)
    assert len(fine.faces) > 4 * len(coarse.faces)
    r = np.linalg.norm(fine.vertices - np.array([1.0, -2.0, 3.0]), axis=1)
    assert abs(r.mean() - 10.0) < 0.05  # trilinear resampling of a smooth SDF stays on the sphere
    assert _enclosed(fine.vertices, fine.faces) > 0


def test_keep_components():
    n, half = 48, 14.0
    g = np.linspace(-half, half, n)
    X = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1)
    d = np.minimum(np.linalg.norm(X - [-6, 0, 0], axis=-1) - 5, np.linalg.norm(X - [8, 0, 0], axis=-1) - 3)
    vol = Volume(d.astype(np.float32), np.full(3, -half), 2 * half / (n - 1), None, "sdf")
    both = marching_cubes(vol)
    one = marching_cubes(vol, keep_components=1)
    assert len(one.faces) < len(both.faces)
    assert np.all(one.vertices[:, 0] < 0)  # the larger sphere is kept


def test_bad_volumes_name_the_problem():
    vol = _sphere_volume(n=16)
    vol.values[3, 3, 3] = np.nan
    with pytest.raises(InputError, match="extract.marching_cubes: volume has 1 NaN"):
        marching_cubes(vol)
    flat = Volume(np.ones((8, 8, 8), np.float32), np.zeros(3), 1.0, None, "sdf")
    with pytest.raises(NodeError, match="no zero crossing"):
        marching_cubes(flat)
