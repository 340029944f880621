"""Warp kernels of the 2DGS surfel mode (``rasterize(..., mode="surfel")``): projection, compositing, backward.

Each Gaussian is an oriented disk: tangent axes R[:, 0]·s₀, R[:, 1]·s₁ (s = exp(log_scales[:, :2])), normal
R[:, 2]; log_scales[:, 2] is ignored. With M = K·[a, b, t] (a, b the scaled tangent axes and t the centre,
all in the camera frame; K the intrinsics) the splat point (u, v) (in σ units) projects to M·(u, v, 1).
Rows Tu, Tv, Tw of M give, for the pixel centre (x, y), the planes hu = x·Tw − Tu, hv = y·Tw − Tv; their
intersection (u, v, 1) ∝ hu × hv is where the pixel ray meets the splat plane (2DGS, Huang et al. 2024).

Per pair: ρ3 = u² + v², ρ2 = 2·|pixel − projected centre|² (the 2DGS screen-space low-pass, filter
σ = 1/√2 px), ρ = min(ρ3, ρ2); the pair counts iff α = min(0.99, o·exp(−ρ/2)) >= 1/255 (the only cut-off:
ρ <= cut = 2 ln(255 o), the opacity-aware extent); its
depth is the camera z of the ray–plane intersection, Tw·(u, v, 1), where ρ3 <= ρ2, else the centre z.
Depth distortion per pixel: Σ_{i>j} wᵢ wⱼ (zᵢ − zⱼ)² (camera z, not NDC; scene units²). Mesh occlusion
tests the pair depth (where the pixel ray meets the disk), not the centre z as the 3DGS mode does.

Binning reuses ``kernels.count_tiles``/``emit_tiles`` with a per-Gaussian axis-aligned ellipse that
circumscribes the union of the √cut-σ disk's screen bounding box (exact, from the dual conic
M·diag(1,1,−1)·Mᵀ of the disk boundary) and the low-pass disk of radius √(cut/2) px, so no counting pair is
missed.
"""

from __future__ import annotations

import warp as wp

from . import kernels as K

SURFEL_LOWPASS = wp.constant(2.0)      # ρ2 = 2·d² (2DGS FilterInvSquare)
LOWPASS_MARGIN = wp.constant(1.0e-3)   # px added to the low-pass radius √(cut/2) (beyond it ρ2 > cut)
BOX_MARGIN = wp.constant(0.5)          # px added to the binning box half extents
PARALLEL_EPS = wp.constant(1.0e-12)


