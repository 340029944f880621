"""Warp kernels of the tile-based splat rasteriser (CPU device): projection, binning, compositing, backward.

Pipeline (one camera), all arrays on Warp's CPU device, sharing memory with torch tensors:

1. ``project`` (per Gaussian, differentiable by Warp's generated adjoint — straight-line code, no loop):
   EWA screen covariance, conic, camera depth, opacity, SH colour, camera-facing shortest axis, and the
   opacity-aware extent: the Mahalanobis cut-off ``2 ln(255 o)`` solves o·exp(−½d²) = 1/255 (gsplat /
   StopThePop tight bounds), so a pair counts iff α >= 1/255 and nothing else; radius = ⌈√(cut·λ_max)⌉.
2. depth order: ``radix_sort_pairs`` over float depths (stable, so equal depths keep index order).
3. ``count_tiles`` / ``emit_tiles`` (per Gaussian, index order for sequential reads; each Gaussian's
   chunk placed at its depth rank): the 16×16 tiles whose pixel-centre rectangle meets the cut-off
   ellipse (exact ellipse-rectangle test, not the box); then a stable radix sort by tile id keeps the
   depth order inside each tile, and ``tile_ranges`` finds the ranges.
4. ``composite`` (per tile of a tile range): front-to-back blending, stores per pixel final T and last index.
5. ``composite_backward`` (per tile, back to front, recomputing T from the final T): hand-written
   adjoints of the compositing into per-thread buffers (Warp's CPU atomics are plain adds, so two
   concurrent launches must not share a buffer).

Both compositing kernels work on runs of 8 pixels of a tile row at once (issue 19, "8-pixel runs" below):
straight-line vec8 arithmetic that clang compiles to SIMD, the tile's per-pixel state in local matrices, and
a polynomial exp (``_exp8``, max relative error 9.7e-7) in place of expf, 1.7× faster than the scalar
per-pixel loop of before (commit 884998e, ``benchmarks/support/raster_variants.py``). Wave 8 (same file,
``--base``): a run with no lane the pair can count at is skipped before its exp (``_any8``), the exp's
polynomial is evaluated by Estrin's scheme (its dependency chain was the runs' cost), the REC records (and the
backward's adjoint entries) of the Gaussians a few list entries ahead are prefetched, and the tile test stops at
the first edge that decides it (benchmarks/results/raster.md, "wave 8").

The scalar per-pair α ``_pair_alpha`` and the footprint ``_row_span`` serve the surfel kernels; the 3DGS
runs evaluate dᵀQd = q0·dx² + 2·q1·dx·dy + q2·dy² (that float32 order) 8 lanes at a time, with ``_exp8`` for the exp.

Issue-6 options (all off by default, when the kernels compute exactly what they did before): ``project``'s
``oscale`` (per-Gaussian factor on the opacity: the part weight ω_p(i)); ``composite``'s ``occl`` (skip a
Gaussian at pixels where its camera z is beyond ``mesh_depth``; ``bg_px`` replaces the background) and
``n_parts`` (accumulate each blended weight into ``part_acc[part·H·W + pixel]``). The 2DGS surfel mode has
its own kernels in ``surfel_kernels.py`` (same loops, ray–splat intersection per pair).
"""

from __future__ import annotations

import warp as wp

from splatbridge.artifacts import sh

from .. import _native

_native.warp()

TILE = 16

LOWPASS = wp.constant(0.3)
ALPHA_MIN = wp.constant(1.0 / 255.0)
ALPHA_MAX = wp.constant(0.99)
T_MIN = wp.constant(1.0e-4)
FRUSTUM_CLAMP = wp.constant(1.3)
DEPTH_ALPHA_MIN = wp.constant(1.0e-4)
PART_ALPHA_MIN = wp.constant(0.5)
TILE_MARGIN = wp.constant(1.0e-3)  # relative slack of the tile test, so float rounding never loses a pair
# px of slack on each footprint row/column bound: float32 rounding of mu ± extent is < 1e-3 px below ~8k px,
# and TILE_MARGIN alone moves the bound by >= ~1e-3 px (conic eigenvalues <= 1/LOWPASS)
SPAN_SLACK = wp.constant(1.0e-2)

# one packed record per Gaussian for the compositing loops (one 64-byte read instead of eight arrays):
# [mu.x, mu.y, conic a, b, c, opacity, thr (cut-off with TILE_MARGIN), ex, ey (pixel half extents of the
# thr ellipse), r, g, b, camera z, normal x, y, z]
REC = 16
vec16 = wp.types.vector(length=REC, dtype=wp.float32)

SH_C0 = wp.constant(sh.SH_C0)  # the INRIA basis constants, from splatbridge.artifacts.sh
SH_C1 = wp.constant(sh.SH_C1)
C2_0, C2_1, C2_2, C2_3, C2_4 = (wp.constant(c) for c in sh.SH_C2)
C3_0, C3_1, C3_2, C3_3, C3_4, C3_5, C3_6 = (wp.constant(c) for c in sh.SH_C3)


# --------------------------------------------------------------------------------------------------
# projection


@wp.func
def _quat_to_mat(q: wp.vec4) -> wp.mat33:
    qn = wp.normalize(q)
    w = qn[0]
    x = qn[1]
    y = qn[2]
    z = qn[3]
    return wp.mat33(
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )


@wp.func
def _eval_sh(sh: wp.array2d(dtype=wp.vec3), i: int, degree: int, d: wp.vec3) -> wp.vec3:
    out = SH_C0 * sh[i, 0]
    if degree > 0:
        x = d[0]
        y = d[1]
        z = d[2]
        out = out - SH_C1 * y * sh[i, 1] + SH_C1 * z * sh[i, 2] - SH_C1 * x * sh[i, 3]
        if degree > 1:
            xx = x * x
            yy = y * y
            zz = z * z
            out = (out + C2_0 * x * y * sh[i, 4] + C2_1 * y * z * sh[i, 5] + C2_2 * (2.0 * zz - xx - yy) * sh[i, 6]
                   + C2_3 * x * z * sh[i, 7] + C2_4 * (xx - yy) * sh[i, 8])
            if degree > 2:
                out = (out + C3_0 * y * (3.0 * xx - yy) * sh[i, 9] + C3_1 * x * y * z * sh[i, 10]
                       + C3_2 * y * (4.0 * zz - xx - yy) * sh[i, 11]
                       + C3_3 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy) * sh[i, 12]
                       + C3_4 * x * (4.0 * zz - xx - yy) * sh[i, 13] + C3_5 * z * (xx - yy) * sh[i, 14]
                       + C3_6 * x * (xx - 3.0 * yy) * sh[i, 15])
    return out


@wp.func
def _aa_rho(a: float, b: float, c: float) -> float:
    """Antialiased-mode opacity factor ρ = sqrt(max(0, det Σ / det Σ')) of the low-passed screen covariance
    Σ' = [[a, b], [b, c]] = Σ + LOWPASS·I (det Σ' > 0 here)."""
    det_raw = (a - LOWPASS) * (c - LOWPASS) - b * b
    return wp.sqrt(wp.max(det_raw / (a * c - b * b), 0.0))


