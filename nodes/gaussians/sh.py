"""Real spherical harmonics as 3DGS evaluates them (degree 0-3), and rotating SH coefficients.

The basis and constants are those of the INRIA ``eval_sh`` (sign conventions included), so coefficients
read from any 3DGS PLY rotate correctly. A rotation of the Gaussian by ΔR turns its colour function
c(d) into c(ΔRᵀ d); each band l is an invariant subspace, so the band's (2l+1)×(2l+1) matrix is found
exactly by least squares over a fixed set of well-spread directions.
"""

from __future__ import annotations

import numpy as np

from splatbridge.artifacts.sh import SH_C0, SH_C1, SH_C2, SH_C3
# directions used to fit the band matrices: 64 Fibonacci-sphere points (condition number of the fit ~ 2)
_N_DIRS = 64
# rotate in chunks of this many Gaussians (memory ~ chunk · 64 · 16 · 8 bytes)
_CHUNK = 32768


def sh_basis(dirs: np.ndarray, degree: int) -> np.ndarray:
    """(..., 3) unit directions -> (..., K) basis values with K = (degree+1)², INRIA ordering and signs."""
    x, y, z = dirs[..., 0], dirs[..., 1], dirs[..., 2]
    out = [np.full_like(x, SH_C0)]
    if degree >= 1:
        out += [-SH_C1 * y, SH_C1 * z, -SH_C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        out += [SH_C2[0] * x * y, SH_C2[1] * y * z, SH_C2[2] * (2 * zz - xx - yy), SH_C2[3] * x * z,
                SH_C2[4] * (xx - yy)]
    if degree >= 3:
        out += [SH_C3[0] * y * (3 * xx - yy), SH_C3[1] * x * y * z, SH_C3[2] * y * (4 * zz - xx - yy),
                SH_C3[3] * z * (2 * zz - 3 * xx - 3 * yy), SH_C3[4] * x * (4 * zz - xx - yy),
                SH_C3[5] * z * (xx - yy), SH_C3[6] * x * (xx - 3 * yy)]
    return np.stack(out, axis=-1)


def _fibonacci(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (3 - np.sqrt(5)) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def rotate_sh(sh: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """SH coefficients of Gaussians rotated by ``rotations``: c'(d) = c(Rᵀ d).

    sh : (N, K, 3) float; rotations : (N, 3, 3) world-frame rotations. Returns (N, K, 3) float32.
    """
    sh = np.asarray(sh)
    K = sh.shape[1]
    degree = int(round(np.sqrt(K))) - 1
    if degree == 0:
        return sh.astype(np.float32, copy=True)
    dirs = _fibonacci(_N_DIRS)
    Y = sh_basis(dirs, degree)  # (D, K)
    out = np.empty(sh.shape, np.float32)
    out[:, 0] = sh[:, 0]
    for s in range(0, len(sh), _CHUNK):
        R = np.asarray(rotations[s:s + _CHUNK], np.float64)
        # rotated directions Rᵀ d for each Gaussian: (n, D, 3)
        Yr = sh_basis(np.einsum("nji,dj->ndi", R, dirs), degree)  # (n, D, K)
        c = sh[s:s + _CHUNK].astype(np.float64)
        for lo, hi in ((1, 4), (4, 9), (9, 16)):
            if hi > K:
                break
            A = Y[:, lo:hi]  # values of the band basis at d
            # f'(d) = Σ_k c_k Y_k(Rᵀ d) expressed in the band basis at d: M = pinv(A) · Yr_band
            M = np.einsum("kd,ndj->nkj", np.linalg.pinv(A), Yr[:, :, lo:hi])  # (n, 2l+1, 2l+1)
            out[s:s + _CHUNK, lo:hi] = np.einsum("nkj,njc->nkc", M, c[:, lo:hi])
    return out