@wp.kernel
def surfel_project(
    means: wp.array(dtype=wp.vec3), log_scales: wp.array(dtype=wp.vec3), quats: wp.array(dtype=wp.vec4),
    logits: wp.array(dtype=float), oscale: wp.array(dtype=float), sh: wp.array2d(dtype=wp.vec3),
    rot: wp.mat33, trans: wp.vec3, cam_centre: wp.vec3, fx: float, fy: float, cx: float, cy: float,
    width: int, height: int, degree: int, near: float, i_begin: int,
    mean2d: wp.array(dtype=wp.vec2), tu: wp.array(dtype=wp.vec3), tv: wp.array(dtype=wp.vec3),
    tw: wp.array(dtype=wp.vec3), depth: wp.array(dtype=float), opacity: wp.array(dtype=float),
    colors: wp.array(dtype=wp.vec3), normals: wp.array(dtype=wp.vec3), radii: wp.array(dtype=int),
    bin_mu: wp.array(dtype=wp.vec2), bin_conic: wp.array(dtype=wp.vec3), cutoff: wp.array(dtype=float),
):
    """Per surfel (from ``i_begin``): projected centre, rows Tu, Tv, Tw of M, camera z, opacity, colour,
    camera-facing world normal, radius and the binning ellipse (cutoff 1, or −1 when culled)."""
    i = i_begin + wp.tid()
    m = means[i]
    t = rot * m + trans
    z = t[2]
    radii[i] = 0
    cutoff[i] = -1.0
    if z <= near:
        return
    o = 1.0 / (1.0 + wp.exp(-logits[i])) * oscale[i]
    if 255.0 * o <= 1.0:  # α < 1/255 everywhere
        return
    cut = 2.0 * wp.log(255.0 * o)  # opacity-aware extent: o·exp(-cut/2) = 1/255
    R = K._quat_to_mat(quats[i])
    ls = log_scales[i]
    a = rot * wp.vec3(R[0, 0], R[1, 0], R[2, 0]) * wp.exp(ls[0])
    b = rot * wp.vec3(R[0, 1], R[1, 1], R[2, 1]) * wp.exp(ls[1])
    row_u = wp.vec3(fx * a[0] + cx * a[2], fx * b[0] + cx * b[2], fx * t[0] + cx * t[2])
    row_v = wp.vec3(fy * a[1] + cy * a[2], fy * b[1] + cy * b[2], fy * t[1] + cy * t[2])
    row_w = wp.vec3(a[2], b[2], t[2])
    # boundary ρ3 = cut: dual conic C* = M3 diag(1, 1, -1) M3ᵀ with M3 = M diag(√cut, √cut, 1)
    c22 = cut * (row_w[0] * row_w[0] + row_w[1] * row_w[1]) - row_w[2] * row_w[2]
    if c22 >= 0.0:  # the cut disk reaches the camera plane: no bounded image
        return
    c02 = cut * (row_u[0] * row_w[0] + row_u[1] * row_w[1]) - row_u[2] * row_w[2]
    c12 = cut * (row_v[0] * row_w[0] + row_v[1] * row_w[1]) - row_v[2] * row_w[2]
    c00 = cut * (row_u[0] * row_u[0] + row_u[1] * row_u[1]) - row_u[2] * row_u[2]
    c11 = cut * (row_v[0] * row_v[0] + row_v[1] * row_v[1]) - row_v[2] * row_v[2]
    xc = c02 / c22
    yc = c12 / c22
    ex = wp.sqrt(wp.max(xc * xc - c00 / c22, 1.0e-4))
    ey = wp.sqrt(wp.max(yc * yc - c11 / c22, 1.0e-4))
    u = row_u[2] / z
    v = row_v[2] / z
    r2 = wp.sqrt(cut / SURFEL_LOWPASS) + LOWPASS_MARGIN
    x_lo = wp.min(xc - ex, u - r2)
    x_hi = wp.max(xc + ex, u + r2)
    y_lo = wp.min(yc - ey, v - r2)
    y_hi = wp.max(yc + ey, v + r2)
    hx = 0.5 * (x_hi - x_lo) + BOX_MARGIN
    hy = 0.5 * (y_hi - y_lo) + BOX_MARGIN
    bx = 0.5 * (x_hi + x_lo)
    by = 0.5 * (y_hi + y_lo)
    if bx + hx <= 0.0 or bx - hx >= float(width) or by + hy <= 0.0 or by - hy >= float(height):
        return
    mean2d[i] = wp.vec2(u, v)
    tu[i] = row_u
    tv[i] = row_v
    tw[i] = row_w
    depth[i] = z
    opacity[i] = o
    radii[i] = int(wp.ceil(wp.max(hx, hy)))
    bin_mu[i] = wp.vec2(bx, by)
    bin_conic[i] = wp.vec3(0.5 / (hx * hx), 0.0, 0.5 / (hy * hy))  # circumscribes the box (corners at 1)
    cutoff[i] = 1.0

    dirv = m - cam_centre
    col = K._eval_sh(sh, i, degree, wp.normalize(dirv)) + wp.vec3(0.5, 0.5, 0.5)
    colors[i] = wp.vec3(wp.max(col[0], 0.0), wp.max(col[1], 0.0), wp.max(col[2], 0.0))
    n = wp.vec3(R[0, 2], R[1, 2], R[2, 2])
    if wp.dot(cam_centre - m, n) < 0.0:
        n = -n
    normals[i] = n