@wp.kernel
def project(
    means: wp.array(dtype=wp.vec3), log_scales: wp.array(dtype=wp.vec3), quats: wp.array(dtype=wp.vec4),
    logits: wp.array(dtype=float), oscale: wp.array(dtype=float), sh: wp.array2d(dtype=wp.vec3),
    rot: wp.mat33, trans: wp.vec3, cam_centre: wp.vec3, fx: float, fy: float, cx: float, cy: float,
    width: int, height: int, degree: int, near: float, aa: int, i_begin: int,
    mean2d: wp.array(dtype=wp.vec2), conic: wp.array(dtype=wp.vec3), depth: wp.array(dtype=float),
    opacity: wp.array(dtype=float), colors: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3), radii: wp.array(dtype=int), cutoff: wp.array(dtype=float),
    rec: wp.array(dtype=vec16), counts: wp.array(dtype=int),
):
    """Per Gaussian (from ``i_begin``): screen mean (px), conic [a, b, c] of Σ'⁻¹, camera z, sigmoid opacity,
    colour, camera-facing shortest axis, radius and cut-off; the packed compositing record ``rec`` (see
    REC) and the number of tiles it touches (``count_tiles``'s count, fused here: one pass fewer).

    ``aa`` != 0: antialiased mode (gsplat ``rasterize_mode="antialiased"``, Mip-Splatting's 2D filter): the
    opacity is multiplied by ρ = sqrt(max(0, det Σ / det(Σ + LOWPASS·I))) (Σ: the screen covariance before the
    low-pass), so the low-pass dilation keeps each splat's integrated weight; the extent, the 1/255 cut and
    ``opacity`` all use o·ρ. ``aa`` = 0 computes exactly what the kernel did before the option."""
    i = i_begin + wp.tid()
    m = means[i]
    t = rot * m + trans
    z = t[2]
    radii[i] = 0
    cutoff[i] = -1.0
    counts[i] = 0
    if z <= near:
        return
    inv_z = 1.0 / z
    u = fx * t[0] * inv_z + cx
    v = fy * t[1] * inv_z + cy

    R = _quat_to_mat(quats[i])
    ls = log_scales[i]
    S = wp.mat33(wp.exp(ls[0]), 0.0, 0.0, 0.0, wp.exp(ls[1]), 0.0, 0.0, 0.0, wp.exp(ls[2]))
    M = R * S
    cov_cam = rot * (M * wp.transpose(M)) * wp.transpose(rot)
    limx = FRUSTUM_CLAMP * 0.5 * float(width) / fx
    limy = FRUSTUM_CLAMP * 0.5 * float(height) / fy
    tx = z * wp.clamp(t[0] * inv_z, -limx, limx)
    ty = z * wp.clamp(t[1] * inv_z, -limy, limy)
    j0 = wp.vec3(fx * inv_z, 0.0, -fx * tx * inv_z * inv_z)
    j1 = wp.vec3(0.0, fy * inv_z, -fy * ty * inv_z * inv_z)
    a = wp.dot(j0, cov_cam * j0) + LOWPASS
    b = wp.dot(j0, cov_cam * j1)
    c = wp.dot(j1, cov_cam * j1) + LOWPASS
    det = a * c - b * b
    if det <= 0.0:
        return
    o = 1.0 / (1.0 + wp.exp(-logits[i])) * oscale[i]  # oscale: per-Gaussian part weight ω_p(i) (1 by default)
    if aa != 0:
        o = o * _aa_rho(a, b, c)
    if 255.0 * o <= 1.0:  # α = o·G < 1/255 at every pixel
        return
    cut = 2.0 * wp.log(255.0 * o)  # opacity-aware extent: o·exp(-cut/2) = 1/255
    mid = 0.5 * (a + c)
    lam = mid + wp.sqrt(wp.max(mid * mid - det, 0.0))
    r = wp.ceil(wp.sqrt(cut * lam))
    if u + r <= 0.0 or u - r >= float(width) or v + r <= 0.0 or v - r >= float(height):
        return
    inv_det = 1.0 / det
    mu = wp.vec2(u, v)
    q = wp.vec3(c * inv_det, -b * inv_det, a * inv_det)
    mean2d[i] = mu
    conic[i] = q
    depth[i] = z
    opacity[i] = o
    radii[i] = int(r)
    cutoff[i] = cut

    dirv = m - cam_centre
    col_sh = _eval_sh(sh, i, degree, wp.normalize(dirv)) + wp.vec3(0.5, 0.5, 0.5)
    col = wp.vec3(wp.max(col_sh[0], 0.0), wp.max(col_sh[1], 0.0), wp.max(col_sh[2], 0.0))
    colors[i] = col

    k = int(0)
    if ls[1] < ls[k]:
        k = 1
    if ls[2] < ls[k]:
        k = 2
    n = wp.vec3(R[0, k], R[1, k], R[2, k])
    if wp.dot(cam_centre - m, n) < 0.0:
        n = -n
    normals[i] = n
    thr = cut * (1.0 + TILE_MARGIN) + TILE_MARGIN
    qdet = q[0] * q[2] - q[1] * q[1]
    ex = wp.sqrt(thr * q[2] / qdet)
    ey = wp.sqrt(thr * q[0] / qdet)
    rv = vec16()
    rv[0] = mu[0]
    rv[1] = mu[1]
    rv[2] = q[0]
    rv[3] = q[1]
    rv[4] = q[2]
    rv[5] = o
    rv[6] = thr
    rv[7] = ex
    rv[8] = ey
    rv[9] = col[0]
    rv[10] = col[1]
    rv[11] = col[2]
    rv[12] = z
    rv[13] = n[0]
    rv[14] = n[1]
    rv[15] = n[2]
    rec[i] = rv
    counts[i] = _count_tiles_box(mu, q, thr, _tile_box_e(mu, ex, ey, (width + TILE - 1) // TILE,
                                                         (height + TILE - 1) // TILE), width, height)


@wp.func
def _quat_to_mat_backward(qn: wp.vec4, v_r: wp.mat33) -> wp.vec4:
    """∂L/∂qn of R(qn) (unit wxyz) given ∂L/∂R."""
    w = qn[0]
    x = qn[1]
    y = qn[2]
    z = qn[3]
    vw = 2.0 * (-z * v_r[0, 1] + y * v_r[0, 2] + z * v_r[1, 0] - x * v_r[1, 2] - y * v_r[2, 0] + x * v_r[2, 1])
    vx = 2.0 * (y * v_r[0, 1] + z * v_r[0, 2] + y * v_r[1, 0] - 2.0 * x * v_r[1, 1] - w * v_r[1, 2] + z * v_r[2, 0]
                + w * v_r[2, 1] - 2.0 * x * v_r[2, 2])
    vy = 2.0 * (-2.0 * y * v_r[0, 0] + x * v_r[0, 1] + w * v_r[0, 2] + x * v_r[1, 0] + z * v_r[1, 2] - w * v_r[2, 0]
                + z * v_r[2, 1] - 2.0 * y * v_r[2, 2])
    vz = 2.0 * (-2.0 * z * v_r[0, 0] - w * v_r[0, 1] + x * v_r[0, 2] + w * v_r[1, 0] - 2.0 * z * v_r[1, 1]
                + y * v_r[1, 2] + x * v_r[2, 0] + y * v_r[2, 1])
    return wp.vec4(vw, vx, vy, vz)


@wp.kernel
def project_backward(
    means: wp.array(dtype=wp.vec3), log_scales: wp.array(dtype=wp.vec3), quats: wp.array(dtype=wp.vec4),
    logits: wp.array(dtype=float), oscale: wp.array(dtype=float), radii: wp.array(dtype=int),
    rot: wp.mat33, trans: wp.vec3, fx: float, fy: float, width: int, height: int, aa: int, i_begin: int,
    v_mean2d: wp.array(dtype=wp.vec2), v_conic: wp.array(dtype=wp.vec3), v_depth: wp.array(dtype=float),
    v_opacity: wp.array(dtype=float),
    v_means: wp.array(dtype=wp.vec3), v_log_scales: wp.array(dtype=wp.vec3), v_quats: wp.array(dtype=wp.vec4),
    v_logits: wp.array(dtype=float), v_oscale: wp.array(dtype=float),
    dc_only: int, colors: wp.array(dtype=wp.vec3), v_colors: wp.array(dtype=wp.vec3), v_sh: wp.array2d(dtype=wp.vec3),
):
    """Hand-written adjoint of ``project``'s screen mean, conic, depth and opacity (EWA, frustum clamp,
    conic inverse, quaternion normalisation, sigmoid); ~3× cheaper than Warp's generated adjoint, which
    replays the whole kernel. The colour's adjoint comes from ``sh_adjoint.sh_backward``, or here when ``dc_only`` (SH
    degree 0: colour = max(0, C0·f_dc + 0.5), so ∂f_dc = C0·∂colour where the colour is positive). Culled
    Gaussians get zeros. ``aa`` != 0 (antialiased, see ``project``): v_opacity is the cotangent of o·ρ; ρ's
    share goes to the logit / oscale and, through ∂ρ/∂Σ', to the screen covariance."""
    i = i_begin + wp.tid()
    if radii[i] == 0:
        return
    if dc_only != 0:
        col = colors[i]
        vc = v_colors[i]
        vs = v_sh[i, 0]
        if col[0] > 0.0:
            vs[0] = vs[0] + vc[0] * SH_C0
        if col[1] > 0.0:
            vs[1] = vs[1] + vc[1] * SH_C0
        if col[2] > 0.0:
            vs[2] = vs[2] + vc[2] * SH_C0
        v_sh[i, 0] = vs
    m = means[i]
    t = rot * m + trans
    z = t[2]
    iz = 1.0 / z
    qraw = quats[i]
    qlen = wp.length(qraw)
    qn = qraw / qlen
    R = _quat_to_mat(qraw)
    ls = log_scales[i]
    s = wp.vec3(wp.exp(ls[0]), wp.exp(ls[1]), wp.exp(ls[2]))
    S = wp.mat33(s[0], 0.0, 0.0, 0.0, s[1], 0.0, 0.0, 0.0, s[2])
    M = R * S
    C = rot * (M * wp.transpose(M)) * wp.transpose(rot)
    limx = FRUSTUM_CLAMP * 0.5 * float(width) / fx
    limy = FRUSTUM_CLAMP * 0.5 * float(height) / fy
    rx = t[0] * iz
    ry = t[1] * iz
    tx = z * wp.clamp(rx, -limx, limx)
    ty = z * wp.clamp(ry, -limy, limy)
    j0 = wp.vec3(fx * iz, 0.0, -fx * tx * iz * iz)
    j1 = wp.vec3(0.0, fy * iz, -fy * ty * iz * iz)
    Cj0 = C * j0
    Cj1 = C * j1
    a = wp.dot(j0, Cj0) + LOWPASS
    b = wp.dot(j0, Cj1)
    c = wp.dot(j1, Cj1) + LOWPASS
    inv_det = 1.0 / (a * c - b * b)

    g = v_conic[i]
    v_det = -(g[0] * c - g[1] * b + g[2] * a) * inv_det * inv_det
    v_a = g[2] * inv_det + v_det * c
    v_c = g[0] * inv_det + v_det * a
    v_b = -g[1] * inv_det - 2.0 * b * v_det
    sig = 1.0 / (1.0 + wp.exp(-logits[i]))
    vo = v_opacity[i]
    rho = float(1.0)
    if aa != 0:
        # ρ² = det Σ / det Σ' with Σ = Σ' − L·I: ∂ρ²/∂a = ((1 − ρ²)·c − L) / det Σ', ∂ρ²/∂c likewise,
        # ∂ρ²/∂b = −2b(1 − ρ²) / det Σ'; ∂ρ = ∂ρ² / (2ρ) (ρ > 1/255 for every Gaussian not culled)
        rho = _aa_rho(a, b, c)
        v_r2 = vo * sig * oscale[i] * 0.5 / rho
        one_m = 1.0 - rho * rho
        v_a = v_a + v_r2 * (one_m * c - LOWPASS) * inv_det
        v_c = v_c + v_r2 * (one_m * a - LOWPASS) * inv_det
        v_b = v_b - v_r2 * 2.0 * b * one_m * inv_det
    v_C = v_a * wp.outer(j0, j0) + v_b * wp.outer(j0, j1) + v_c * wp.outer(j1, j1)
    v_j0 = 2.0 * v_a * Cj0 + v_b * Cj1
    v_j1 = 2.0 * v_c * Cj1 + v_b * Cj0

    vm2 = v_mean2d[i]
    v_t0 = vm2[0] * fx * iz
    v_t1 = vm2[1] * fy * iz
    v_iz = vm2[0] * fx * t[0] + vm2[1] * fy * t[1]
    v_iz += v_j0[0] * fx - 2.0 * v_j0[2] * fx * tx * iz + v_j1[1] * fy - 2.0 * v_j1[2] * fy * ty * iz
    v_tx = -v_j0[2] * fx * iz * iz
    v_ty = -v_j1[2] * fy * iz * iz
    v_z = v_depth[i]
    if rx > -limx and rx < limx:
        v_t0 += v_tx
    else:
        v_z += v_tx * wp.clamp(rx, -limx, limx)
    if ry > -limy and ry < limy:
        v_t1 += v_ty
    else:
        v_z += v_ty * wp.clamp(ry, -limy, limy)
    v_z -= v_iz * iz * iz
    v_means[i] = v_means[i] + wp.transpose(rot) * wp.vec3(v_t0, v_t1, v_z)

    v_sig = wp.transpose(rot) * v_C * rot
    v_M = (v_sig + wp.transpose(v_sig)) * M
    v_R = v_M * S
    v_s = wp.vec3(v_M[0, 0] * R[0, 0] + v_M[1, 0] * R[1, 0] + v_M[2, 0] * R[2, 0],
                  v_M[0, 1] * R[0, 1] + v_M[1, 1] * R[1, 1] + v_M[2, 1] * R[2, 1],
                  v_M[0, 2] * R[0, 2] + v_M[1, 2] * R[1, 2] + v_M[2, 2] * R[2, 2])
    v_log_scales[i] = v_log_scales[i] + wp.cw_mul(v_s, s)
    v_qn = _quat_to_mat_backward(qn, v_R)
    v_quats[i] = v_quats[i] + (v_qn - qn * wp.dot(qn, v_qn)) / qlen

    if aa != 0:
        vo = vo * rho
    v_logits[i] = v_logits[i] + vo * oscale[i] * sig * (1.0 - sig)
    v_oscale[i] = v_oscale[i] + vo * sig


# --------------------------------------------------------------------------------------------------
# binning


@wp.func
def _edge_min(a: float, b: float, c: float, fixed: float, lo: float, hi: float) -> float:
    """min over s in [lo, hi] of a f² + 2 b f s + c s² with f fixed (c > 0)."""
    s = -b * fixed / c
    if s < lo:  # (wp.clamp's value, without its NaN tests: no input is NaN)
        s = lo
    if s > hi:
        s = hi
    return a * fixed * fixed + 2.0 * b * fixed * s + c * s * s


@wp.func
def _rect_maha_min(q: wp.vec3, x0: float, x1: float, y0: float, y1: float) -> float:
    """Smallest Mahalanobis distance dᵀ Q d over the rectangle [x0,x1]×[y0,y1] (mean at the origin)."""
    if x0 <= 0.0 and x1 >= 0.0 and y0 <= 0.0 and y1 >= 0.0:
        return 0.0
    a = q[0]
    b = q[1]
    c = q[2]
    m = _edge_min(a, b, c, x0, y0, y1)
    m = wp.min(m, _edge_min(a, b, c, x1, y0, y1))
    m = wp.min(m, _edge_min(c, b, a, y0, x0, x1))
    m = wp.min(m, _edge_min(c, b, a, y1, x0, x1))
    return m


@wp.func
def _tile_box_e(mu: wp.vec2, ex: float, ey: float, tiles_x: int, tiles_y: int) -> wp.vec4i:
    """``_tile_box`` with the ellipse half extents given (the REC record's, the same floats)."""
    tx0 = wp.max(int(wp.floor((mu[0] - ex - 0.5) / float(TILE))), 0)
    tx1 = wp.min(int(wp.floor((mu[0] + ex - 0.5) / float(TILE))) + 1, tiles_x)
    ty0 = wp.max(int(wp.floor((mu[1] - ey - 0.5) / float(TILE))), 0)
    ty1 = wp.min(int(wp.floor((mu[1] + ey - 0.5) / float(TILE))) + 1, tiles_y)
    return wp.vec4i(tx0, tx1, ty0, ty1)


@wp.func
def _tile_box(mu: wp.vec2, q: wp.vec3, thr: float, tiles_x: int, tiles_y: int) -> wp.vec4i:
    """Tiles [tx0, tx1) × [ty0, ty1) whose pixel centres may fall in the ellipse dᵀ Q d <= thr."""
    det = q[0] * q[2] - q[1] * q[1]
    ex = wp.sqrt(thr * q[2] / det)  # ellipse half extents: sqrt(thr Σ'_xx), sqrt(thr Σ'_yy)
    ey = wp.sqrt(thr * q[0] / det)
    return _tile_box_e(mu, ex, ey, tiles_x, tiles_y)


@wp.func
def _tile_hit(mu: wp.vec2, q: wp.vec3, thr: float, tx: int, ty: int, width: int, height: int) -> bool:
    x0 = float(tx * TILE) + 0.5 - mu[0]
    x1 = float(wp.min(tx * TILE + TILE, width) - 1) + 0.5 - mu[0]
    y0 = float(ty * TILE) + 0.5 - mu[1]
    y1 = float(wp.min(ty * TILE + TILE, height) - 1) + 0.5 - mu[1]
    # _rect_maha_min(q, x0, x1, y0, y1) <= thr, edge by edge: the least of the four is <= thr iff one of them is,
    # so the first such edge decides (the same tiles; most hits need one edge, not four divisions)
    if x0 <= 0.0 and x1 >= 0.0 and y0 <= 0.0 and y1 >= 0.0:
        return True
    a = q[0]
    b = q[1]
    c = q[2]
    if _edge_min(a, b, c, x0, y0, y1) <= thr:
        return True
    if _edge_min(a, b, c, x1, y0, y1) <= thr:
        return True
    if _edge_min(c, b, a, y0, x0, x1) <= thr:
        return True
    return _edge_min(c, b, a, y1, x0, x1) <= thr


@wp.func
def _count_tiles(mu: wp.vec2, q: wp.vec3, thr: float, tiles_x: int, tiles_y: int, width: int, height: int) -> int:
    """Number of tiles whose pixel-centre rectangle meets the ellipse dᵀ Q d <= thr."""
    return _count_tiles_box(mu, q, thr, _tile_box(mu, q, thr, tiles_x, tiles_y), width, height)


@wp.func
def _count_tiles_box(mu: wp.vec2, q: wp.vec3, thr: float, box: wp.vec4i, width: int, height: int) -> int:
    """``_count_tiles`` over a given tile box."""
    n = int(0)
    for ty in range(box[2], box[3]):
        for tx in range(box[0], box[1]):
            if _tile_hit(mu, q, thr, tx, ty, width, height):
                n += 1
    return n


@wp.kernel
def count_tiles(g_begin: int, mean2d: wp.array(dtype=wp.vec2), conic: wp.array(dtype=wp.vec3),
                cutoff: wp.array(dtype=float), tiles_x: int, tiles_y: int, width: int, height: int,
                counts: wp.array(dtype=int)):
    """counts[g] = number of tiles Gaussian g touches (g from ``g_begin``; sequential reads)."""
    g = g_begin + wp.tid()
    thr = cutoff[g]
    n = int(0)
    if thr > 0.0:
        n = _count_tiles(mean2d[g], conic[g], thr * (1.0 + TILE_MARGIN) + TILE_MARGIN, tiles_x, tiles_y, width,
                         height)
    counts[g] = n


@wp.kernel
def emit_tiles(g_begin: int, mean2d: wp.array(dtype=wp.vec2), conic: wp.array(dtype=wp.vec3),
               cutoff: wp.array(dtype=float), tiles_x: int, tiles_y: int, width: int, height: int,
               offsets: wp.array(dtype=int), tile_keys: wp.array(dtype=int), gauss_ids: wp.array(dtype=int)):
    """Write (tile id, g) for every tile Gaussian g touches at ``offsets[g]`` (chunks laid out in depth
    order, so a stable sort by tile keeps depth order inside each tile); same test as count_tiles."""
    g = g_begin + wp.tid()
    thr = cutoff[g]
    if thr <= 0.0:
        return
    thr = thr * (1.0 + TILE_MARGIN) + TILE_MARGIN
    mu = mean2d[g]
    q = conic[g]
    box = _tile_box(mu, q, thr, tiles_x, tiles_y)
    k = offsets[g]
    for ty in range(box[2], box[3]):
        for tx in range(box[0], box[1]):
            if _tile_hit(mu, q, thr, tx, ty, width, height):
                tile_keys[k] = ty * tiles_x + tx
                gauss_ids[k] = g
                k += 1


@wp.kernel
def tile_ranges(tile_keys: wp.array(dtype=int), count: int, starts: wp.array(dtype=int), ends: wp.array(dtype=int)):
    """starts[t], ends[t]: the range of sorted intersections belonging to tile t (empty: both 0)."""
    k = wp.tid()
    t = tile_keys[k]
    if k == 0:
        starts[t] = 0
    elif tile_keys[k - 1] != t:
        starts[t] = k
        ends[tile_keys[k - 1]] = k
    if k == count - 1:
        ends[t] = count


@wp.kernel
def depth_keys(depth: wp.array(dtype=float), radii: wp.array(dtype=int), keys: wp.array(dtype=float),
               values: wp.array(dtype=int)):
    i = wp.tid()
    keys[i] = wp.where(radii[i] > 0, depth[i], 3.0e38)
    values[i] = i


# --------------------------------------------------------------------------------------------------
# compositing
#
# One launch thread per 16×16 tile. It walks the tile's depth-sorted list once; for each Gaussian it visits
# only the pixels of its footprint and updates their state in place. Per pixel this is the same
# front-to-back order as a per-pixel loop. Scalar per-pair α (surfel kernels): ``_pair_alpha``; footprint
# per row: ``_row_span``.


@wp.func
def _pair_alpha(maha: float, o: float) -> float:
    """α of one (Gaussian, pixel) pair, 0 when it does not count (below 1/255: the only cut-off)."""
    alpha = wp.min(ALPHA_MAX, o * wp.exp(-0.5 * maha))
    if alpha < ALPHA_MIN:
        return 0.0
    return alpha


@wp.func
def _rows_of(mu: wp.vec2, q: wp.vec3, thr: float, y0: int, y1: int) -> wp.vec2i:
    """Pixel rows [r0, r1) of the tile rows [y0, y1) whose centres may lie in dᵀ Q d <= thr."""
    return _rows_of_det(mu, q, q[0] * q[2] - q[1] * q[1], thr, y0, y1)


@wp.func
def _axis_range(m: float, q_other: float, det: float, thr: float, lo: int, hi: int) -> wp.vec2i:
    """Pixel indices [i0, i1) of [lo, hi) along one axis whose centres may lie in dᵀ Q d <= thr: the
    ellipse's half extent on that axis is sqrt(thr·Q_other/det) (Q_other: the conic entry of the other axis)."""
    e = wp.sqrt(thr * q_other / det)
    i0 = wp.max(int(wp.ceil(m - e - 0.5 - SPAN_SLACK)), lo)
    i1 = wp.min(int(wp.floor(m + e - 0.5 + SPAN_SLACK)) + 1, hi)
    return wp.vec2i(i0, i1)


@wp.func
def _axis_range_e(m: float, e: float, lo: int, hi: int) -> wp.vec2i:
    """``_axis_range`` with the half extent e given (precomputed per Gaussian in the REC record)."""
    i0 = wp.max(int(wp.ceil(m - e - 0.5 - SPAN_SLACK)), lo)
    i1 = wp.min(int(wp.floor(m + e - 0.5 + SPAN_SLACK)) + 1, hi)
    return wp.vec2i(i0, i1)


@wp.func
def _rows_of_det(mu: wp.vec2, q: wp.vec3, det: float, thr: float, y0: int, y1: int) -> wp.vec2i:
    """``_rows_of`` with det(Q) given (computed once per Gaussian)."""
    return _axis_range(mu[1], q[0], det, thr, y0, y1)


@wp.func
def _row_span(mu: wp.vec2, q: wp.vec3, thr: float, py: int, x0: int, x1: int) -> wp.vec2i:
    """Pixel columns [c0, c1) of row ``py`` (clipped to [x0, x1)) whose centres may lie in dᵀ Q d <= thr."""
    return _row_span_det(mu, q, q[0] * q[2] - q[1] * q[1], 1.0 / q[0], thr, py, x0, x1)


@wp.func
def _row_span_det(mu: wp.vec2, q: wp.vec3, det: float, inv_a: float, thr: float, py: int, x0: int,
                  x1: int) -> wp.vec2i:
    """``_row_span`` with det(Q) and 1 / Q₀₀ given (computed once per Gaussian, not per row)."""
    dy = float(py) + 0.5 - mu[1]
    disc = q[0] * thr - det * dy * dy
    if disc < 0.0:
        return wp.vec2i(x0, x0)
    r = wp.sqrt(disc)
    lo = (-q[1] * dy - r) * inv_a
    hi = (-q[1] * dy + r) * inv_a
    c0 = wp.max(int(wp.ceil(mu[0] + lo - 0.5 - SPAN_SLACK)), x0)
    c1 = wp.min(int(wp.floor(mu[0] + hi - 0.5 + SPAN_SLACK)) + 1, x1)
    return wp.vec2i(c0, c1)


@wp.func
def _tile_rect(tile: int, tiles_x: int, width: int, height: int) -> wp.vec4i:
    x0 = (tile % tiles_x) * TILE
    y0 = (tile // tiles_x) * TILE
    return wp.vec4i(x0, wp.min(x0 + TILE, width), y0, wp.min(y0 + TILE, height))


@wp.func
def _clear_tile(rect: wp.vec4i, width: int, start: int, out_T: wp.array(dtype=float),
                out_rgb: wp.array(dtype=wp.vec3), out_depth: wp.array(dtype=float), out_median: wp.array(dtype=float),
                out_normal: wp.array(dtype=wp.vec3), out_part: wp.array(dtype=int), out_last: wp.array(dtype=int),
                best_w: wp.array(dtype=float)):
    """The per-pixel state of one tile before compositing (3DGS and surfel ``composite``)."""
    for py in range(rect[2], rect[3]):
        for px in range(rect[0], rect[1]):
            p = py * width + px
            out_T[p] = 1.0
            out_rgb[p] = wp.vec3(0.0)
            out_depth[p] = 0.0
            out_median[p] = 0.0
            out_normal[p] = wp.vec3(0.0)
            out_part[p] = -1
            out_last[p] = start
            best_w[p] = 0.0


# --------------------------------------------------------------------------------------------------
# 8-pixel runs (issue 19)
#
# A 16-pixel tile row is two runs of LANES = 8 pixels. Each tile keeps its per-pixel state in local 32 × 8
# matrices (row r2 + h: pixel row r, run h), and a Gaussian updates a whole run at once with straight-line
# vec8 arithmetic: clang packs it into 8-wide SIMD (AVX on x86). Per-lane decisions are 0/1 float masks
# (``_step8``), so no lane branches: a masked lane's update is an exact no-op (x + 0·y = x, 1·x + 0·y = x).
# The exp of a run is ``_exp8`` (below); Warp's generated code keeps ``wp.cw_div`` scalar, hence ``_div8``.

LANES = 8
vec8 = wp.types.vector(length=LANES, dtype=wp.float32)
state8 = wp.types.matrix(shape=(2 * TILE, LANES), dtype=wp.float32)
ivec16 = wp.types.vector(length=TILE, dtype=wp.int32)
ivec32 = wp.types.vector(length=2 * TILE, dtype=wp.int32)
LANEF = wp.constant(vec8(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0))
# _exp8's domain: α >= 1/255 needs -½ dᵀQd >= -ln(255 o) >= -5.55 for o <= 1; a Gaussian with a larger cut
# (o > 1, possible with part weights > 1) takes Warp's exp per lane instead
EXP8_MIN = wp.constant(-5.6)
EXP8_MAX_THR = wp.constant(11.2)  # -2·EXP8_MIN

# exp(x) on [-5.6, 0] as exp(x/4)⁴, exp(x/4) by a degree-7 Chebyshev fit around -0.701, evaluated by Estrin's
# scheme (pairs, then t², t⁴: 6 dependent steps where Horner's rule took 14; the runs' cost was that chain's
# latency, and compositing got 1.15× faster; float32 max relative error 9.7e-7 against float64 exp on the whole
# interval, Horner's 8.3e-7, Warp's expf 1.9e-7); its multiply-adds are explicit fused ones (exactly rounded:
# the same bytes with or without an FMA unit). Native clang vector code, ``fp contract(off)`` so the compiler
# fuses nothing else.
_EXP8_SNIPPET = """
#pragma clang fp contract(off)
typedef float v8f_t __attribute__((ext_vector_type(8)));
v8f_t v;
__builtin_memcpy(&v, &x, sizeof(v));
v = __builtin_elementwise_max(v, (v8f_t)(-5.6f));
v8f_t t = v * 0.25f;
t = t - (-0.7009999752044678f);
v8f_t t2 = t * t;
v8f_t t4 = t2 * t2;
v8f_t a = __builtin_elementwise_fma(t, (v8f_t)(0.4960889518260956f), (v8f_t)(0.4960889518260956f));
v8f_t b = __builtin_elementwise_fma(t, (v8f_t)(0.08268153667449951f), (v8f_t)(0.24804484844207764f));
v8f_t c = __builtin_elementwise_fma(t, (v8f_t)(0.004133658949285746f), (v8f_t)(0.02066662348806858f));
v8f_t d = __builtin_elementwise_fma(t, (v8f_t)(9.978221351047978e-05f), (v8f_t)(0.0007011958514340222f));
a = __builtin_elementwise_fma(b, t2, a);
c = __builtin_elementwise_fma(d, t2, c);
v8f_t p = __builtin_elementwise_fma(c, t4, a);
p = p * p;
p = p * p;
wp::vec_t<8, wp::float32> r;
__builtin_memcpy(&r, &p, sizeof(p));
return r;
"""

_DIV8_SNIPPET = """
#pragma clang fp contract(off)
typedef float v8f_t __attribute__((ext_vector_type(8)));
v8f_t va, vb;
__builtin_memcpy(&va, &a, sizeof(va));
__builtin_memcpy(&vb, &b, sizeof(vb));
va = va / vb;
wp::vec_t<8, wp::float32> r;
__builtin_memcpy(&r, &va, sizeof(va));
return r;
"""


@wp.func_native(_EXP8_SNIPPET)
def _exp8(x: vec8) -> vec8: ...


# per-lane min as one vector instruction (Warp's vec min compiles to NaN tests and blends in 4-lane halves):
# a < b ? a : b is vminps' own rule, Warp's min's too (the same bytes); forward compositing 1.09x
_MIN8_SNIPPET = """
typedef float v8f_t __attribute__((ext_vector_type(8)));
v8f_t va, vb;
__builtin_memcpy(&va, &a, sizeof(va));
__builtin_memcpy(&vb, &b, sizeof(vb));
va = va < vb ? va : vb;
wp::vec_t<8, wp::float32> r;
__builtin_memcpy(&r, &va, sizeof(va));
return r;
"""


@wp.func_native(_MIN8_SNIPPET)
def _min8(a: vec8, b: vec8) -> vec8: ...


@wp.func_native(_DIV8_SNIPPET)
def _div8(a: vec8, b: vec8) -> vec8: ...


# a hint to the cache: the REC record of a Gaussian a few list entries ahead (the records are read in tile-list
# order, i.e. at random; at 100 k Gaussians they live in L3, and the load's miss was ~10 % of the forward)
_PREFETCH_SNIPPET = """
__builtin_prefetch((const char*)rec.data + (size_t)i * sizeof(wp::vec_t<16, wp::float32>));
return 0;
"""
PREFETCH_AHEAD = 4


@wp.func_native(_PREFETCH_SNIPPET)
def _prefetch_rec(rec: wp.array(dtype=vec16), i: int) -> int: ...


# the backward's adjoint entries of that Gaussian too (read, added to and written back at random: ~11 % of the
# backward sat on their misses)
_PREFETCH_ADJ_SNIPPET = """
__builtin_prefetch((const char*)m.data + (size_t)i * sizeof(wp::vec_t<2, wp::float32>), 1);
__builtin_prefetch((const char*)c.data + (size_t)i * sizeof(wp::vec_t<3, wp::float32>), 1);
__builtin_prefetch((const char*)o.data + (size_t)i * sizeof(wp::float32), 1);
__builtin_prefetch((const char*)col.data + (size_t)i * sizeof(wp::vec_t<3, wp::float32>), 1);
__builtin_prefetch((const char*)z.data + (size_t)i * sizeof(wp::float32), 1);
return 0;
"""


@wp.func_native(_PREFETCH_ADJ_SNIPPET)
def _prefetch_adj(m: wp.array(dtype=wp.vec2), c: wp.array(dtype=wp.vec3), o: wp.array(dtype=float),
                  col: wp.array(dtype=wp.vec3), z: wp.array(dtype=float), i: int) -> int: ...


# 1 when some lane of a run has dᵀQd <= thr, a live pixel (T >= 0, forward) and its box column (cm = 1): a run
# without one is an exact no-op, so it is skipped before its exp (84 % of the 100 k scene's runs have one)
_ANY8_SNIPPET = """
typedef float v8f_t __attribute__((ext_vector_type(8)));
typedef int v8i_t __attribute__((ext_vector_type(8)));
v8f_t vm, vT, vc;
__builtin_memcpy(&vm, &maha, sizeof(vm));
__builtin_memcpy(&vT, &T, sizeof(vT));
__builtin_memcpy(&vc, &cm, sizeof(vc));
v8i_t k = (vm <= thr) & (vT >= 0.0f) & (vc != 0.0f);
return __builtin_reduce_or(k) != 0;
"""


@wp.func_native(_ANY8_SNIPPET)
def _any8(maha: vec8, thr: float, T: vec8, cm: vec8) -> int: ...


@wp.func
def _exp8_lanes(x: vec8) -> vec8:
    """Warp's exp per lane: the runs of a Gaussian whose cut-off lies beyond ``_exp8``'s domain
    (thr > EXP8_MAX_THR)."""
    r = vec8()
    for j in range(LANES):
        r[j] = wp.exp(x[j])
    return r


@wp.func
def _step8(x: vec8) -> vec8:
    """1 where x >= 0, else 0 (x never NaN)."""
    return 0.5 * (wp.sign(x) + vec8(1.0))


@wp.func
def _hsum8(v: vec8) -> float:
    """Σ of the 8 lanes, a pairwise tree."""
    return ((v[0] + v[4]) + (v[2] + v[6])) + ((v[1] + v[5]) + (v[3] + v[7]))


# the backward's per-Gaussian sums, one pair of rows (run h0, run h0 + 1) each, in a local matrix: rows indexed
# by the run keep them in memory as whole vec8 (held as scalars, clang packs them across the sums, not the lanes)
ACC_X, ACC_Y, ACC_XX, ACC_XY, ACC_YY, ACC_O, ACC_CR, ACC_CG, ACC_CB, ACC_Z = (wp.constant(2 * i) for i in range(10))
acc8 = wp.types.matrix(shape=(20, LANES), dtype=wp.float32)


@wp.func
def _acc_sum(acc: acc8, row: int) -> float:
    return _hsum8(acc[row] + acc[row + 1])


mat88 = wp.types.matrix(shape=(LANES, LANES), dtype=wp.float32)

# the 8 lane sums of 8 vectors at once (the rows of m): three rounds of even + odd lane pairs, 7 adds and 14
# shuffles in place of 8 × 7 scalar adds (fixed order: the same bytes on every machine)
_HSUM8X8_SNIPPET = """
#pragma clang fp contract(off)
typedef float v8f_t __attribute__((ext_vector_type(8)));
v8f_t r[8];
__builtin_memcpy(r, &m, sizeof(r));
v8f_t p0 = __builtin_shufflevector(r[0], r[1], 0, 2, 4, 6, 8, 10, 12, 14) + __builtin_shufflevector(r[0], r[1], 1, 3, 5, 7, 9, 11, 13, 15);
v8f_t p1 = __builtin_shufflevector(r[2], r[3], 0, 2, 4, 6, 8, 10, 12, 14) + __builtin_shufflevector(r[2], r[3], 1, 3, 5, 7, 9, 11, 13, 15);
v8f_t p2 = __builtin_shufflevector(r[4], r[5], 0, 2, 4, 6, 8, 10, 12, 14) + __builtin_shufflevector(r[4], r[5], 1, 3, 5, 7, 9, 11, 13, 15);
v8f_t p3 = __builtin_shufflevector(r[6], r[7], 0, 2, 4, 6, 8, 10, 12, 14) + __builtin_shufflevector(r[6], r[7], 1, 3, 5, 7, 9, 11, 13, 15);
v8f_t q0 = __builtin_shufflevector(p0, p1, 0, 2, 4, 6, 8, 10, 12, 14) + __builtin_shufflevector(p0, p1, 1, 3, 5, 7, 9, 11, 13, 15);
v8f_t q1 = __builtin_shufflevector(p2, p3, 0, 2, 4, 6, 8, 10, 12, 14) + __builtin_shufflevector(p2, p3, 1, 3, 5, 7, 9, 11, 13, 15);
v8f_t s = __builtin_shufflevector(q0, q1, 0, 2, 4, 6, 8, 10, 12, 14) + __builtin_shufflevector(q0, q1, 1, 3, 5, 7, 9, 11, 13, 15);
wp::vec_t<8, wp::float32> out;
__builtin_memcpy(&out, &s, sizeof(s));
return out;
"""


@wp.func_native(_HSUM8X8_SNIPPET)
def _hsum8x8(m: mat88) -> vec8: ...


@wp.func
def _col_mask(xb: int, c0: int, c1: int) -> vec8:
    """1 on the lanes of the run starting at column xb that lie in [c0, c1)."""
    m = vec8()
    for j in range(LANES):
        m[j] = wp.where(xb + j >= c0 and xb + j < c1, 1.0, 0.0)
    return m


@wp.func
def _box_runs(x0: int, c0: int, c1: int, mux: float, q0: float, q1: float):
    """The 8-pixel runs of a tile row that the box columns [c0, c1) meet (runs h0 .. h1-1 of the tile starting
    at x0, at most two) and, for the first two runs from h0: column masks, dx = pixel centre − mean2d, and the
    row-invariant parts q0·dx² and 2·q1·dx of dᵀQd = q0·dx² + 2·q1·dx·dy + q2·dy² (in that float32 order).
    Shared by ``composite`` and ``composite_backward``, so both see the same pairs."""
    h0 = (c0 - x0) // LANES
    h1 = (c1 - 1 - x0) // LANES + 1
    xa = x0 + h0 * LANES
    cm0 = _col_mask(xa, c0, c1)
    cm1 = _col_mask(xa + LANES, c0, c1)
    dx0 = (LANEF + vec8(float(xa) + 0.5)) - vec8(mux)
    dx1 = (LANEF + vec8(float(xa + LANES) + 0.5)) - vec8(mux)
    qa0 = wp.cw_mul(q0 * dx0, dx0)
    qa1 = wp.cw_mul(q0 * dx1, dx1)
    qb0 = (2.0 * q1) * dx0
    qb1 = (2.0 * q1) * dx1
    return h0, h1, cm0, cm1, dx0, dx1, qa0, qa1, qb0, qb1


@wp.func
def _occl_mask(m: vec8, z: float, mesh_depth: wp.array(dtype=float), row: int, xb: int, x1: int) -> vec8:
    """``m`` with 0 on the lanes (columns < x1) where camera z lies behind the mesh surface."""
    r = m
    for j in range(LANES):
        if xb + j < x1:
            if z > mesh_depth[row + xb + j]:
                r[j] = 0.0
    return r


@wp.kernel(enable_backward=False)
def composite(
    tile_begin: int, tiles_x: int, width: int, height: int,
    starts: wp.array(dtype=int), ends: wp.array(dtype=int), gauss_ids: wp.array(dtype=int),
    rec: wp.array(dtype=vec16), extras: int, part: wp.array(dtype=int), has_part: int, background: wp.vec3,
    occl: int, bg_px: wp.array(dtype=wp.vec3), mesh_depth: wp.array(dtype=float),
    n_parts: int, part_acc: wp.array(dtype=float),
    out_rgb: wp.array(dtype=wp.vec3), out_alpha: wp.array(dtype=float), out_depth: wp.array(dtype=float),
    out_median: wp.array(dtype=float), out_normal: wp.array(dtype=wp.vec3), out_part: wp.array(dtype=int),
    out_T: wp.array(dtype=float), out_last: wp.array(dtype=int),
):
    """Front-to-back blending of one tile in 8-pixel runs; per pixel stores final T and the end of its used range.

    Each Gaussian visits the runs of its cut-off ellipse's pixel box in the tile (rows × the one or two runs
    its columns meet); a lane counts iff it lies in the box columns, dᵀQd <= thr, α >= 1/255, the pixel has
    not stopped and (``occl``) the Gaussian is not behind the mesh. A pixel that stopped early (T would fall
    below T_MIN) keeps -T until the tile ends; every 16 Gaussians the tile counts its stopped pixels (runs
    all stopped are skipped, a tile all stopped ends). The Gaussian's attributes are read once per
    (Gaussian, tile) as one packed REC record. ``extras`` = 0 skips the normal, median-depth and part-id
    outputs (left at 0 / 0 / -1): a fit that does not read them saves their per-pair stores."""
    tile = tile_begin + wp.tid()
    rect = _tile_rect(tile, tiles_x, width, height)
    x0 = rect[0]
    x1 = rect[1]
    y0 = rect[2]
    y1 = rect[3]
    start = starts[tile]
    end = ends[tile]
    Ts = state8()
    Rs = state8()
    Gs = state8()
    Bs = state8()
    Ds = state8()
    Ls = state8()  # k + 1 - start of the last blended Gaussian (exact in float32 below 2^24 pairs per tile)
    NX = state8()  # extras: normal, median depth (0: not reached), largest weight and its part id
    NY = state8()
    NZ = state8()
    MED = state8()
    BW = state8()
    PT = state8()
    dead = ivec32()
    for i in range(2 * TILE):
        Ts[i] = vec8(1.0)
        PT[i] = vec8(-1.0)
    n_pix = (x1 - x0) * (y1 - y0)
    for k in range(start, end):
        if k > start and (k - start) % 16 == 0:  # every 16 Gaussians: stopped runs, and is the tile done
            n_done = int(0)
            for i in range(2 * TILE):
                Trow = Ts[i]
                c = int(0)
                for j in range(LANES):
                    c += wp.where(Trow[j] < 0.0, 1, 0)
                dead[i] = c
                n_done += c
            if n_done == n_pix:
                break
        if k + PREFETCH_AHEAD < end:
            _prefetch_rec(rec, gauss_ids[k + PREFETCH_AHEAD])
        g = gauss_ids[k]
        rv = rec[g]
        mux = rv[0]
        muy = rv[1]
        cols = _axis_range_e(mux, rv[7], x0, x1)
        if cols[1] <= cols[0]:
            continue
        rows = _axis_range_e(muy, rv[8], y0, y1)
        q0 = rv[2]
        q1 = rv[3]
        q2 = rv[4]
        o = rv[5]
        thr = rv[6]
        cr = rv[9]
        cg = rv[10]
        cb = rv[11]
        zg = rv[12]
        pgf = float(0.0)
        if extras != 0:
            pgf = float(part[g])
        h0, h1, cm0, cm1, dx0, dx1, qa0, qa1, qb0, qb1 = _box_runs(x0, cols[0], cols[1], mux, q0, q1)
        for py in range(rows[0], rows[1]):
            dy = float(py) + 0.5 - muy
            r2 = (py - y0) * 2
            qc = vec8(q2 * dy * dy)
            for h in range(h0, h1):
                idx = r2 + h
                if dead[idx] == LANES:
                    continue
                cm = cm0
                qa = qa0
                qb = qb0
                if h != h0:
                    cm = cm1
                    qa = qa1
                    qb = qb1
                om = vec8(1.0)
                if occl != 0:
                    om = _occl_mask(om, zg, mesh_depth, py * width, x0 + h * LANES, x1)
                T = Ts[idx]
                maha = qa + qb * dy + qc
                if _any8(maha, thr, T, cm) == 0:
                    continue
                x = -0.5 * maha
                G = _exp8(x)
                if thr > EXP8_MAX_THR:
                    G = _exp8_lanes(x)
                alpha = _min8(vec8(ALPHA_MAX), o * G)
                nT = wp.cw_mul(T, vec8(1.0) - alpha)
                # (no dᵀQd <= thr test: thr exceeds the 1/255 cut by TILE_MARGIN, so a lane beyond it has
                # α < (1/255)·e^(-5e-4), below the α test by far more than the exp's error; EXP8_MIN's clamp
                # gives α <= 1.05·e^(-5.6) < 1/255 for every cut within _exp8's domain)
                ok = wp.cw_mul(_step8(alpha - vec8(ALPHA_MIN)), wp.cw_mul(_step8(T), wp.cw_mul(cm, om)))
                stop = wp.cw_mul(ok, vec8(1.0) - _step8(nT - vec8(T_MIN)))
                act = ok - stop
                wv = wp.cw_mul(wp.cw_mul(alpha, T), act)
                # (no named copy of the new T: a vec8 live into the extras block below costs ~10 %)
                Ts[idx] = wp.cw_mul(act, nT) + wp.cw_mul(vec8(1.0) - act, wp.cw_mul(T, vec8(1.0) - 2.0 * stop))
                Rs[idx] = Rs[idx] + cr * wv
                Gs[idx] = Gs[idx] + cg * wv
                Bs[idx] = Bs[idx] + cb * wv
                Ds[idx] = Ds[idx] + zg * wv
                Ls[idx] = wp.cw_mul(act, vec8(float(k + 1 - start))) + wp.cw_mul(vec8(1.0) - act, Ls[idx])
                if extras != 0:
                    NX[idx] = NX[idx] + rv[13] * wv
                    NY[idx] = NY[idx] + rv[14] * wv
                    NZ[idx] = NZ[idx] + rv[15] * wv
                    med = MED[idx]
                    # the first blended Gaussian whose new T is <= 0.5 (median 0: not reached yet)
                    MED[idx] = med + zg * wp.cw_mul(wp.cw_mul(act, _step8(vec8(0.5) - Ts[idx])), _step8(-med))
                    if has_part != 0:  # (without part ids the output is -1: no largest weight to track)
                        bw = BW[idx]
                        up = wp.cw_mul(act, vec8(1.0) - _step8(bw - wv))  # a strictly larger weight
                        BW[idx] = wp.cw_mul(up, wv) + wp.cw_mul(vec8(1.0) - up, bw)
                        PT[idx] = up * pgf + wp.cw_mul(vec8(1.0) - up, PT[idx])
                if n_parts > 0:
                    for j in range(LANES):
                        w = wv[j]
                        if w > 0.0:
                            part_acc[part[g] * width * height + py * width + x0 + h * LANES + j] += w
    for py in range(y0, y1):
        for px in range(x0, x1):
            p = py * width + px
            idx = (py - y0) * 2 + (px - x0) // LANES
            j = (px - x0) % LANES
            Tf = wp.abs(Ts[idx, j])
            out_T[p] = Tf
            out_last[p] = start + int(Ls[idx, j])
            acc = 1.0 - Tf
            rgb = wp.vec3(Rs[idx, j], Gs[idx, j], Bs[idx, j])
            if occl != 0:
                out_rgb[p] = rgb + Tf * bg_px[p]
            else:
                out_rgb[p] = rgb + Tf * background
            out_alpha[p] = acc
            out_depth[p] = wp.where(acc >= DEPTH_ALPHA_MIN, Ds[idx, j] / wp.max(acc, 1.0e-8), 0.0)
            out_median[p] = MED[idx, j]
            out_normal[p] = wp.vec3(NX[idx, j], NY[idx, j], NZ[idx, j])
            if acc < PART_ALPHA_MIN or has_part == 0 or extras == 0:
                out_part[p] = -1
            else:
                out_part[p] = int(PT[idx, j])


@wp.kernel(enable_backward=False)
def composite_backward(
    tile_begin: int, tiles_x: int, width: int, height: int,
    starts: wp.array(dtype=int), gauss_ids: wp.array(dtype=int), rec: wp.array(dtype=vec16),
    background: wp.vec3, occl: int, bg_px: wp.array(dtype=wp.vec3), mesh_depth: wp.array(dtype=float),
    out_depth: wp.array(dtype=float), out_T: wp.array(dtype=float),
    out_last: wp.array(dtype=int), v_rgb: wp.array(dtype=wp.vec3), v_alpha: wp.array(dtype=float),
    v_depth: wp.array(dtype=float), has_depth: int,
    adj_mean2d: wp.array(dtype=wp.vec2), adj_conic: wp.array(dtype=wp.vec3), adj_opacity: wp.array(dtype=float),
    adj_colors: wp.array(dtype=wp.vec3), adj_depth: wp.array(dtype=float),
):
    """Back-to-front adjoint of ``composite`` for one tile, in the same 8-pixel runs and masks (the same α,
    bit for bit): T_i is recovered as T_{i+1} / (1 - α_i).

    Per pixel L = Σ α_i T_i f_i + T_N g_T with f_i = v_rgb·c_i + g_z z_i and g_T = v_rgb·bg - ∂L/∂alpha;
    the running suffix S = Σ_{j>i} α_j T_j f_j + T_N g_T gives ∂L/∂α_i = T_i f_i - S / (1 - α_i).
    Each Gaussian's adjoints are summed per lane over the tile's runs, then across the lanes, and written once.
    """
    tile = tile_begin + wp.tid()
    rect = _tile_rect(tile, tiles_x, width, height)
    x0 = rect[0]
    x1 = rect[1]
    y0 = rect[2]
    y1 = rect[3]
    start = starts[tile]
    last_max = start
    RT = state8()  # running T
    RS = state8()  # running suffix S
    VR = state8()  # v_rgb
    VG = state8()
    VB = state8()
    GZ = state8()  # g_z
    LR = state8()  # out_last - start
    rl = ivec16()  # per row: the largest out_last
    for py in range(y0, y1):
        row_max = start
        for px in range(x0, x1):
            p = py * width + px
            idx = (py - y0) * 2 + (px - x0) // LANES
            j = (px - x0) % LANES
            la = out_last[p]
            row_max = wp.max(row_max, la)
            Tf = out_T[p]
            acc = 1.0 - Tf
            gz = float(0.0)
            g_acc = v_alpha[p]
            if acc >= DEPTH_ALPHA_MIN:
                gz = v_depth[p] / acc
                g_acc = g_acc - v_depth[p] * out_depth[p] / acc
            bgp = background
            if occl != 0:
                bgp = bg_px[p]
            gc = v_rgb[p]
            RT[idx, j] = Tf
            RS[idx, j] = Tf * (wp.dot(gc, bgp) - g_acc)
            VR[idx, j] = gc[0]
            VG[idx, j] = gc[1]
            VB[idx, j] = gc[2]
            GZ[idx, j] = gz
            LR[idx, j] = float(la - start)
        rl[py - y0] = row_max
        last_max = wp.max(last_max, row_max)
    for kk in range(last_max - start):
        k = last_max - 1 - kk
        if k - PREFETCH_AHEAD >= start:
            ga = gauss_ids[k - PREFETCH_AHEAD]
            _prefetch_rec(rec, ga)
            _prefetch_adj(adj_mean2d, adj_conic, adj_opacity, adj_colors, adj_depth, ga)
        g = gauss_ids[k]
        rv = rec[g]
        mux = rv[0]
        muy = rv[1]
        cols = _axis_range_e(mux, rv[7], x0, x1)
        if cols[1] <= cols[0]:
            continue
        rows = _axis_range_e(muy, rv[8], y0, y1)
        q0 = rv[2]
        q1 = rv[3]
        q2 = rv[4]
        o = rv[5]
        thr = rv[6]
        cr = rv[9]
        cg = rv[10]
        cb = rv[11]
        z = rv[12]
        kr1 = vec8(float(k - start) + 1.0)
        h0, h1, cm0, cm1, dx0, dx1, qa0, qa1, qb0, qb1 = _box_runs(x0, cols[0], cols[1], mux, q0, q1)
        # per-lane sums of v_m·dx, v_m·dy, v_m·dx², v_m·dx·dy, v_m·dy² (v_m = ∂L/∂(dᵀQd)), of ∂L/∂o and of the
        # colour / depth weights
        sums = acc8()  # row 2·i + h - h0: sum i over run h of the box
        touched = int(0)
        for py in range(rows[0], rows[1]):
            if k >= rl[py - y0]:  # every pixel of the row stopped before k
                continue
            touched = 1
            dy = float(py) + 0.5 - muy
            r2 = (py - y0) * 2
            qc = vec8(q2 * dy * dy)
            for h in range(h0, h1):
                idx = r2 + h
                cm = cm0
                qa = qa0
                qb = qb0
                dx = dx0
                if h != h0:
                    cm = cm1
                    qa = qa1
                    qb = qb1
                    dx = dx1
                om = vec8(1.0)
                if occl != 0:
                    om = _occl_mask(om, z, mesh_depth, py * width, x0 + h * LANES, x1)
                maha = qa + qb * dy + qc
                lr = LR[idx] - kr1
                if _any8(maha, thr, lr, cm) == 0:  # no lane the forward blended at k (its used range ends past k)
                    continue
                x = -0.5 * maha
                G = _exp8(x)
                if thr > EXP8_MAX_THR:
                    G = _exp8_lanes(x)
                oG = o * G
                alpha = _min8(vec8(ALPHA_MAX), oG)
                # counts iff the forward blended it: k below the pixel's used range, α >= 1/255 (hence in the
                # ellipse: see ``composite``)
                valid = wp.cw_mul(_step8(alpha - vec8(ALPHA_MIN)), wp.cw_mul(_step8(lr), wp.cw_mul(cm, om)))
                one_minus = vec8(1.0) - alpha
                rT = RT[idx]
                T = _div8(rT, one_minus)
                w = wp.cw_mul(alpha, T)
                gr = VR[idx]
                gg = VG[idx]
                gb = VB[idx]
                f = gr * cr + gg * cg + gb * cb
                gzv = GZ[idx]
                if has_depth != 0:  # 0: no depth cotangent (a loss on rgb / alpha only), g_z = 0 everywhere
                    f = f + gzv * z
                S = RS[idx]
                v_a = wp.cw_mul(T, f) - _div8(S, one_minus)
                inv = vec8(1.0) - valid
                RS[idx] = wp.cw_mul(valid, S + wp.cw_mul(w, f)) + wp.cw_mul(inv, S)
                RT[idx] = wp.cw_mul(valid, T) + wp.cw_mul(inv, rT)
                wv = wp.cw_mul(w, valid)
                hh = h - h0
                sums[ACC_CR + hh] = sums[ACC_CR + hh] + wp.cw_mul(wv, gr)
                sums[ACC_CG + hh] = sums[ACC_CG + hh] + wp.cw_mul(wv, gg)
                sums[ACC_CB + hh] = sums[ACC_CB + hh] + wp.cw_mul(wv, gb)
                if has_depth != 0:
                    sums[ACC_Z + hh] = sums[ACC_Z + hh] + wp.cw_mul(wv, gzv)
                # α = o·G below ALPHA_MAX carries gradients to o and the Gaussian's shape
                va = wp.cw_mul(wp.cw_mul(v_a, valid), vec8(1.0) - _step8(oG - vec8(ALPHA_MAX)))
                sums[ACC_O + hh] = sums[ACC_O + hh] + wp.cw_mul(va, G)
                v_m = -0.5 * wp.cw_mul(alpha, va)
                vmdx = wp.cw_mul(v_m, dx)
                sums[ACC_X + hh] = sums[ACC_X + hh] + vmdx
                sums[ACC_Y + hh] = sums[ACC_Y + hh] + v_m * dy
                sums[ACC_XX + hh] = sums[ACC_XX + hh] + wp.cw_mul(vmdx, dx)
                sums[ACC_XY + hh] = sums[ACC_XY + hh] + vmdx * dy
                sums[ACC_YY + hh] = sums[ACC_YY + hh] + v_m * (dy * dy)
        if touched != 0:
            m8 = mat88()
            for i in range(LANES):
                m8[i] = sums[2 * i] + sums[2 * i + 1]
            s8 = _hsum8x8(m8)
            sx = s8[0]
            sy = s8[1]
            adj_mean2d[g] += wp.vec2(-2.0 * (q0 * sx + q1 * sy), -2.0 * (q1 * sx + q2 * sy))
            adj_conic[g] += wp.vec3(s8[2], 2.0 * s8[3], s8[4])
            adj_opacity[g] += s8[5]
            adj_colors[g] += wp.vec3(s8[6], s8[7], _acc_sum(sums, ACC_CB))
            adj_depth[g] += _acc_sum(sums, ACC_Z)
