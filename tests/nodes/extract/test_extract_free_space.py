"""TSDF fusion's free-space bound (``free_space_voxels``, issue 20): a view that sees through the surface
(its depth lands on the far side) carves the inside of a solid sphere under the unbounded rule and leaves a
second shell one truncation inside; bounded to 2 voxels in front of each depth sample, it does not."""

import numpy as np
import pytest
import trimesh

import extract_testkit as K
from splatbridge.nodes.extract import fusion
from splatbridge.nodes.extract.views import intrinsics_of


def _far_depth(cams, i: int, radius: float = 1.0) -> np.ndarray:
    """(H, W) camera-z of the ray's exit from the sphere |x| = radius at the origin (0 where it misses)."""
    fx, fy, cx, cy = intrinsics_of(cams)[i]
    H, W = cams.height, cams.width
    py, px = np.mgrid[0:H, 0:W]
    d_cam = np.stack([(px + 0.5 - cx) / fx, (py + 0.5 - cy) / fy, np.ones((H, W))], -1)  # z = 1: t is camera z
    c2w = np.linalg.inv(cams.w2c[i])
    D, eye = d_cam @ c2w[:3, :3].T, c2w[:3, 3]
    a, b, c = (D * D).sum(-1), 2 * (D @ eye), eye @ eye - radius**2
    disc = b * b - 4 * a * c
    return np.where(disc > 0, (-b + np.sqrt(np.maximum(disc, 0))) / (2 * a), 0.0).astype(np.float32)


@pytest.fixture(scope="module")
def see_through():
    tm = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    cams = K.orbit_cameras(np.zeros(3), 3.0, n_views=12, size=64, fov_deg=50.0)
    depth = K.raycast_depth(tm, cams).astype(np.float32)
    far = _far_depth(cams, 0)
    H, W = far.shape
    py, px = np.mgrid[0:H, 0:W]
    patch = (np.hypot(px + 0.5 - W / 2, py + 0.5 - H / 2) < W / 6) & (depth[0] > 0)
    depth[0][patch] = far[patch]  # view 0 sees through a disc of the sphere's front onto its back
    return cams, depth


@pytest.mark.parametrize("free_space_voxels", [None, 2.0])
def test_see_through_view_carves_inside_only_without_the_bound(see_through, free_space_voxels):
    cams, depth = see_through
    voxel = 2.0 / 64
    vol = fusion.integrate(depth, cams.w2c, intrinsics_of(cams), bbox_min=[-1] * 3, bbox_max=[1] * 3,
                           voxel_size=voxel, free_space_voxels=free_space_voxels)
    V, _ = fusion.extract_surface(vol)
    r = np.linalg.norm(V, axis=1)
    inner = (r < 1.0 - 3 * voxel).mean()  # surface more than 3 voxels inside the sphere
    assert abs(np.median(r) - 1.0) < 0.5 * voxel
    if free_space_voxels is None:
        assert inner > 0.01  # the second shell, one truncation (5 voxels) inside the see-through disc
        assert np.percentile(r, 1) < 1.0 - 4 * voxel
    else:
        assert inner == 0.0
        assert np.percentile(r, 1) > 1.0 - 1.0 * voxel