@wp.func
def _surfel_eval(pix: wp.vec2, mu: wp.vec2, row_u: wp.vec3, row_v: wp.vec3, row_w: wp.vec3) -> wp.vec4:
    """(u, v, ρ, z) of one (surfel, pixel) pair; ρ = 1e30 when the ray is parallel to the plane."""
    hu = pix[0] * row_w - row_u
    hv = pix[1] * row_w - row_v
    c = wp.cross(hu, hv)
    if wp.abs(c[2]) < PARALLEL_EPS:
        return wp.vec4(0.0, 0.0, 1.0e30, 0.0)
    u = c[0] / c[2]
    v = c[1] / c[2]
    rho3 = u * u + v * v
    d = mu - pix
    rho2 = SURFEL_LOWPASS * wp.dot(d, d)
    if rho3 <= rho2:
        return wp.vec4(u, v, rho3, row_w[0] * u + row_w[1] * v + row_w[2])
    return wp.vec4(u, v, rho2, row_w[2])


@wp.kernel
def surfel_composite(
    tile_begin: int, tiles_x: int, width: int, height: int,
    starts: wp.array(dtype=int), ends: wp.array(dtype=int), gauss_ids: wp.array(dtype=int),
    mean2d: wp.array(dtype=wp.vec2), tu: wp.array(dtype=wp.vec3), tv: wp.array(dtype=wp.vec3),
    tw: wp.array(dtype=wp.vec3), bin_mu: wp.array(dtype=wp.vec2), bin_conic: wp.array(dtype=wp.vec3),
    opacity: wp.array(dtype=float), cutoff: wp.array(dtype=float), colors: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3), part: wp.array(dtype=int), has_part: int, background: wp.vec3,
    best_w: wp.array(dtype=float), done: wp.array(dtype=int), run_D2: wp.array(dtype=float),
    occl: int, bg_px: wp.array(dtype=wp.vec3), mesh_depth: wp.array(dtype=float),
    n_parts: int, part_acc: wp.array(dtype=float),
    out_rgb: wp.array(dtype=wp.vec3), out_alpha: wp.array(dtype=float), out_depth: wp.array(dtype=float),
    out_median: wp.array(dtype=float), out_normal: wp.array(dtype=wp.vec3), out_part: wp.array(dtype=int),
    out_dist: wp.array(dtype=float), out_T: wp.array(dtype=float), out_last: wp.array(dtype=int),
):
    """Front-to-back surfel blending of one tile (same loop and early stop as ``kernels.composite``)."""
    tile = tile_begin + wp.tid()
    rect = K._tile_rect(tile, tiles_x, width, height)
    x0 = rect[0]
    x1 = rect[1]
    y0 = rect[2]
    y1 = rect[3]
    start = starts[tile]
    end = ends[tile]
    K._clear_tile(rect, width, start, out_T, out_rgb, out_depth, out_median, out_normal, out_part, out_last, best_w)
    for py in range(y0, y1):
        for px in range(x0, x1):
            p = py * width + px
            out_dist[p] = 0.0
            run_D2[p] = 0.0
            done[p] = 0
    n_pix = (x1 - x0) * (y1 - y0)
    n_done = int(0)
    for k in range(start, end):
        if n_done == n_pix:
            break
        g = gauss_ids[k]
        bmu = bin_mu[g]
        bq = bin_conic[g]
        thr = cutoff[g] * (1.0 + K.TILE_MARGIN) + K.TILE_MARGIN
        mu = mean2d[g]
        ru = tu[g]
        rv = tv[g]
        rw = tw[g]
        o = opacity[g]
        rows = K._rows_of(bmu, bq, thr, y0, y1)
        for py in range(rows[0], rows[1]):
            span = K._row_span(bmu, bq, thr, py, x0, x1)
            for px in range(span[0], span[1]):
                p = py * width + px
                if done[p] != 0:
                    continue
                e = _surfel_eval(wp.vec2(float(px) + 0.5, float(py) + 0.5), mu, ru, rv, rw)
                if occl != 0:
                    if e[3] > mesh_depth[p]:  # the ray meets this disk behind the mesh surface
                        continue
                alpha = K._pair_alpha(e[2], o)
                if alpha == 0.0:
                    continue
                T = out_T[p]
                next_T = T * (1.0 - alpha)
                if next_T < K.T_MIN:
                    done[p] = 1
                    n_done += 1
                    continue
                w = alpha * T
                zi = e[3]
                D = out_depth[p]
                out_dist[p] += w * (zi * zi * (1.0 - T) + run_D2[p] - 2.0 * zi * D)
                run_D2[p] += w * zi * zi
                out_rgb[p] += w * colors[g]
                out_depth[p] = D + w * zi
                out_normal[p] += w * normals[g]
                if out_median[p] == 0.0 and next_T <= 0.5:
                    out_median[p] = zi
                if w > best_w[p]:
                    best_w[p] = w
                    out_part[p] = part[g]
                if n_parts > 0:
                    part_acc[part[g] * width * height + p] += w
                out_T[p] = next_T
                out_last[p] = k + 1
    for py in range(y0, y1):
        for px in range(x0, x1):
            p = py * width + px
            T = out_T[p]
            acc = 1.0 - T
            if occl != 0:
                out_rgb[p] = out_rgb[p] + T * bg_px[p]
            else:
                out_rgb[p] = out_rgb[p] + T * background
            out_alpha[p] = acc
            # run_D2 keeps Σ w z² and out_depth (before the division) Σ w z: the backward needs both
            out_depth[p] = wp.where(acc >= K.DEPTH_ALPHA_MIN, out_depth[p] / wp.max(acc, 1.0e-8), 0.0)
            if acc < K.PART_ALPHA_MIN or has_part == 0:
                out_part[p] = -1


