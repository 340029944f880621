"""Warp kernels of the gsplat-compatible rasteriser: tile intersection and compositing with gsplat 1.5's rules.

Same pipeline as ``splatbridge.nodes.render.kernels`` (depth sort, tile lists, per-tile front-to-back
compositing visiting only each Gaussian's footprint, hand-written back-to-front adjoint), but with gsplat's
per-pixel rules so images and gradients match ``gsplat.cuda._torch_impl``:

- tiles: the axis-aligned box of the per-axis ``radii`` (gsplat ``isect_tiles``), not the ellipse;
- a pair counts when σ = ½(a dx² + c dy²) + b dx dy >= 0 and α = min(0.999, o e^{-σ}) >= 1/255, with no 3σ
  cut (inside the listed tiles);
- a pixel stops (exclusive) when the next transmittance would be <= 1e-4;
- 4 channels per launch (``wp.vec4``; the autograd layer runs groups of 4 for more, padding with zeros),
  a per-image background.

Images are flattened: index ``i·N + g`` for image i and Gaussian g; pixel ``(i·H + y)·W + x``. One launch
thread per (image, tile); concurrent launches must not share adjoint buffers (Warp's CPU atomics are plain adds).
"""

from __future__ import annotations

import warp as wp

from splatbridge.nodes import _native
from splatbridge.nodes.render.kernels import _quat_to_mat, tile_ranges  # noqa: F401  (same maths: one home, render.kernels)


_native.warp()

ALPHA_THRESHOLD = wp.constant(1.0 / 255.0)  # gsplat ALPHA_THRESHOLD
ALPHA_MAX = wp.constant(0.999)  # gsplat's α clamp
T_EPS = wp.constant(1.0e-4)  # gsplat: a pixel is done when next T <= 1e-4
SPAN_SLACK = wp.constant(1.0e-3)  # relative slack of the footprint, so rounding never drops a pixel


@wp.func
def _tile_box(mu: wp.vec2, rx: int, ry: int, tile: int, tiles_x: int, tiles_y: int) -> wp.vec4i:
    """gsplat ``isect_tiles``: tiles [x0, x1) × [y0, y1) of the radius box, in float32 like its kernel."""
    tx = mu[0] / float(tile)
    ty = mu[1] / float(tile)
    trx = float(rx) / float(tile)
    try_ = float(ry) / float(tile)
    x0 = wp.clamp(int(wp.floor(tx - trx)), 0, tiles_x)
    x1 = wp.clamp(int(wp.ceil(tx + trx)), 0, tiles_x)
    y0 = wp.clamp(int(wp.floor(ty - try_)), 0, tiles_y)
    y1 = wp.clamp(int(wp.ceil(ty + try_)), 0, tiles_y)
    return wp.vec4i(x0, x1, y0, y1)


@wp.kernel
def count_tiles(k_begin: int, means2d: wp.array(dtype=wp.vec2), radii: wp.array2d(dtype=int), tile: int, tiles_x: int,
                tiles_y: int, counts: wp.array(dtype=int)):
    k = k_begin + wp.tid()
    rx = radii[k, 0]
    ry = radii[k, 1]
    if rx <= 0 or ry <= 0:
        counts[k] = 0
        return
    b = _tile_box(means2d[k], rx, ry, tile, tiles_x, tiles_y)
    counts[k] = (b[1] - b[0]) * (b[3] - b[2])


