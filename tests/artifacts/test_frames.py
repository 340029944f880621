"""One wxyz quaternion -> rotation matrix per backend (numpy ``artifacts.frames``, torch
``render.reference``, Warp ``render.kernels``), each checked against the others and against scipy."""

import numpy as np
import pytest
import torch
import warp as wp
from scipy.spatial.transform import Rotation

from splatbridge.artifacts.frames import GL_FROM_CV, quat_wxyz_to_rotmat, rigid_inverse, rotmat_to_quat_wxyz
from splatbridge.nodes.render import kernels
from splatbridge.nodes.render.reference import quat_to_rotmat

ATOL64 = 1e-12  # float64: a few ulp of entries of magnitude <= 1
ATOL32 = 2e-6   # float32 kernels: ~10 ulp of entries of magnitude <= 1


@wp.kernel
def _quat_to_mat_kernel(q: wp.array(dtype=wp.vec4), out: wp.array(dtype=wp.mat33)):
    i = wp.tid()
    out[i] = kernels._quat_to_mat(q[i])


@pytest.fixture(scope="module")
def quats():
    rng = np.random.default_rng(7)
    q = rng.normal(size=(257, 4))
    q[:4] = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]  # identity and the 180° turns
    return q * rng.uniform(0.2, 5.0, (len(q), 1))  # not unit: every backend normalises


def test_numpy_matches_scipy_and_is_a_rotation(quats):
    R = quat_wxyz_to_rotmat(quats)
    want = Rotation.from_quat(quats[:, [1, 2, 3, 0]]).as_matrix()  # scipy is xyzw
    np.testing.assert_allclose(R, want, atol=ATOL64)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=ATOL64)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=ATOL64)
    np.testing.assert_array_equal(quat_wxyz_to_rotmat(quats[5]), R[5])  # one quaternion, same bits


def test_torch_matches_numpy(quats):
    R = quat_wxyz_to_rotmat(quats)
    got = quat_to_rotmat(torch.tensor(quats, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(got, R, atol=ATOL64)


def test_warp_matches_numpy(quats):
    q32 = quats.astype(np.float32)
    out = wp.zeros(len(q32), dtype=wp.mat33, device="cpu")
    wp.launch(_quat_to_mat_kernel, dim=len(q32), inputs=[wp.array(q32, dtype=wp.vec4, device="cpu"), out], device="cpu")
    np.testing.assert_allclose(out.numpy(), quat_wxyz_to_rotmat(q32), atol=ATOL32)


def test_matrix_to_quaternion_round_trip(quats):
    for q in quats[:64]:
        back = rotmat_to_quat_wxyz(quat_wxyz_to_rotmat(q))
        unit = q / np.linalg.norm(q)
        np.testing.assert_allclose(back, unit if unit[0] >= 0 else -unit, atol=ATOL64)


def test_gl_cv_flip_and_rigid_inverse():
    rng = np.random.default_rng(3)
    m = np.eye(4)
    m[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    m[:3, 3] = rng.normal(size=3)
    np.testing.assert_allclose(rigid_inverse(m), np.linalg.inv(m), atol=ATOL64)
    np.testing.assert_array_equal(GL_FROM_CV @ GL_FROM_CV, np.eye(4))  # its own inverse
