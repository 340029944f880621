"""TSDF fusion of depth maps into a sparse bricked volume (Warp kernels) and its marching-cubes surface.

The volume is a regular grid of ``voxel_size`` cells over a box, split into bricks of 8³ voxels. Only
bricks within the truncation band of some observed depth sample are allocated, so a 512³ grid over a
part costs memory proportional to its surface area, not to its volume (peers run out of 32 GB here).
Each view updates only the bricks near its own samples (one launch per view, as Open3D's per-frame
block selection); each voxel keeps a running mean of the truncated signed distance
``clamp((depth - z) / trunc, -1, 1)`` (camera-z convention, as Open3D).

Conventions (docs/conventions.md): w2c is OpenCV world->camera, intrinsics [fx, fy, cx, cy] with pixel
centres at +0.5, depth is camera z (0 = no sample).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import warp as wp

from splatbridge import InputError, progress

BRICK = 8  # voxels per brick side; 8³ = 512 voxels per brick
BRICK_VOXELS = BRICK**3
SUPER = 8  # bricks per marching-cubes block side (64³ voxels per skimage call)


@wp.kernel
def _integrate_kernel(
    brick_ids: wp.array(dtype=wp.int32),
    brick_coords: wp.array(dtype=wp.vec3i),
    tsdf: wp.array(dtype=wp.float32),
    weight: wp.array(dtype=wp.float32),
    origin: wp.vec3,
    voxel: float,
    depth: wp.array2d(dtype=wp.float32),
    alpha: wp.array2d(dtype=wp.float32),
    m: wp.mat44,
    f: wp.vec4,
    width: int,
    height: int,
    trunc: float,
    depth_trunc: float,
    alpha_min: float,
    free_space: float,
    offset: int,
):
    tid = wp.tid() + offset
    b = brick_ids[tid // 512]
    l = tid % 512
    bc = brick_coords[b]
    i = bc[0] * 8 + l // 64
    j = bc[1] * 8 + (l // 8) % 8
    k = bc[2] * 8 + l % 8
    p = origin + voxel * wp.vec3(float(i), float(j), float(k))
    z = m[2, 0] * p[0] + m[2, 1] * p[1] + m[2, 2] * p[2] + m[2, 3]
    if z <= 1.0e-6:
        return
    x = m[0, 0] * p[0] + m[0, 1] * p[1] + m[0, 2] * p[2] + m[0, 3]
    y = m[1, 0] * p[0] + m[1, 1] * p[1] + m[1, 2] * p[2] + m[1, 3]
    u = f[0] * x / z + f[2]
    v = f[1] * y / z + f[3]
    if u < 0.0 or v < 0.0:
        return
    px = int(u)
    py = int(v)
    if px >= width or py >= height:
        return
    d = depth[py, px]
    if d <= 0.0 or d > depth_trunc:
        return
    if alpha[py, px] < alpha_min:
        return
    sdf = d - z
    if sdf < -trunc or sdf > free_space:
        return
    val = wp.min(1.0, sdf / trunc)
    vid = b * 512 + l
    w = weight[vid]
    tsdf[vid] = (tsdf[vid] * w + val) / (w + 1.0)
    weight[vid] = w + 1.0


@dataclass
class BrickVolume:
    """A sparse TSDF: bricks of 8³ voxels over a regular grid.

    origin : (3,) float64 world position of voxel (0, 0, 0)'s centre
    voxel_size : float, scene units; dims : (3,) int voxels per axis (multiples of 8)
    brick_coords : (M, 3) int32 brick indices (voxel index = 8 * brick + local)
    tsdf, weight : (M, 8, 8, 8) float32, local index order (x, y, z); tsdf in [-1, 1] (units of trunc)
    trunc : float, truncation distance in scene units
    """

    origin: np.ndarray
    voxel_size: float
    dims: np.ndarray
    brick_coords: np.ndarray
    tsdf: np.ndarray
    weight: np.ndarray
    trunc: float

    @property
    def n_bricks(self) -> int:
        return len(self.brick_coords)

    @property
    def nbytes(self) -> int:
        return self.tsdf.nbytes + self.weight.nbytes + self.brick_coords.nbytes


def make_grid(bbox_min, bbox_max, voxel_size: float, pad: float) -> tuple[np.ndarray, np.ndarray]:
    """(origin, dims) of a voxel grid covering [bbox_min - pad, bbox_max + pad], dims rounded up to bricks."""
    lo = np.asarray(bbox_min, np.float64) - pad
    hi = np.asarray(bbox_max, np.float64) + pad
    n = np.ceil((hi - lo) / voxel_size).astype(np.int64) + 1
    dims = ((n + BRICK - 1) // BRICK) * BRICK
    return lo, dims


def _check_views(depths, alphas, w2c, intrinsics):
    depths = np.asarray(depths, np.float32)
    if depths.ndim != 3:
        raise InputError(f"TSDF fusion: depth maps must be (C, H, W), got shape {depths.shape}")
    C = len(depths)
    if alphas is None:
        alphas = np.ones_like(depths)
    alphas = np.asarray(alphas, np.float32)
    if alphas.shape != depths.shape:
        raise InputError(f"TSDF fusion: alpha maps {alphas.shape} must match depth maps {depths.shape}")
    w2c = np.asarray(w2c, np.float64).reshape(-1, 4, 4)
    intrinsics = np.asarray(intrinsics, np.float64).reshape(-1, 4)
    if len(w2c) != C or len(intrinsics) != C:
        raise InputError(f"TSDF fusion: {C} depth maps but {len(w2c)} w2c and {len(intrinsics)} intrinsics")
    if not np.all(np.isfinite(depths)):
        raise InputError("TSDF fusion: depth maps contain NaN or inf (use 0 for 'no sample')")
    return depths, alphas, w2c, intrinsics


def backproject(depth: np.ndarray, w2c: np.ndarray, intr: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """World points (P, 3) float64 of the pixels with depth > 0 (and ``mask``) of one view."""
    H, W = depth.shape
    ok = depth > 0 if mask is None else (depth > 0) & mask
    py, px = np.nonzero(ok)
    z = depth[py, px].astype(np.float64)
    fx, fy, cx, cy = intr
    xc = (px + 0.5 - cx) / fx * z
    yc = (py + 0.5 - cy) / fy * z
    pc = np.stack([xc, yc, z], 1)
    R, t = w2c[:3, :3], w2c[:3, 3]
    return (pc - t) @ R  # R^T (pc - t)


def _view_mask(depth, alpha, alpha_min, depth_trunc):
    return (depth > 0) & (alpha >= alpha_min) & (depth <= depth_trunc)


def allocate_bricks(depths, alphas, w2c, intrinsics, origin, dims, voxel_size, trunc, alpha_min, depth_trunc
                    ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Bricks holding a voxel within ``trunc`` (L∞) of an observed depth sample: (M, 3) int32 brick coords
    of all views and, per view, the (M_c,) int32 indices of the bricks near that view's own samples
    (Open3D's per-frame block selection: a view only updates voxels near what it sees).

    Per view: samples go to their nearest voxel, voxels to bricks; since trunc < one brick, a sample can
    only reach the 26 neighbouring bricks, and a brick needs its -x neighbour when its lowest sample voxel
    lies within trunc + ½ voxel of the face (likewise +x, y, z; corners need every axis involved).
    """
    nb = dims // BRICK
    tv = trunc / voxel_size
    offs = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3)
    per_view = []
    for c in range(len(depths)):
        m = _view_mask(depths[c], alphas[c], alpha_min, depth_trunc)
        pts = backproject(depths[c], w2c[c], intrinsics[c], m)
        q = np.floor((pts - origin) / voxel_size + 0.5).astype(np.int64)
        q = q[np.all((q >= 0) & (q < dims), axis=1)]
        if not len(q):
            per_view.append(np.zeros(0, np.int64))
            continue
        b, loc = q // BRICK, q % BRICK
        key = (b[:, 0] * nb[1] + b[:, 1]) * nb[2] + b[:, 2]
        order = np.argsort(key, kind="stable")
        key, loc = key[order], loc[order]
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        ub = key[starts]
        lo_loc = np.minimum.reduceat(loc, starts, axis=0)
        hi_loc = np.maximum.reduceat(loc, starts, axis=0)
        need = {-1: lo_loc < tv + 0.5, 0: np.ones_like(lo_loc, bool), 1: hi_loc > BRICK - 1.5 - tv}
        bc = np.stack([ub // (nb[1] * nb[2]), (ub // nb[2]) % nb[1], ub % nb[2]], 1)
        keys = []
        for o in offs:
            ok = need[o[0]][:, 0] & need[o[1]][:, 1] & need[o[2]][:, 2]
            nbc = bc[ok] + o
            nbc = nbc[np.all((nbc >= 0) & (nbc < nb), axis=1)]
            keys.append((nbc[:, 0] * nb[1] + nbc[:, 1]) * nb[2] + nbc[:, 2])
        per_view.append(np.unique(np.concatenate(keys)))
    keys = np.unique(np.concatenate(per_view))
    coords = np.stack([keys // (nb[1] * nb[2]), (keys // nb[2]) % nb[1], keys % nb[2]], 1).astype(np.int32)
    return coords, [np.searchsorted(keys, k).astype(np.int32) for k in per_view]


def integrate(
    depths: np.ndarray,
    w2c: np.ndarray,
    intrinsics: np.ndarray,
    *,
    bbox_min,
    bbox_max,
    voxel_size: float,
    alphas: np.ndarray | None = None,
    sdf_trunc_voxels: float = 5.0,
    depth_trunc: float = float("inf"),
    alpha_min: float = 0.5,
    threads: int = 2,
    free_space_voxels: float | None = None,
) -> BrickVolume:
    """Fuse depth maps into a sparse TSDF over the box [bbox_min, bbox_max] (padded by the truncation).

    depths : (C, H, W) float32 camera-z depth (0 = no sample); alphas : (C, H, W) float32 or None
    w2c : (C, 4, 4) OpenCV world->camera; intrinsics : (C, 4) [fx, fy, cx, cy] pixels
    threads : Warp CPU launches are single-threaded; voxel ranges are split over this many threads.
    free_space_voxels : a view updates voxels at most this far (voxels) in front of its depth sample; None =
        all the way to the camera (space carving, Curless & Levoy). A bound (Voxblox without voxel carving)
        keeps a view that sees through a patchy fit from marking the inside of the part as free space.
    """
    depths, alphas, w2c, intrinsics = _check_views(depths, alphas, w2c, intrinsics)
    if not voxel_size > 0:
        raise InputError(f"TSDF fusion: voxel_size must be > 0, got {voxel_size}")
    trunc = float(sdf_trunc_voxels) * float(voxel_size)
    if trunc >= BRICK * voxel_size:
        raise InputError(f"TSDF fusion: sdf_trunc_voxels must be < {BRICK} (brick size), got {sdf_trunc_voxels}")
    origin, dims = make_grid(bbox_min, bbox_max, voxel_size, pad=trunc + voxel_size)
    coords, view_bricks = allocate_bricks(depths, alphas, w2c, intrinsics, origin, dims, voxel_size, trunc,
                                          alpha_min, depth_trunc)
    C, H, W = depths.shape
    M = len(coords)
    vol = BrickVolume(origin, float(voxel_size), dims, coords,
                      np.ones((M, BRICK, BRICK, BRICK), np.float32), np.zeros((M, BRICK, BRICK, BRICK), np.float32),
                      trunc)
    if M == 0:
        return vol
    device = "cpu"
    wp_coords = wp.array(coords, dtype=wp.vec3i, device=device)
    wp_tsdf = wp.array(vol.tsdf.reshape(-1), dtype=wp.float32, device=device)
    wp_weight = wp.array(vol.weight.reshape(-1), dtype=wp.float32, device=device)
    threads = max(1, min(int(threads), 8))
    wp_origin = wp.vec3(*origin.astype(np.float32))
    dt = float(min(depth_trunc, 3.0e38))
    free = 3.0e38 if free_space_voxels is None else float(free_space_voxels) * float(voxel_size)
    for c in range(C):
        ids = view_bricks[c]
        if not len(ids):
            continue
        n = len(ids) * BRICK_VOXELS
        args = [wp.array(ids, dtype=wp.int32, device=device), wp_coords, wp_tsdf, wp_weight, wp_origin,
                float(voxel_size), wp.array(depths[c], dtype=wp.float32, device=device),
                wp.array(alphas[c], dtype=wp.float32, device=device),
                wp.mat44(*w2c[c].astype(np.float32).reshape(-1)), wp.vec4(*intrinsics[c].astype(np.float32)),
                W, H, trunc, dt, float(alpha_min), free]
        # a view's bricks are distinct, so threads over disjoint brick ranges never write the same voxel
        bounds = (np.linspace(0, len(ids), threads + 1).astype(np.int64)) * BRICK_VOXELS

        def run(lo, hi, args=args):
            if hi > lo:
                wp.launch(_integrate_kernel, dim=int(hi - lo), inputs=args + [int(lo)], device=device)

        if threads == 1:
            run(0, n)
        else:
            ts = [threading.Thread(target=run, args=(bounds[i], bounds[i + 1])) for i in range(threads)]
            for t in ts:
                t.start()
            for t in ts:
                t.join()
        progress(c + 1, C, "TSDF integration")
    wp.synchronize_device(device)
    vol.tsdf = wp_tsdf.numpy().reshape(M, BRICK, BRICK, BRICK)
    vol.weight = wp_weight.numpy().reshape(M, BRICK, BRICK, BRICK)
    return vol


def extract_surface(vol: BrickVolume, *, min_weight: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Marching cubes (scikit-image) at tsdf = 0 over the allocated bricks, in blocks of 64³ voxels.

    Cells with a corner of weight < ``min_weight`` (unobserved) are skipped, so no surface closes the
    unobserved inside. Vertices shared by neighbouring blocks are welded. Returns (V, 3) float64 world
    vertices and (F, 3) int64 faces oriented outward (counter-clockwise seen from outside).
    """
    from skimage.measure import marching_cubes

    M = vol.n_bricks
    if M == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    nb = vol.dims // BRICK
    nsb = (nb + SUPER - 1) // SUPER
    # brick table padded by one super-block so every block can read its +1 neighbour layer
    table = np.full(tuple(nsb * SUPER + 1), M, np.int64)
    bc = vol.brick_coords.astype(np.int64)
    table[bc[:, 0], bc[:, 1], bc[:, 2]] = np.arange(M)
    tsdf = np.concatenate([vol.tsdf, np.ones((1, BRICK, BRICK, BRICK), np.float32)])
    valid = np.concatenate([vol.weight >= min_weight, np.zeros((1, BRICK, BRICK, BRICK), bool)])
    blocks = np.unique(bc // SUPER, axis=0)
    S, n = SUPER, SUPER * BRICK
    verts, faces, nv = [], [], 0
    for bi, (sx, sy, sz) in enumerate(blocks):
        ids = table[sx * S:sx * S + S + 1, sy * S:sy * S + S + 1, sz * S:sz * S + S + 1]
        s1 = ids.shape
        def dense(arr):
            x = arr[ids]  # (a, b, c, 8, 8, 8)
            return x.transpose(0, 3, 1, 4, 2, 5).reshape(s1[0] * BRICK, s1[1] * BRICK, s1[2] * BRICK)[:n + 1, :n + 1, :n + 1]
        val = dense(valid)
        if not val.any():
            continue
        t = dense(tsdf)
        corners = [(slice(a, n + a), slice(b, n + b), slice(c, n + c)) for a in (0, 1) for b in (0, 1) for c in (0, 1)]
        cell = np.logical_and.reduce([val[s] for s in corners])
        if not cell.any():
            continue
        tv = t[val]
        if tv.min() > 0 or tv.max() < 0:
            continue  # no zero crossing among observed voxels
        mask = np.zeros(t.shape, bool)
        mask[1:, 1:, 1:] = cell  # scikit-image indexes a cell's mask by its maximum corner (checked in tests)
        try:
            v, f, _, _ = marching_cubes(t, level=0.0, mask=mask, gradient_direction="descent", allow_degenerate=False)
        except (ValueError, RuntimeError):
            continue  # no crossing in this block
        if len(f) == 0:
            continue
        base = np.array([sx, sy, sz], np.float64) * n
        verts.append(vol.origin + (v.astype(np.float64) + base) * vol.voxel_size)
        faces.append(f.astype(np.int64) + nv)
        nv += len(v)
        progress(bi + 1, len(blocks), "marching cubes")
    if not faces:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    V = np.concatenate(verts)
    F = np.concatenate(faces)
    return weld(V, F, tol=1e-4 * vol.voxel_size)


def weld(V: np.ndarray, F: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices closer than ``tol`` on a grid (block seams) and drop faces that collapse."""
    q = np.round(V / tol).astype(np.int64)
    _, first, inv = np.unique(q, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    F2 = inv[F]
    ok = (F2[:, 0] != F2[:, 1]) & (F2[:, 1] != F2[:, 2]) & (F2[:, 0] != F2[:, 2])
    return V[first], F2[ok]


def unseen_points(points: np.ndarray, depths: np.ndarray, alphas: np.ndarray, w2c: np.ndarray,
                  intrinsics: np.ndarray, tol: float, alpha_min: float = 0.5) -> np.ndarray:
    """(N,) bool: points that no view observes, i.e. no depth map holds a sample within ``tol`` (camera z)
    of the point at the pixel it projects to (out of frame, behind the camera or occluded in every view).

    points : (N, 3) world; depths, alphas : (C, H, W) camera z / alpha; w2c (C, 4, 4) OpenCV;
    intrinsics (C, 4) [fx, fy, cx, cy], pixel centres at +0.5.
    """
    return observed_counts(points, depths, alphas, w2c, intrinsics, tol, alpha_min) == 0


def observed_counts(points: np.ndarray, depths: np.ndarray, alphas: np.ndarray, w2c: np.ndarray,
                    intrinsics: np.ndarray, tol: float, alpha_min: float = 0.5) -> np.ndarray:
    """(N,) int: how many views observe each point, i.e. hold a depth sample within ``tol`` (camera z) of
    it at the pixel it projects to (arguments as ``unseen_points``)."""
    P = np.asarray(points, np.float64)
    count = np.zeros(len(P), np.int64)
    C, H, W = depths.shape
    for c in range(C):
        x = P @ w2c[c, :3, :3].T + w2c[c, :3, 3]
        z = x[:, 2]
        fx, fy, cx, cy = intrinsics[c]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.floor(fx * x[:, 0] / z + cx).astype(np.int64, copy=False)
            v = np.floor(fy * x[:, 1] / z + cy).astype(np.int64, copy=False)
        i = np.flatnonzero((z > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H))
        d = depths[c, v[i], u[i]]
        hit = (d > 0) & (alphas[c, v[i], u[i]] >= alpha_min) & (np.abs(d - z[i]) <= tol)
        count[i[hit]] += 1
    return count


def _point_band(band, trunc: float) -> float:
    """The band oriented points write in: the truncation, or ``band`` when narrower (must be > 0)."""
    band = trunc if band is None else min(float(band), trunc)
    if not band > 0:
        raise InputError(f"TSDF fusion: point band must be > 0, got {band}")
    return band


def integrate_points(vol: BrickVolume, points: np.ndarray, normals: np.ndarray, radius: np.ndarray,
                     chunk: int = 512, *, band: float | None = None, weights: np.ndarray | float = 1.0) -> BrickVolume:
    """Add oriented points to a TSDF as their own signed distances: each voxel within ``band`` (default
    ``vol.trunc``) of a point along its normal and within ``radius`` of it across (the point's disk,
    thickened by the band) gets ``clamp(n·(x - p) / trunc, -1, 1)`` with weight ``weights`` (per point, or
    one number), averaged with what the views gave. Bricks the views never touched are allocated. For
    surfaces no camera sees (the bore of a bent pipe). A band narrower than the truncation keeps a disk from
    writing across a gap narrower than the truncation (gear teeth).

    points, normals : (K, 3) world, unit outward normals; radius : (K,) scene units.
    """
    if not len(points):
        return vol
    vs, trunc, origin, dims = vol.voxel_size, vol.trunc, vol.origin, vol.dims
    band = _point_band(band, trunc)
    points, normals = np.asarray(points, np.float64), np.asarray(normals, np.float64)
    radius = np.asarray(radius, np.float64)
    wts = np.broadcast_to(np.asarray(weights, np.float64), radius.shape)
    keys_l, vals_l, wts_l = [], [], []
    for j, q in _stencil_voxels(vol, points, np.maximum(band, radius), chunk):
        p, n, r = points[j], normals[j], radius[j]
        d = (origin + q * vs) - p[:, None, :]
        sd = np.einsum("koi,ki->ko", d, n)
        tang = np.linalg.norm(d - sd[..., None] * n[:, None, :], axis=2)
        ok = (np.abs(sd) <= band) & (tang <= r[:, None]) & np.all((q >= 0) & (q < dims), axis=2)
        qq = q[ok]
        keys_l.append((qq[:, 0] * dims[1] + qq[:, 1]) * dims[2] + qq[:, 2])
        vals_l.append(np.clip(sd[ok] / trunc, -1.0, 1.0))
        wts_l.append(np.broadcast_to(wts[j][:, None], ok.shape)[ok])
    return _accumulate(vol, np.concatenate(keys_l), np.concatenate(vals_l), np.concatenate(wts_l))


def _stencil_voxels(vol: BrickVolume, points: np.ndarray, reach: np.ndarray, chunk: int = 512):
    """Yield (point indices j, (len(j), O, 3) voxel indices) of the cube of voxels within ``reach`` of each
    point, points grouped by their stencil size (one large reach does not widen every point's stencil)."""
    vs, origin = vol.voxel_size, vol.origin
    kk = np.ceil(reach / vs).astype(np.int64)
    for k in np.unique(kk):
        g = np.arange(-k, k + 1)
        offs = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        idx = np.flatnonzero(kk == k)
        step = max(1, chunk * 729 // len(offs))  # ~chunk points of a 9³ stencil per batch
        for s in range(0, len(idx), step):
            j = idx[s:s + step]
            q0 = np.floor((points[j] - origin) / vs + 0.5).astype(np.int64)
            yield j, q0[:, None, :] + offs[None]


def _accumulate(vol: BrickVolume, keys: np.ndarray, vals: np.ndarray, wts: np.ndarray) -> BrickVolume:
    """Weighted running mean of ``vals`` (tsdf units) into the voxels of flat grid index ``keys``
    (x * dims[1] * dims[2] + y * dims[2] + z); allocates the bricks the views never touched."""
    dims = vol.dims
    nb = dims // BRICK
    uk, inv = np.unique(keys, return_inverse=True)
    ssum = np.bincount(inv, vals * wts)
    cnt = np.bincount(inv, wts)
    q = np.stack([uk // (dims[1] * dims[2]), (uk // dims[2]) % dims[1], uk % dims[2]], 1)
    b, loc = q // BRICK, q % BRICK
    bkey = (b[:, 0] * nb[1] + b[:, 1]) * nb[2] + b[:, 2]
    bc = vol.brick_coords.astype(np.int64)
    old = (bc[:, 0] * nb[1] + bc[:, 1]) * nb[2] + bc[:, 2]
    new = np.setdiff1d(np.unique(bkey), old)
    if len(new):
        nc = np.stack([new // (nb[1] * nb[2]), (new // nb[2]) % nb[1], new % nb[2]], 1).astype(np.int32)
        vol.brick_coords = np.concatenate([vol.brick_coords, nc])
        shape = (len(new), BRICK, BRICK, BRICK)
        vol.tsdf = np.concatenate([vol.tsdf, np.ones(shape, np.float32)])
        vol.weight = np.concatenate([vol.weight, np.zeros(shape, np.float32)])
        old = np.concatenate([old, new])
    order = np.argsort(old)
    bi = order[np.searchsorted(old, bkey, sorter=order)]
    t = vol.tsdf[bi, loc[:, 0], loc[:, 1], loc[:, 2]].astype(np.float64)
    w = vol.weight[bi, loc[:, 0], loc[:, 1], loc[:, 2]].astype(np.float64)
    vol.tsdf[bi, loc[:, 0], loc[:, 1], loc[:, 2]] = ((t * w + ssum) / (w + cnt)).astype(np.float32)
    vol.weight[bi, loc[:, 0], loc[:, 1], loc[:, 2]] = (w + cnt).astype(np.float32)
    return vol


def integrate_nearest(vol: BrickVolume, points: np.ndarray, normals: np.ndarray, radius: np.ndarray, *,
                      band: float | None = None, weights: np.ndarray | float = 1.0, k: int = 4) -> BrickVolume:
    """Add oriented points to a TSDF as the signed distance to their nearest points (Hoppe et al. 1992):
    each voxel within ``max(band, radius)`` of its nearest point gets the mean of ``n_i·(x - p_i)`` over its
    ``k`` nearest points, weighted by ``exp(-(|x - p_i| / radius_i)²)``, kept where that mean is within
    ``band`` (default ``vol.trunc``); clamped to the truncation, with the nearest point's weight ``weights``.

    Unlike ``integrate_points`` (every disk covering a voxel votes with its own plane), a voxel past an
    edge reads the face it is nearest to, so disks do not grow fins beyond sharp edges and one voxel gets
    one value however many disks overlap it. points, normals : (K, 3) world, unit outward; radius : (K,).
    """
    from scipy.spatial import cKDTree

    if not len(points):
        return vol
    vs, trunc, origin, dims = vol.voxel_size, vol.trunc, vol.origin, vol.dims
    band = _point_band(band, trunc)
    if k < 1:
        raise InputError(f"TSDF fusion: nearest points k must be >= 1, got {k}")
    points, normals = np.asarray(points, np.float64), np.asarray(normals, np.float64)
    radius = np.asarray(radius, np.float64)
    wts = np.broadcast_to(np.asarray(weights, np.float64), radius.shape)
    reach = np.maximum(band, radius)
    keys_l = []
    for _, q in _stencil_voxels(vol, points, reach):
        q = q.reshape(-1, 3)
        q = q[np.all((q >= 0) & (q < dims), axis=1)]
        keys_l.append(np.unique((q[:, 0] * dims[1] + q[:, 1]) * dims[2] + q[:, 2]))
    keys = np.unique(np.concatenate(keys_l))
    q = np.stack([keys // (dims[1] * dims[2]), (keys // dims[2]) % dims[1], keys % dims[2]], 1)
    x = origin + q * vs
    k = min(int(k), len(points))
    dist, idx = cKDTree(points).query(x, k=k, workers=2)
    dist, idx = dist.reshape(len(x), k), idx.reshape(len(x), k)
    sdk = np.einsum("ikj,ikj->ik", x[:, None, :] - points[idx], normals[idx])
    w = np.exp(-(dist / np.maximum(radius[idx], 1e-12)) ** 2)
    sd = (sdk * w).sum(1) / np.maximum(w.sum(1), 1e-300)
    ok = (dist[:, 0] <= reach[idx[:, 0]]) & (np.abs(sd) <= band)
    return _accumulate(vol, keys[ok], np.clip(sd[ok] / trunc, -1.0, 1.0), wts[idx[ok, 0]])
