"""Spherical-harmonics conventions: the INRIA 3DGS basis constants (degree 0-3) and coefficient layout.

``rgb = 0.5 + SH_C0 * f_dc`` (clamped at 0 by renderers); K = (degree + 1)² coefficients per channel,
band-major (DC, then the 3 degree-1, 5 degree-2 and 7 degree-3 coefficients, INRIA order and signs).
The numpy basis and SH rotation are in nodes/gaussians/sh.py, the torch and Warp
evaluations in nodes/render/reference.py / kernels.py; all read their constants here.
"""

from __future__ import annotations

SH_C0 = 0.28209479177387814
SH_C1 = 0.4886025119029199
SH_C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
SH_C3 = (-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154,
         -0.4570457994644658, 1.445305721320277, -0.5900435899266435)


def sh_coeffs_for_degree(degree: int) -> int:
    return (degree + 1) ** 2


__all__ = ["SH_C0", "SH_C1", "SH_C2", "SH_C3", "sh_coeffs_for_degree"]
