"""Frames and camera conventions, in one place: world up-axis names, the OpenCV <-> OpenGL camera flip,
rigid inverses and wxyz quaternion <-> rotation matrix (numpy; the torch and Warp versions are
``quat_to_rotmat`` in nodes/render/reference.py and ``_quat_to_mat`` in nodes/render/kernels.py, tested against this).

Conventions (docs/conventions.md): every artifact records its world frame (``z_up`` for CAD, ``y_up`` for
glTF; both right-handed). ``Cameras.w2c`` is world->camera with OpenCV axes (x right, y down, z forward);
OpenGL camera axes (transforms.json) are x right, y up, z backward: ``c2w_gl = c2w @ GL_FROM_CV``.
Quaternions are (w, x, y, z), rotating local -> world; a rotation matrix's columns are the local axes.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

FRAMES = ("z_up", "y_up")  # right-handed in both cases; CAD is Z-up, glTF is Y-up
GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])  # flips y and z: OpenCV <-> OpenGL camera axes (its own inverse)


def check_frame(frame: str, where: str) -> str:
    if frame not in FRAMES:
        raise InputError(f"{where}: frame must be one of {FRAMES}, got {frame!r}")
    return frame


def rigid_inverse(m: np.ndarray) -> np.ndarray:
    """Inverse of rigid 4x4 transforms (..., 4, 4): [Rᵀ, -Rᵀt]; the rotation part is exact (a transpose)."""
    m = np.asarray(m, np.float64)
    out = np.zeros_like(m)
    rt = np.swapaxes(m[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, m[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rotmat_to_quat_wxyz(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a 3x3 rotation matrix (Shepperd's stable branch choice)."""
    r = np.asarray(r, np.float64)
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    diag = (tr, r[0, 0], r[1, 1], r[2, 2])
    k = int(np.argmax(diag))
    if k == 0:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        q = np.array([0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s])
    elif k == 1:
        s = 2.0 * math.sqrt(max(1.0 + r[0, 0] - r[1, 1] - r[2, 2], 0.0))
        q = np.array([(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s])
    elif k == 2:
        s = 2.0 * math.sqrt(max(1.0 - r[0, 0] + r[1, 1] - r[2, 2], 0.0))
        q = np.array([(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(max(1.0 - r[0, 0] - r[1, 1] + r[2, 2], 0.0))
        q = np.array([(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def quat_wxyz_to_rotmat(q: np.ndarray, *, normalize: bool = True) -> np.ndarray:
    """(..., 4) wxyz quaternions -> (..., 3, 3) float64 rotation matrices (columns: local axes in world).

    normalize: divide by |q| first; False where the caller has checked and normalised q already (COLMAP).
    """
    q = np.asarray(q, np.float64)
    if normalize:
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


__all__ = ["FRAMES", "GL_FROM_CV", "check_frame", "rigid_inverse", "rotmat_to_quat_wxyz", "quat_wxyz_to_rotmat"]