@wp.kernel
def surfel_composite_backward(
    tile_begin: int, tiles_x: int, width: int, height: int,
    starts: wp.array(dtype=int), gauss_ids: wp.array(dtype=int),
    mean2d: wp.array(dtype=wp.vec2), tu: wp.array(dtype=wp.vec3), tv: wp.array(dtype=wp.vec3),
    tw: wp.array(dtype=wp.vec3), bin_mu: wp.array(dtype=wp.vec2), bin_conic: wp.array(dtype=wp.vec3),
    opacity: wp.array(dtype=float), cutoff: wp.array(dtype=float), colors: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3), background: wp.vec3,
    occl: int, bg_px: wp.array(dtype=wp.vec3), mesh_depth: wp.array(dtype=float),
    out_depth: wp.array(dtype=float), out_D2: wp.array(dtype=float), out_T: wp.array(dtype=float),
    out_last: wp.array(dtype=int), v_rgb: wp.array(dtype=wp.vec3), v_alpha: wp.array(dtype=float),
    v_depth: wp.array(dtype=float), v_normal: wp.array(dtype=wp.vec3), v_dist: wp.array(dtype=float),
    run_T: wp.array(dtype=float), run_S: wp.array(dtype=float), g_z: wp.array(dtype=float),
    adj_mean2d: wp.array(dtype=wp.vec2), adj_tu: wp.array(dtype=wp.vec3), adj_tv: wp.array(dtype=wp.vec3),
    adj_tw: wp.array(dtype=wp.vec3), adj_opacity: wp.array(dtype=float), adj_colors: wp.array(dtype=wp.vec3),
    adj_normals: wp.array(dtype=wp.vec3),
):
    """Back-to-front adjoint of ``surfel_composite``. Per pixel L = Σ wᵢ fᵢ + T_N g_T + distortion with
    fᵢ = v_rgb·cᵢ + g_z zᵢ + v_n·nᵢ + v_dist·(zᵢ² A + D2 − 2 zᵢ D) (A, D, D2: the pixel's totals Σw, Σwz,
    Σwz²; the quadratic distortion's derivative in wᵢ), and ∂dist/∂zᵢ = 2 wᵢ (zᵢ A − D)."""
    tile = tile_begin + wp.tid()
    rect = K._tile_rect(tile, tiles_x, width, height)
    x0 = rect[0]
    x1 = rect[1]
    y0 = rect[2]
    y1 = rect[3]
    start = starts[tile]
    last_max = start
    for py in range(y0, y1):
        for px in range(x0, x1):
            p = py * width + px
            T = out_T[p]
            acc = 1.0 - T
            gz = float(0.0)
            g_acc = v_alpha[p]
            if acc >= K.DEPTH_ALPHA_MIN:
                gz = v_depth[p] / acc
                g_acc = g_acc - v_depth[p] * out_depth[p] / acc
            g_z[p] = gz
            run_T[p] = T
            bgp = background
            if occl != 0:
                bgp = bg_px[p]
            run_S[p] = T * (wp.dot(v_rgb[p], bgp) - g_acc)
            last_max = wp.max(last_max, out_last[p])
    for kk in range(last_max - start):
        k = last_max - 1 - kk
        g = gauss_ids[k]
        bmu = bin_mu[g]
        bq = bin_conic[g]
        thr = cutoff[g] * (1.0 + K.TILE_MARGIN) + K.TILE_MARGIN
        mu = mean2d[g]
        ru = tu[g]
        rv = tv[g]
        rw = tw[g]
        o = opacity[g]
        col = colors[g]
        nrm = normals[g]
        a_mu = wp.vec2(0.0)
        a_u = wp.vec3(0.0)
        a_v = wp.vec3(0.0)
        a_w = wp.vec3(0.0)
        a_o = float(0.0)
        a_c = wp.vec3(0.0)
        a_n = wp.vec3(0.0)
        touched = int(0)
        rows = K._rows_of(bmu, bq, thr, y0, y1)
        for py in range(rows[0], rows[1]):
            span = K._row_span(bmu, bq, thr, py, x0, x1)
            for px in range(span[0], span[1]):
                p = py * width + px
                if k >= out_last[p]:
                    continue
                pix = wp.vec2(float(px) + 0.5, float(py) + 0.5)
                hu = pix[0] * rw - ru
                hv = pix[1] * rw - rv
                c = wp.cross(hu, hv)
                if wp.abs(c[2]) < PARALLEL_EPS:
                    continue
                u = c[0] / c[2]
                v = c[1] / c[2]
                rho3 = u * u + v * v
                d = mu - pix
                rho2 = SURFEL_LOWPASS * wp.dot(d, d)
                use3 = rho3 <= rho2
                rho = wp.where(use3, rho3, rho2)
                zi = wp.where(use3, rw[0] * u + rw[1] * v + rw[2], rw[2])
                if occl != 0:
                    if zi > mesh_depth[p]:
                        continue
                alpha = K._pair_alpha(rho, o)
                if alpha == 0.0:
                    continue
                touched = 1
                one_minus = 1.0 - alpha
                T = run_T[p] / one_minus
                w = alpha * T
                A = 1.0 - out_T[p]
                Dt = out_depth[p] * A
                vd = v_dist[p]
                gc = v_rgb[p]
                gn = v_normal[p]
                f = wp.dot(gc, col) + g_z[p] * zi + wp.dot(gn, nrm) + vd * (zi * zi * A + out_D2[p] - 2.0 * zi * Dt)
                S = run_S[p]
                v_a = T * f - S / one_minus
                run_S[p] = S + w * f
                run_T[p] = T
                a_c += w * gc
                a_n += w * gn
                v_z = w * g_z[p] + vd * 2.0 * w * (zi * A - Dt)
                v_uu = float(0.0)
                v_vv = float(0.0)
                if use3:
                    a_w += v_z * wp.vec3(u, v, 1.0)
                    v_uu = v_z * rw[0]
                    v_vv = v_z * rw[1]
                else:
                    a_w += wp.vec3(0.0, 0.0, v_z)
                G = wp.exp(-0.5 * rho)
                if o * G < K.ALPHA_MAX:
                    a_o += v_a * G
                    v_rho = -0.5 * alpha * v_a
                    if use3:
                        v_uu += 2.0 * u * v_rho
                        v_vv += 2.0 * v * v_rho
                    else:
                        a_mu += (2.0 * SURFEL_LOWPASS * v_rho) * d
                if v_uu != 0.0 or v_vv != 0.0:
                    inv = 1.0 / c[2]
                    v_c = wp.vec3(v_uu * inv, v_vv * inv, -(v_uu * u + v_vv * v) * inv)
                    v_hu = wp.cross(hv, v_c)
                    v_hv = wp.cross(v_c, hu)
                    a_u -= v_hu
                    a_v -= v_hv
                    a_w += pix[0] * v_hu + pix[1] * v_hv
        if touched != 0:
            adj_mean2d[g] += a_mu
            adj_tu[g] += a_u
            adj_tv[g] += a_v
            adj_tw[g] += a_w
            adj_opacity[g] += a_o
            adj_colors[g] += a_c
            adj_normals[g] += a_n
