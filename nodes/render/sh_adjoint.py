"""Hand-written adjoint of the 3DGS colour: max(0, SH(view direction) + 0.5) per channel, SH degree 1–3.

Before it, a kernel computing the colour alone (``sh_colors``) let Warp generate the adjoint; that adjoint replays the
forward and keeps every intermediate (2.85 ms at 25 k Gaussians and degree 3, 1 thread, 1.33 ms at degree 1;
this kernel 1.53 / 0.48 ms, gradients equal to 2e-7 of the largest). Here the chain rule is applied directly: the
clamp passes the cotangent where the colour is positive, each coefficient's gradient is its basis value times it,
and the view direction's gradient (the basis polynomials' partial derivatives) goes through the normalisation to
the mean.
Degree 0 (a constant basis, no direction) is handled inside ``kernels.project_backward``.
"""

from __future__ import annotations

import warp as wp

from .kernels import C2_0, C2_1, C2_2, C2_3, C2_4, C3_0, C3_1, C3_2, C3_3, C3_4, C3_5, C3_6, SH_C0, SH_C1


@wp.kernel
def sh_backward(means: wp.array(dtype=wp.vec3), sh: wp.array2d(dtype=wp.vec3), cam_centre: wp.vec3, degree: int,
                radii: wp.array(dtype=int), colors: wp.array(dtype=wp.vec3), v_colors: wp.array(dtype=wp.vec3),
                i_begin: int, v_means: wp.array(dtype=wp.vec3), v_sh: wp.array2d(dtype=wp.vec3)):
    """Adds ∂L/∂sh (N, K, 3) and the view direction's share of ∂L/∂means for Gaussians ``i_begin + tid``, given
    the cotangent ``v_colors`` of ``colors`` (the clamped forward colour). Culled Gaussians (radius 0) have a zero
    cotangent and are skipped."""
    i = i_begin + wp.tid()
    if radii[i] == 0:
        return
    col = colors[i]
    vc = v_colors[i]
    # the clamp max(0, c): the cotangent passes where the colour is positive (as kernels.project_backward's DC path)
    g = wp.vec3(0.0, 0.0, 0.0)
    if col[0] > 0.0:
        g[0] = vc[0]
    if col[1] > 0.0:
        g[1] = vc[1]
    if col[2] > 0.0:
        g[2] = vc[2]
    u = means[i] - cam_centre
    inv_len = 1.0 / wp.length(u)
    d = u * inv_len
    x = d[0]
    y = d[1]
    z = d[2]
    v_sh[i, 0] = v_sh[i, 0] + SH_C0 * g
    v_sh[i, 1] = v_sh[i, 1] - (SH_C1 * y) * g
    v_sh[i, 2] = v_sh[i, 2] + (SH_C1 * z) * g
    v_sh[i, 3] = v_sh[i, 3] - (SH_C1 * x) * g
    # ∂colour/∂d · g, through each basis polynomial's gradient (s_k = sh_k · g)
    s1 = wp.dot(sh[i, 1], g)
    s2 = wp.dot(sh[i, 2], g)
    s3 = wp.dot(sh[i, 3], g)
    vx = -SH_C1 * s3
    vy = -SH_C1 * s1
    vz = SH_C1 * s2
    if degree > 1:
        xx = x * x
        yy = y * y
        zz = z * z
        v_sh[i, 4] = v_sh[i, 4] + (C2_0 * x * y) * g
        v_sh[i, 5] = v_sh[i, 5] + (C2_1 * y * z) * g
        v_sh[i, 6] = v_sh[i, 6] + (C2_2 * (2.0 * zz - xx - yy)) * g
        v_sh[i, 7] = v_sh[i, 7] + (C2_3 * x * z) * g
        v_sh[i, 8] = v_sh[i, 8] + (C2_4 * (xx - yy)) * g
        s4 = wp.dot(sh[i, 4], g)
        s5 = wp.dot(sh[i, 5], g)
        s6 = wp.dot(sh[i, 6], g)
        s7 = wp.dot(sh[i, 7], g)
        s8 = wp.dot(sh[i, 8], g)
        vx = vx + C2_0 * y * s4 - 2.0 * C2_2 * x * s6 + C2_3 * z * s7 + 2.0 * C2_4 * x * s8
        vy = vy + C2_0 * x * s4 + C2_1 * z * s5 - 2.0 * C2_2 * y * s6 - 2.0 * C2_4 * y * s8
        vz = vz + C2_1 * y * s5 + 4.0 * C2_2 * z * s6 + C2_3 * x * s7
        if degree > 2:
            v_sh[i, 9] = v_sh[i, 9] + (C3_0 * y * (3.0 * xx - yy)) * g
            v_sh[i, 10] = v_sh[i, 10] + (C3_1 * x * y * z) * g
            v_sh[i, 11] = v_sh[i, 11] + (C3_2 * y * (4.0 * zz - xx - yy)) * g
            v_sh[i, 12] = v_sh[i, 12] + (C3_3 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy)) * g
            v_sh[i, 13] = v_sh[i, 13] + (C3_4 * x * (4.0 * zz - xx - yy)) * g
            v_sh[i, 14] = v_sh[i, 14] + (C3_5 * z * (xx - yy)) * g
            v_sh[i, 15] = v_sh[i, 15] + (C3_6 * x * (xx - 3.0 * yy)) * g
            s9 = wp.dot(sh[i, 9], g)
            s10 = wp.dot(sh[i, 10], g)
            s11 = wp.dot(sh[i, 11], g)
            s12 = wp.dot(sh[i, 12], g)
            s13 = wp.dot(sh[i, 13], g)
            s14 = wp.dot(sh[i, 14], g)
            s15 = wp.dot(sh[i, 15], g)
            vx = (vx + 6.0 * C3_0 * x * y * s9 + C3_1 * y * z * s10 - 2.0 * C3_2 * x * y * s11
                  - 6.0 * C3_3 * x * z * s12 + C3_4 * (4.0 * zz - 3.0 * xx - yy) * s13 + 2.0 * C3_5 * x * z * s14
                  + 3.0 * C3_6 * (xx - yy) * s15)
            vy = (vy + 3.0 * C3_0 * (xx - yy) * s9 + C3_1 * x * z * s10 + C3_2 * (4.0 * zz - xx - 3.0 * yy) * s11
                  - 6.0 * C3_3 * y * z * s12 - 2.0 * C3_4 * x * y * s13 - 2.0 * C3_5 * y * z * s14
                  - 6.0 * C3_6 * x * y * s15)
            vz = (vz + C3_1 * x * y * s10 + 8.0 * C3_2 * y * z * s11 + C3_3 * (6.0 * zz - 3.0 * xx - 3.0 * yy) * s12
                  + 8.0 * C3_4 * x * z * s13 + C3_5 * (xx - yy) * s14)
    # d = u / |u|: ∂d/∂u = (I − d dᵀ) / |u|
    vd = wp.vec3(vx, vy, vz)
    v_means[i] = v_means[i] + (vd - d * wp.dot(d, vd)) * inv_len
