"""Rotations and local frames: wxyz quaternions <-> matrices, tangent frames [t1, t2, n] on surfaces.

Quaternions are wxyz, unit length, rotating local -> world (docs/conventions.md); a rotation matrix's
columns are the local axes in world coordinates, so a Gaussian's third column is its normal axis.
"""

from __future__ import annotations

import numpy as np

from splatbridge.artifacts.frames import quat_wxyz_to_rotmat


def quats_to_matrices(q: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz (normalised here) -> (N, 3, 3) float64 rotation matrices (``artifacts.frames``)."""
    return quat_wxyz_to_rotmat(q)


def matrices_to_quats(R: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices -> (N, 4) float64 unit wxyz quaternions with w ≥ 0.

    Shepperd's method: uses the largest of the four diagonal combinations, so it is stable for every
    rotation (no division by a small w near 180°).
    """
    R = np.asarray(R, np.float64)
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([tr, m00, m11, m22], 1)
    k = np.argmax(cand, axis=1)
    q = np.empty((len(R), 4))
    s = np.sqrt(np.maximum(1.0 + 2.0 * cand[np.arange(len(R)), k] - tr, 1e-300)) * 2.0  # 4·|component|
    i0, i1, i2, i3 = (k == 0), (k == 1), (k == 2), (k == 3)
    # k = 0: w largest
    q[i0] = np.stack([0.25 * s[i0], (R[i0, 2, 1] - R[i0, 1, 2]) / s[i0], (R[i0, 0, 2] - R[i0, 2, 0]) / s[i0],
                      (R[i0, 1, 0] - R[i0, 0, 1]) / s[i0]], 1)
    q[i1] = np.stack([(R[i1, 2, 1] - R[i1, 1, 2]) / s[i1], 0.25 * s[i1], (R[i1, 0, 1] + R[i1, 1, 0]) / s[i1],
                      (R[i1, 0, 2] + R[i1, 2, 0]) / s[i1]], 1)
    q[i2] = np.stack([(R[i2, 0, 2] - R[i2, 2, 0]) / s[i2], (R[i2, 0, 1] + R[i2, 1, 0]) / s[i2], 0.25 * s[i2],
                      (R[i2, 1, 2] + R[i2, 2, 1]) / s[i2]], 1)
    q[i3] = np.stack([(R[i3, 1, 0] - R[i3, 0, 1]) / s[i3], (R[i3, 0, 2] + R[i3, 2, 0]) / s[i3],
                      (R[i3, 1, 2] + R[i3, 2, 1]) / s[i3], 0.25 * s[i3]], 1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0
    return q


def _unit_rows(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def tangent_frames(normals: np.ndarray, hint: np.ndarray | None = None) -> np.ndarray:
    """(N, 3, 3) right-handed frames with columns [t1, t2, n].

    t1 is ``hint`` (e.g. a face edge) projected onto the tangent plane; where no hint is given or it is
    (nearly) parallel to n, the branchless orthonormal basis of Duff et al. (2017) is used.
    normals : (N, 3) unit; hint : (N, 3) or None.
    """
    n = _unit_rows(np.asarray(normals, np.float64))
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t1 = np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], 1)
    if hint is not None:
        h = np.asarray(hint, np.float64)
        h = h - np.einsum("ij,ij->i", h, n)[:, None] * n
        hl = np.linalg.norm(h, axis=1)
        ok = hl > 1e-9 * np.maximum(np.linalg.norm(hint, axis=1), 1e-300)
        t1[ok] = h[ok] / hl[ok, None]
    t1 = _unit_rows(t1 - np.einsum("ij,ij->i", t1, n)[:, None] * n)
    t2 = np.cross(n, t1)
    return np.stack([t1, t2, n], axis=2)


def face_frames(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3, 3) frames of triangles: t1 along edge v0→v1, n the face normal, t2 = n × t1."""
    tri = np.asarray(vertices, np.float64)[faces]
    e1 = tri[:, 1] - tri[:, 0]
    n = _unit_rows(np.cross(e1, tri[:, 2] - tri[:, 0]))
    return tangent_frames(n, e1)
