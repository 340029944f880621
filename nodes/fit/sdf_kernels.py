"""Warp CPU kernels of the hash-grid encoding: per point and level, the trilinear features and their
derivatives d feature / d x (for the Eikonal loss), and the backward that scatters both cotangents into
the tables. Two features per level (``wp.vec2``). The pure-torch reference is ``sdf_hashgrid.HashGrid``.

Indexing matches the reference exactly: dense ``x + (N+1) (y + (N+1) z)`` where the level fits the table,
else the uint32 spatial hash ``x ^ y * 2654435761 ^ z * 805459861`` modulo the table size.
"""

from __future__ import annotations

import warp as wp


@wp.func
def _row(cx: int, cy: int, cz: int, res: int, size: int, offset: int, dense: int) -> int:
    if dense != 0:
        return offset + cx + (res + 1) * (cy + (res + 1) * cz)
    h = wp.uint32(cx) ^ (wp.uint32(cy) * wp.uint32(2654435761)) ^ (wp.uint32(cz) * wp.uint32(805459861))
    return offset + int(h % wp.uint32(size))


@wp.func
def _cell(x: float, res: int):
    p = x * float(res)
    b = int(wp.floor(p))
    b = wp.clamp(b, 0, wp.max(res - 1, 0))
    return b, p - float(b)


@wp.func
def _corner(k: int, bx: int, by: int, bz: int, fx: float, fy: float, fz: float, r: int, size: int, offset: int,
            dense: int):
    """Corner ``k`` (bits x, y, z) of the cell at (bx, by, bz): its table row, its trilinear weight and that
    weight's gradient in x (the level's resolution ``r`` times d weight / d frac). Shared by the forward and
    the backward so that both use the very same weights."""
    ox = k & 1
    oy = (k >> 1) & 1
    oz = (k >> 2) & 1
    wx = wp.where(ox == 1, fx, 1.0 - fx)
    wy = wp.where(oy == 1, fy, 1.0 - fy)
    wz = wp.where(oz == 1, fz, 1.0 - fz)
    sx = wp.where(ox == 1, 1.0, -1.0)
    sy = wp.where(oy == 1, 1.0, -1.0)
    sz = wp.where(oz == 1, 1.0, -1.0)
    dw = wp.vec3(sx * wy * wz * float(r), wx * sy * wz * float(r), wx * wy * sz * float(r))
    return _row(bx + ox, by + oy, bz + oz, r, size, offset, dense), wx * wy * wz, dw


@wp.kernel
def encode(x: wp.array2d(dtype=float), table: wp.array(dtype=wp.vec2), res: wp.array(dtype=int),
           size: wp.array(dtype=int), offset: wp.array(dtype=int), dense: wp.array(dtype=int), start: int,
           with_grad: int, enc: wp.array2d(dtype=wp.vec2), denc: wp.array3d(dtype=wp.vec2)):
    i, l = wp.tid()
    p = i + start
    r = res[l]
    bx, fx = _cell(x[p, 0], r)
    by, fy = _cell(x[p, 1], r)
    bz, fz = _cell(x[p, 2], r)
    acc = wp.vec2()
    gx = wp.vec2()
    gy = wp.vec2()
    gz = wp.vec2()
    for k in range(8):
        row, w, dw = _corner(k, bx, by, bz, fx, fy, fz, r, size[l], offset[l], dense[l])
        f = table[row]
        acc += w * f
        if with_grad != 0:
            gx += dw[0] * f
            gy += dw[1] * f
            gz += dw[2] * f
    enc[p, l] = acc
    if with_grad != 0:
        denc[p, l, 0] = gx
        denc[p, l, 1] = gy
        denc[p, l, 2] = gz


@wp.kernel
def encode_backward(x: wp.array2d(dtype=float), res: wp.array(dtype=int), size: wp.array(dtype=int),
                    offset: wp.array(dtype=int), dense: wp.array(dtype=int), start: int, with_grad: int,
                    v_enc: wp.array2d(dtype=wp.vec2), v_denc: wp.array3d(dtype=wp.vec2),
                    adj_table: wp.array(dtype=wp.vec2)):
    """One thread per point (all levels in order), so a single-threaded launch adds in a fixed order."""
    i = wp.tid()
    p = i + start
    for l in range(res.shape[0]):
        r = res[l]
        bx, fx = _cell(x[p, 0], r)
        by, fy = _cell(x[p, 1], r)
        bz, fz = _cell(x[p, 2], r)
        ve = v_enc[p, l]
        vx = wp.vec2()
        vy = wp.vec2()
        vz = wp.vec2()
        if with_grad != 0:
            vx = v_denc[p, l, 0]
            vy = v_denc[p, l, 1]
            vz = v_denc[p, l, 2]
        for k in range(8):
            row, w, dw = _corner(k, bx, by, bz, fx, fy, fz, r, size[l], offset[l], dense[l])
            c = w * ve
            if with_grad != 0:
                c += dw[0] * vx + dw[1] * vy + dw[2] * vz
            wp.atomic_add(adj_table, row, c)