@wp.kernel
def emit_tiles(k_begin: int, means2d: wp.array(dtype=wp.vec2), radii: wp.array2d(dtype=int), tile: int, tiles_x: int,
               tiles_y: int, n_per_image: int, offsets: wp.array(dtype=int), keys: wp.array(dtype=int),
               ids: wp.array(dtype=int)):
    """(image·n_tiles + tile, flat id) for every tile of the box, at ``offsets[k]`` (laid out in depth order)."""
    k = k_begin + wp.tid()
    rx = radii[k, 0]
    ry = radii[k, 1]
    if rx <= 0 or ry <= 0:
        return
    b = _tile_box(means2d[k], rx, ry, tile, tiles_x, tiles_y)
    base = (k // n_per_image) * tiles_x * tiles_y
    j = offsets[k]
    for y in range(b[2], b[3]):
        for x in range(b[0], b[1]):
            keys[j] = base + y * tiles_x + x
            ids[j] = k
            j += 1


@wp.kernel
def depth_keys(depths: wp.array(dtype=float), radii: wp.array2d(dtype=int), keys: wp.array(dtype=float),
               values: wp.array(dtype=int)):
    k = wp.tid()
    keys[k] = wp.where(radii[k, 0] > 0 and radii[k, 1] > 0, depths[k], 3.0e38)
    values[k] = k


@wp.func
def _footprint_thr(o: float) -> float:
    """Mahalanobis bound 2σ of α >= 1/255 (-1: the Gaussian never reaches it), with slack."""
    if o < ALPHA_THRESHOLD:
        return -1.0
    thr = 2.0 * wp.log(o / ALPHA_THRESHOLD)
    return thr * (1.0 + SPAN_SLACK) + SPAN_SLACK


@wp.func
def _rows_of(mu: wp.vec2, q: wp.vec3, thr: float, y0: int, y1: int) -> wp.vec2i:
    det = q[0] * q[2] - q[1] * q[1]
    ey = wp.sqrt(thr * q[0] / det)
    r0 = wp.max(int(wp.ceil(mu[1] - ey - 0.5)) - 1, y0)
    r1 = wp.min(int(wp.floor(mu[1] + ey - 0.5)) + 2, y1)
    return wp.vec2i(r0, r1)


@wp.func
def _row_span(mu: wp.vec2, q: wp.vec3, thr: float, py: int, x0: int, x1: int) -> wp.vec2i:
    dy = float(py) + 0.5 - mu[1]
    det = q[0] * q[2] - q[1] * q[1]
    disc = q[0] * thr - det * dy * dy
    if disc < 0.0:
        return wp.vec2i(x0, x0)
    r = wp.sqrt(disc)
    lo = (-q[1] * dy - r) / q[0]
    hi = (-q[1] * dy + r) / q[0]
    c0 = wp.max(int(wp.ceil(mu[0] + lo - 0.5)) - 1, x0)
    c1 = wp.min(int(wp.floor(mu[0] + hi - 0.5)) + 2, x1)
    return wp.vec2i(c0, c1)


@wp.func
def _sigma(mu: wp.vec2, q: wp.vec3, px: int, py: int) -> float:
    dx = mu[0] - (float(px) + 0.5)
    dy = mu[1] - (float(py) + 0.5)
    return 0.5 * (q[0] * dx * dx + q[2] * dy * dy) + q[1] * dx * dy


@wp.func
def _pd(q: wp.vec3) -> bool:
    return q[0] > 0.0 and q[0] * q[2] - q[1] * q[1] > 0.0


@wp.kernel
def composite(
    job_begin: int, tile: int, n_tiles: int, tiles_x: int, width: int, height: int, has_bg: int,
    starts: wp.array(dtype=int), ends: wp.array(dtype=int), ids: wp.array(dtype=int),
    means2d: wp.array(dtype=wp.vec2), conics: wp.array(dtype=wp.vec3), opacities: wp.array(dtype=float),
    colors: wp.array(dtype=wp.vec4), backgrounds: wp.array(dtype=wp.vec4), done: wp.array(dtype=int),
    out_colors: wp.array(dtype=wp.vec4), out_alpha: wp.array(dtype=float), out_T: wp.array(dtype=float),
    out_last: wp.array(dtype=int),
):
    """Front-to-back blending of one (image, tile) of 4 channels; stores per pixel the final T and the end of its
    range."""
    job = job_begin + wp.tid()
    img = job // n_tiles
    t = job - img * n_tiles
    x0 = (t % tiles_x) * tile
    y0 = (t // tiles_x) * tile
    x1 = wp.min(x0 + tile, width)
    y1 = wp.min(y0 + tile, height)
    pbase = img * width * height
    start = starts[job]
    end = ends[job]
    for py in range(y0, y1):
        for px in range(x0, x1):
            p = pbase + py * width + px
            out_T[p] = 1.0
            out_last[p] = start
            done[p] = 0
            out_colors[p] = wp.vec4(0.0)
    n_pix = (x1 - x0) * (y1 - y0)
    n_done = int(0)
    for k in range(start, end):
        if n_done == n_pix:
            break
        g = ids[k]
        o = opacities[g]
        q = conics[g]
        thr = _footprint_thr(o)
        if thr < 0.0 or not _pd(q):
            continue
        mu = means2d[g]
        rows = _rows_of(mu, q, thr, y0, y1)
        for py in range(rows[0], rows[1]):
            span = _row_span(mu, q, thr, py, x0, x1)
            for px in range(span[0], span[1]):
                p = pbase + py * width + px
                if done[p] != 0:
                    continue
                sigma = _sigma(mu, q, px, py)
                alpha = wp.min(ALPHA_MAX, o * wp.exp(-sigma))
                if sigma < 0.0 or alpha < ALPHA_THRESHOLD:
                    continue
                T = out_T[p]
                next_T = T * (1.0 - alpha)
                if next_T <= T_EPS:
                    done[p] = 1
                    n_done += 1
                    continue
                out_colors[p] = out_colors[p] + (alpha * T) * colors[g]
                out_T[p] = next_T
                out_last[p] = k + 1
    for py in range(y0, y1):
        for px in range(x0, x1):
            p = pbase + py * width + px
            T = out_T[p]
            out_alpha[p] = 1.0 - T
            if has_bg != 0:
                out_colors[p] = out_colors[p] + T * backgrounds[img]


@wp.kernel
def composite_backward(
    job_begin: int, tile: int, n_tiles: int, tiles_x: int, width: int, height: int, has_bg: int,
    starts: wp.array(dtype=int), ids: wp.array(dtype=int),
    means2d: wp.array(dtype=wp.vec2), conics: wp.array(dtype=wp.vec3), opacities: wp.array(dtype=float),
    colors: wp.array(dtype=wp.vec4), backgrounds: wp.array(dtype=wp.vec4),
    out_T: wp.array(dtype=float), out_last: wp.array(dtype=int),
    v_colors_px: wp.array(dtype=wp.vec4), v_alpha_px: wp.array(dtype=float),
    run_T: wp.array(dtype=float), run_S: wp.array(dtype=float),
    adj_means2d: wp.array(dtype=wp.vec2), adj_conics: wp.array(dtype=wp.vec3), adj_opacities: wp.array(dtype=float),
    adj_colors: wp.array(dtype=wp.vec4), adj_abs: wp.array(dtype=wp.vec2),
):
    """Back-to-front adjoint of ``composite`` for one (image, tile); T_i recovered as T_{i+1} / (1 - α_i).

    Per pixel L = Σ α_i T_i f_i + T_N g_T, f_i = v_c·c_i, g_T = v_c·bg - ∂L/∂alpha; the running suffix
    S = Σ_{j>i} α_j T_j f_j + T_N g_T gives ∂L/∂α_i = T_i f_i - S / (1 - α_i). ``adj_abs`` sums |∂L/∂mean2d|
    per pixel, elementwise (gsplat's absgrad).
    """
    job = job_begin + wp.tid()
    img = job // n_tiles
    t = job - img * n_tiles
    x0 = (t % tiles_x) * tile
    y0 = (t // tiles_x) * tile
    x1 = wp.min(x0 + tile, width)
    y1 = wp.min(y0 + tile, height)
    pbase = img * width * height
    start = starts[job]
    last_max = start
    for py in range(y0, y1):
        for px in range(x0, x1):
            p = pbase + py * width + px
            T = out_T[p]
            g_T = -v_alpha_px[p]
            if has_bg != 0:
                g_T += wp.dot(v_colors_px[p], backgrounds[img])
            run_T[p] = T
            run_S[p] = T * g_T
            last_max = wp.max(last_max, out_last[p])
    for kk in range(last_max - start):
        k = last_max - 1 - kk
        g = ids[k]
        o = opacities[g]
        q = conics[g]
        thr = _footprint_thr(o)
        if thr < 0.0 or not _pd(q):
            continue
        mu = means2d[g]
        a_mu = wp.vec2(0.0)
        a_abs = wp.vec2(0.0)
        a_q = wp.vec3(0.0)
        a_o = float(0.0)
        a_c = wp.vec4(0.0)
        touched = int(0)
        rows = _rows_of(mu, q, thr, y0, y1)
        for py in range(rows[0], rows[1]):
            span = _row_span(mu, q, thr, py, x0, x1)
            for px in range(span[0], span[1]):
                p = pbase + py * width + px
                if k >= out_last[p]:
                    continue
                dx = mu[0] - (float(px) + 0.5)
                dy = mu[1] - (float(py) + 0.5)
                sigma = 0.5 * (q[0] * dx * dx + q[2] * dy * dy) + q[1] * dx * dy
                G = wp.exp(-sigma)
                alpha = wp.min(ALPHA_MAX, o * G)
                if sigma < 0.0 or alpha < ALPHA_THRESHOLD:
                    continue
                touched = 1
                one_minus = 1.0 - alpha
                T = run_T[p] / one_minus
                w = alpha * T
                vc = v_colors_px[p]
                f = wp.dot(vc, colors[g])
                a_c += w * vc
                S = run_S[p]
                v_a = T * f - S / one_minus
                run_S[p] = S + w * f
                run_T[p] = T
                if o * G <= ALPHA_MAX:
                    a_o += v_a * G
                    v_s = -o * G * v_a
                    a_q += wp.vec3(0.5 * v_s * dx * dx, v_s * dx * dy, 0.5 * v_s * dy * dy)
                    v_mu = wp.vec2(v_s * (q[0] * dx + q[1] * dy), v_s * (q[1] * dx + q[2] * dy))
                    a_mu += v_mu
                    a_abs += wp.vec2(wp.abs(v_mu[0]), wp.abs(v_mu[1]))
        if touched != 0:
            adj_means2d[g] += a_mu
            adj_abs[g] += a_abs
            adj_conics[g] += a_q
            adj_opacities[g] += a_o
            adj_colors[g] += a_c


# --------------------------------------------------------------------------------------------------
# projection + SH (gsplat's EWA pinhole projection, per (camera, Gaussian); Warp generates the adjoint)

EXTENT_SIGMAS = wp.constant(3.33)


@wp.func
def _sh_color(sh: wp.array2d(dtype=wp.vec3), i: int, degree: int, d: wp.vec3) -> wp.vec3:
    """Σ_k basis_k(d) sh[i, k] with gsplat's bases (``_eval_sh_bases_fast``), bands 0..degree (≤ 3)."""
    out = 0.2820947917738781 * sh[i, 0]
    if degree > 0:
        x = d[0]
        y = d[1]
        z = d[2]
        a = -0.48860251190292
        out = out + (a * y) * sh[i, 1] + (-a * z) * sh[i, 2] + (a * x) * sh[i, 3]
        if degree > 1:
            z2 = z * z
            b = -1.092548430592079 * z
            c1 = x * x - y * y
            s1 = 2.0 * x * y
            out = (out + (0.5462742152960395 * s1) * sh[i, 4] + (b * y) * sh[i, 5]
                   + (0.9461746957575601 * z2 - 0.3153915652525201) * sh[i, 6] + (b * x) * sh[i, 7]
                   + (0.5462742152960395 * c1) * sh[i, 8])
            if degree > 2:
                tc = -2.285228997322329 * z2 + 0.4570457994644658
                tb = 1.445305721320277 * z
                c2 = x * c1 - y * s1
                s2 = x * s1 + y * c1
                out = (out + (-0.5900435899266435 * s2) * sh[i, 9] + (tb * s1) * sh[i, 10] + (tc * y) * sh[i, 11]
                       + (z * (1.865881662950577 * z2 - 1.119528997770346)) * sh[i, 12] + (tc * x) * sh[i, 13]
                       + (tb * c1) * sh[i, 14] + (-0.5900435899266435 * c2) * sh[i, 15])
    return out


@wp.kernel
def project(
    k_begin: int, n_gauss: int, means: wp.array(dtype=wp.vec3), quats: wp.array(dtype=wp.vec4),
    scales: wp.array(dtype=wp.vec3), opacities: wp.array(dtype=float), sh: wp.array2d(dtype=wp.vec3),
    rots: wp.array(dtype=wp.mat33), trans: wp.array(dtype=wp.vec3), campos: wp.array(dtype=wp.vec3),
    intr: wp.array(dtype=wp.vec4), width: int, height: int, eps2d: float, near: float, far: float,
    radius_clip: float, use_opacity: int, calc_comp: int, degree: int, sh_per_cam: int,
    means2d: wp.array(dtype=wp.vec2), conics: wp.array(dtype=wp.vec3), depths: wp.array(dtype=float),
    comps: wp.array(dtype=float), colors: wp.array(dtype=wp.vec3), radii: wp.array2d(dtype=int),
):
    """Entry k = c·N + n (from ``k_begin``): gsplat ``fully_fused_projection`` (+ SH colour when degree >= 0:
    clamp_min(SH + 0.5, 0) seen from the camera centre, as ``rasterization`` does)."""
    k = k_begin + wp.tid()
    c = k // n_gauss
    n = k - c * n_gauss
    radii[k, 0] = 0
    radii[k, 1] = 0
    R = rots[c]
    m = means[n]
    t = R * m + trans[c]
    tz = t[2]
    if tz < near or tz > far or tz <= 0.0:
        return
    K = intr[c]
    fx = K[0]
    fy = K[1]
    cx = K[2]
    cy = K[3]
    Rg = _quat_to_mat(quats[n])
    s = scales[n]
    M = Rg * wp.diag(s)
    cov_c = R * (M * wp.transpose(M)) * wp.transpose(R)
    tan_fovx = 0.5 * float(width) / fx
    tan_fovy = 0.5 * float(height) / fy
    lim_x_pos = (float(width) - cx) / fx + 0.3 * tan_fovx
    lim_x_neg = cx / fx + 0.3 * tan_fovx
    lim_y_pos = (float(height) - cy) / fy + 0.3 * tan_fovy
    lim_y_neg = cy / fy + 0.3 * tan_fovy
    txc = tz * wp.clamp(t[0] / tz, -lim_x_neg, lim_x_pos)
    tyc = tz * wp.clamp(t[1] / tz, -lim_y_neg, lim_y_pos)
    tz2 = tz * tz
    j0 = wp.vec3(fx / tz, 0.0, -fx * txc / tz2)
    j1 = wp.vec3(0.0, fy / tz, -fy * tyc / tz2)
    a = wp.dot(j0, cov_c * j0)
    b = wp.dot(j0, cov_c * j1)
    cc = wp.dot(j1, cov_c * j1)
    det_orig = a * cc - b * b
    a = a + eps2d
    cc = cc + eps2d
    det_raw = a * cc - b * b
    det = wp.max(det_raw, 1.0e-10)
    comp = float(1.0)
    if calc_comp != 0:
        comp = wp.sqrt(wp.max(det_orig / det, 0.0))
    mu = wp.vec2(fx * t[0] / tz + cx, fy * t[1] / tz + cy)
    means2d[k] = mu
    conics[k] = wp.vec3(cc / det, -b / det, a / det)
    depths[k] = tz
    comps[k] = comp
    if degree >= 0:
        i_sh = n
        if sh_per_cam != 0:
            i_sh = k
        col = _sh_color(sh, i_sh, degree, wp.normalize(m - campos[c])) + wp.vec3(0.5, 0.5, 0.5)
        colors[k] = wp.vec3(wp.max(col[0], 0.0), wp.max(col[1], 0.0), wp.max(col[2], 0.0))
    if det_raw <= 0.0:
        return
    ext = EXTENT_SIGMAS
    if use_opacity != 0:
        o = opacities[n] * comp
        if o < ALPHA_THRESHOLD:
            return
        ext = wp.min(ext, wp.sqrt(2.0 * wp.log(o / ALPHA_THRESHOLD)))
    rx = wp.ceil(ext * wp.sqrt(a))
    ry = wp.ceil(ext * wp.sqrt(cc))
    if rx <= radius_clip and ry <= radius_clip:
        return
    if mu[0] + rx <= 0.0 or mu[0] - rx >= float(width) or mu[1] + ry <= 0.0 or mu[1] - ry >= float(height):
        return
    radii[k, 0] = int(rx)
    radii[k, 1] = int(ry)
