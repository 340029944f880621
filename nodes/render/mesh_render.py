"""Ground-truth mesh renderer: ``wp.Mesh`` BVH ray casting, one Warp thread per pixel, on the CPU device.

Per pixel it casts the ray through the pixel centre (+0.5) for the geometric buffers (depth = camera z of
the hit, world normal facing the camera, part id, face id) and, with ``supersample`` s > 1, s x s
stratified rays for the anti-aliased RGB and alpha (alpha = covered fraction). Shading is Lambert +
ambient with a fixed world light or a headlight. These are the fitting targets and the reference depth.

Warp CPU launches are single-threaded: ``MeshRaycaster.render`` splits the (camera, row band) work across
a Python thread pool; each launch runs in native code without the GIL, so the threads use all cores.
The BVH is built in a frame centred on the mesh bbox (float32 keeps its precision near the object).
"""

from __future__ import annotations

import math
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Annotated, Literal

import numpy as np
import warp as wp
from pydantic import Field

from splatbridge import InputError, node, progress
from splatbridge.artifacts import Cameras, Mesh, RenderSet


DEFAULT_GREY = (0.7, 0.7, 0.7)  # albedo when the mesh has no vertex or part colours
MAX_T = 1.0e30                    # ray length bound (camera z units); effectively infinite in float32
LIGHT_MODES = {"none": 0, "headlight": 1, "fixed": 2}
ZERO_AREA_REL = 1e-14  # |2·face area| ≤ this × bbox diagonal² is zero area (float64 noise on flat input)
# 10 distinguishable colours (matplotlib tab10) for meshes with several parts but no part_colors
PALETTE = np.array([[0.122, 0.467, 0.706], [1.0, 0.498, 0.055], [0.173, 0.627, 0.173], [0.839, 0.153, 0.157],
                    [0.580, 0.404, 0.741], [0.549, 0.337, 0.294], [0.890, 0.467, 0.761], [0.498, 0.498, 0.498],
                    [0.737, 0.741, 0.133], [0.090, 0.745, 0.812]])
SMALL_RENDER_RAYS = 1 << 16  # below this many rays threads=0 renders on the calling thread
TASKS_PER_THREAD = 4  # launches per worker thread: small enough for balance, few enough to amortise launch cost


@wp.func
def _cast(mesh: wp.uint64, rot: wp.mat33, eye: wp.vec3, fx: float, fy: float, cx: float, cy: float,
          px: float, py: float, max_t: float):
    """Ray through image point (px, py): dir = Rᵀ((px-cx)/fx, (py-cy)/fy, 1), so the hit's t is camera z."""
    d = wp.transpose(rot) * wp.vec3((px - cx) / fx, (py - cy) / fy, 1.0)
    q = wp.mesh_query_ray(mesh, eye, d, max_t)
    return q, d


@wp.struct
class _Textures:
    """Mip pyramids of all base-colour textures in one flat texel array (see nodes/mesh/texture.py).

    uv: (V,) per-vertex UVs (OpenGL: v up); face_tex: (F,) texture index or -1; face_tpu: (F,) level-0
    texels per world unit; tex_lvl0 / tex_nlvl: (T,) first row in the level table and level count;
    lvl_off / lvl_w / lvl_h: (L,) offset into ``texels`` and size of each level."""

    uv: wp.array(dtype=wp.vec2)
    face_tex: wp.array(dtype=wp.int32)
    face_tpu: wp.array(dtype=float)
    tex_lvl0: wp.array(dtype=wp.int32)
    tex_nlvl: wp.array(dtype=wp.int32)
    lvl_off: wp.array(dtype=wp.int32)
    lvl_w: wp.array(dtype=wp.int32)
    lvl_h: wp.array(dtype=wp.int32)
    texels: wp.array(dtype=wp.vec3)
    enabled: int


@wp.func
def _wrap(i: int, n: int):
    r = i % n
    if r < 0:
        r = r + n
    return r


@wp.func
def _bilinear(tx: _Textures, level: int, u: float, v: float):
    """Bilinear texel lookup at (u, v), repeat wrapping, texel centres at (i + 0.5) / W."""
    W = tx.lvl_w[level]
    H = tx.lvl_h[level]
    off = tx.lvl_off[level]
    x = u * float(W) - 0.5
    y = (1.0 - v) * float(H) - 0.5
    xf = wp.floor(x)
    yf = wp.floor(y)
    ax = x - xf
    ay = y - yf
    x0 = _wrap(int(xf), W)
    y0 = _wrap(int(yf), H)
    x1 = _wrap(x0 + 1, W)
    y1 = _wrap(y0 + 1, H)
    top = tx.texels[off + y0 * W + x0] * (1.0 - ax) + tx.texels[off + y0 * W + x1] * ax
    bot = tx.texels[off + y1 * W + x0] * (1.0 - ax) + tx.texels[off + y1 * W + x1] * ax
    return top * (1.0 - ay) + bot * ay


@wp.func
def _texture(tx: _Textures, t: int, u: float, v: float, footprint: float):
    """Trilinear lookup in texture t at the mip level of ``footprint`` level-0 texels."""
    lod = wp.log2(wp.max(footprint, 1.0))
    n = tx.tex_nlvl[t]
    lod = wp.min(lod, float(n - 1))
    lo = int(wp.floor(lod))
    fr = lod - float(lo)
    hi = wp.min(lo + 1, n - 1)
    base = tx.tex_lvl0[t]
    return _bilinear(tx, base + lo, u, v) * (1.0 - fr) + _bilinear(tx, base + hi, u, v) * fr


@wp.func
def _shade(q: wp.MeshQueryRay, d: wp.vec3, tri: wp.array(dtype=wp.int32), vnormal: wp.array(dtype=wp.vec3),
           use_vnormal: int, face_color: wp.array(dtype=wp.vec3), vcolor: wp.array(dtype=wp.vec3), use_vcolor: int,
           light_mode: int, light_dir: wp.vec3, ambient: float, tx: _Textures, pixel_world: float):
    """(shaded colour, camera-facing world normal) of a hit. pixel_world: size of one (sub)pixel at unit
    camera depth in world units, for the texture's mip level."""
    f = q.face
    i0 = tri[3 * f + 0]
    i1 = tri[3 * f + 1]
    i2 = tri[3 * f + 2]
    w = 1.0 - q.u - q.v
    n_geo = q.normal
    n = n_geo
    if use_vnormal != 0:
        ni = q.u * vnormal[i0] + q.v * vnormal[i1] + w * vnormal[i2]
        ln = wp.length(ni)
        if ln > 0.0:
            n = ni / ln
    # two-sided: the side seen is the one facing the camera (decided by the geometric face)
    if wp.dot(n_geo, d) > 0.0:
        n = -n
    albedo = face_color[f]
    if use_vcolor != 0:
        albedo = q.u * vcolor[i0] + q.v * vcolor[i1] + w * vcolor[i2]
    if tx.enabled != 0:
        t = tx.face_tex[f]
        if t >= 0:  # ray-cast barycentrics are exact on the triangle: perspective-correct UVs
            uv = q.u * tx.uv[i0] + q.v * tx.uv[i1] + w * tx.uv[i2]
            albedo = wp.cw_mul(_texture(tx, t, uv[0], uv[1], q.t * pixel_world * tx.face_tpu[f]), face_color[f])
    s = 1.0
    if light_mode == 1:
        s = ambient + (1.0 - ambient) * wp.max(0.0, -wp.dot(n, wp.normalize(d)))
    elif light_mode == 2:
        s = ambient + (1.0 - ambient) * wp.max(0.0, wp.dot(n, light_dir))
    return albedo * s, n


@wp.kernel
def _render_kernel(
    mesh: wp.uint64,
    rot: wp.array(dtype=wp.mat33),      # (C,) w2c rotations
    eye: wp.array(dtype=wp.vec3),       # (C,) camera centres, bbox-centred frame
    intr: wp.array(dtype=wp.vec4),      # (C,) fx fy cx cy
    cam0: int,
    row0: int,
    ss: int,
    max_t: float,
    tri: wp.array(dtype=wp.int32),      # (3F,)
    vnormal: wp.array(dtype=wp.vec3),
    use_vnormal: int,
    face_color: wp.array(dtype=wp.vec3),
    vcolor: wp.array(dtype=wp.vec3),
    use_vcolor: int,
    face_part: wp.array(dtype=wp.int32),
    light_mode: int,
    light_dir: wp.vec3,
    ambient: float,
    background: wp.vec3,
    tx: _Textures,
    out_rgb: wp.array(dtype=wp.vec3, ndim=3),
    out_alpha: wp.array(dtype=float, ndim=3),
    out_depth: wp.array(dtype=float, ndim=3),
    out_normal: wp.array(dtype=wp.vec3, ndim=3),
    out_part: wp.array(dtype=wp.int32, ndim=3),
    out_face: wp.array(dtype=wp.int32, ndim=3),
):
    c_local, r_local, x = wp.tid()
    c = cam0 + c_local
    y = row0 + r_local
    R = rot[c]
    e = eye[c]
    k = intr[c]
    fx = k[0]
    fy = k[1]
    cx = k[2]
    cy = k[3]
    q, d = _cast(mesh, R, e, fx, fy, cx, cy, float(x) + 0.5, float(y) + 0.5, max_t)
    col = wp.vec3(0.0)
    cover = float(0.0)
    if q.result:
        col, n = _shade(q, d, tri, vnormal, use_vnormal, face_color, vcolor, use_vcolor, light_mode, light_dir, ambient,
                        tx, 1.0 / fx)
        out_depth[c, y, x] = q.t
        out_normal[c, y, x] = n
        out_part[c, y, x] = face_part[q.face]
        out_face[c, y, x] = q.face
        cover = 1.0
    else:
        out_depth[c, y, x] = 0.0
        out_normal[c, y, x] = wp.vec3(0.0)
        out_part[c, y, x] = -1
        out_face[c, y, x] = -1
    if ss > 1:
        acc_col = wp.vec3(0.0)
        acc_cover = float(0.0)
        inv = 1.0 / float(ss)
        for j in range(ss):
            for i in range(ss):
                qs, ds = _cast(mesh, R, e, fx, fy, cx, cy, float(x) + (float(i) + 0.5) * inv,
                               float(y) + (float(j) + 0.5) * inv, max_t)
                if qs.result:
                    cs, ns = _shade(qs, ds, tri, vnormal, use_vnormal, face_color, vcolor, use_vcolor, light_mode,
                                    light_dir, ambient, tx, inv / fx)
                    acc_col = acc_col + cs
                    acc_cover = acc_cover + 1.0
        col = acc_col * (inv * inv)
        cover = acc_cover * (inv * inv)
    out_rgb[c, y, x] = col + (1.0 - cover) * background
    out_alpha[c, y, x] = cover


@wp.kernel
def _cast_kernel(mesh: wp.uint64, origins: wp.array(dtype=wp.vec3), dirs: wp.array(dtype=wp.vec3), max_t: float,
                 out_t: wp.array(dtype=float), out_face: wp.array(dtype=wp.int32), out_uv: wp.array(dtype=wp.vec2)):
    i = wp.tid()
    q = wp.mesh_query_ray(mesh, origins[i], dirs[i], max_t)
    if q.result:
        out_t[i] = q.t
        out_face[i] = q.face
        out_uv[i] = wp.vec2(q.u, q.v)
    else:
        out_t[i] = -1.0
        out_face[i] = -1
        out_uv[i] = wp.vec2(0.0)


_load_lock = threading.Lock()
_loaded = False


def _ensure_loaded() -> None:
    """Compile/load this module's kernels once, before worker threads launch them concurrently."""
    global _loaded
    with _load_lock:
        if not _loaded:
            wp.init()
            wp.load_module(device="cpu")
            _loaded = True


def default_threads() -> int:
    """CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


def mesh_albedo(mesh: Mesh, color_source: str = "auto") -> tuple[np.ndarray, np.ndarray | None]:
    """(face colours (F, 3) float32, vertex colours (V, 3) float32 or None) in [0, 1].

    auto: vertex colours if present, else ``part_colors``, else a palette (several parts) or grey.
    """
    F = len(mesh.faces)
    parts = mesh.face_part
    if color_source in ("auto", "part", "vertex", "texture"):
        if color_source == "vertex" and mesh.vertex_colors is None:
            raise InputError("render.mesh: color_source='vertex' but the mesh has no vertex_colors")
        if mesh.part_colors is not None:
            pc = np.asarray(mesh.part_colors, np.float64)
            if pc.ndim != 2 or pc.shape[1] < 3 or len(pc) < len(mesh.part_names) or not np.all(np.isfinite(pc)):
                raise InputError(f"render.mesh: mesh.part_colors must be one RGB in [0, 1] per part "
                                 f"({len(mesh.part_names)} parts), got shape {pc.shape}")
            face = pc[parts, :3]
        elif len(mesh.part_names) > 1:
            face = PALETTE[parts % len(PALETTE)]
        else:
            face = np.tile(DEFAULT_GREY, (F, 1))
        vert = None
        if mesh.vertex_colors is not None and color_source in ("auto", "vertex"):
            vert = mesh.vertex_colors[:, :3].astype(np.float32) / 255.0
    elif color_source == "white":
        face, vert = np.ones((F, 3)), None
    else:
        raise InputError(f"render.mesh: color_source must be auto, vertex, part or white, got {color_source!r}")
    return np.ascontiguousarray(np.clip(face, 0, 1), np.float32), vert


class MeshRaycaster:
    """A ``wp.Mesh`` BVH over triangles, built once and cast from many cameras or arbitrary rays.

    vertices : (V, 3) float64 world; faces : (F, 3) int; vertex_normals : (V, 3) or None (then face
    normals); face_colors : (F, 3) float in [0, 1]; vertex_colors : (V, 3) float in [0, 1] or None;
    face_part : (F,) int. World positions are shifted to the bbox centre before the float32 BVH.
    """

    def __init__(self, vertices, faces, *, vertex_normals=None, face_colors=None, vertex_colors=None, face_part=None,
                 textures=None):
        _ensure_loaded()
        v = np.asarray(vertices, np.float64).reshape(-1, 3)
        f = np.asarray(faces, np.int64).reshape(-1, 3)
        if len(f) == 0 or len(v) == 0:
            raise InputError("render.mesh: the mesh has no faces; there is nothing to ray cast")
        if f.min() < 0 or f.max() >= len(v):
            raise InputError(f"render.mesh: face indices must lie in [0, {len(v)}), got [{f.min()}, {f.max()}]")
        if not np.all(np.isfinite(v)):
            raise InputError("render.mesh: vertices contain NaN or inf")
        area2 = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
        diag2 = float(np.sum((v.max(0) - v.min(0)) ** 2))
        if not np.any(area2 > ZERO_AREA_REL * diag2):
            raise InputError(f"render.mesh: all {len(f)} faces have zero area (degenerate); there is no surface "
                             "to ray cast")
        F, V = len(f), len(v)
        self.origin = 0.5 * (v.min(0) + v.max(0))
        self.extent = float(np.max(v.max(0) - v.min(0)))
        self._points = wp.array((v - self.origin).astype(np.float32), dtype=wp.vec3, device="cpu")
        self._tri = wp.array(f.astype(np.int32).reshape(-1), dtype=wp.int32, device="cpu")
        self.mesh = wp.Mesh(points=self._points, indices=self._tri)
        self.use_vnormal = vertex_normals is not None
        f32 = np.float32
        vn = np.zeros((1, 3), f32) if vertex_normals is None else np.asarray(vertex_normals, f32).reshape(V, 3)
        self._vnormal = wp.array(vn, dtype=wp.vec3, device="cpu")
        fc = np.tile(f32(DEFAULT_GREY), (F, 1)) if face_colors is None else np.asarray(face_colors, f32).reshape(F, 3)
        self._fcolor = wp.array(fc, dtype=wp.vec3, device="cpu")
        self.use_vcolor = vertex_colors is not None
        vc = np.zeros((1, 3), f32) if vertex_colors is None else np.asarray(vertex_colors, f32).reshape(V, 3)
        self._vcolor = wp.array(vc, dtype=wp.vec3, device="cpu")
        fp = np.zeros(F, np.int32) if face_part is None else np.asarray(face_part, np.int32).reshape(F)
        self._fpart = wp.array(fp, dtype=wp.int32, device="cpu")
        self._tx = _texture_struct(textures, F)

    @classmethod
    def from_mesh(cls, mesh: Mesh, *, color_source: str = "auto") -> "MeshRaycaster":
        face_colors, vertex_colors = mesh_albedo(mesh, color_source)
        textures = None
        if mesh.textured and color_source in ("auto", "texture"):
            textures = mesh_textures(mesh)
        elif color_source == "texture":
            raise InputError("render.mesh: color_source='texture' but the mesh has no base-colour texture")
        return cls(mesh.vertices, mesh.faces, vertex_normals=mesh.vertex_normals, face_colors=face_colors,
                   vertex_colors=vertex_colors, face_part=mesh.face_part, textures=textures)

    def cast(self, origins, directions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First hits of rays. origins, directions : (N, 3) world (directions need not be unit).

        Returns t (N,) float32 in multiples of |direction| (-1 = miss), face (N,) int32 (-1 = miss) and
        barycentrics uv (N, 2) float32 (hit = u·p0 + v·p1 + (1-u-v)·p2 of the face's vertices).
        """
        o = np.asarray(origins, np.float64).reshape(-1, 3) - self.origin
        d = np.asarray(directions, np.float64).reshape(-1, 3)
        n = len(o)
        out_t = wp.empty(n, dtype=float, device="cpu")
        out_f = wp.empty(n, dtype=wp.int32, device="cpu")
        out_uv = wp.empty(n, dtype=wp.vec2, device="cpu")
        wp.launch(_cast_kernel, dim=n, device="cpu",
                  inputs=[self.mesh.id, wp.array(o.astype(np.float32), dtype=wp.vec3, device="cpu"),
                          wp.array(d.astype(np.float32), dtype=wp.vec3, device="cpu"), MAX_T, out_t, out_f, out_uv])
        return out_t.numpy(), out_f.numpy(), out_uv.numpy()

    def render(self, w2c, fx, fy, cx, cy, width: int, height: int, *, supersample: int = 1,
               background=(0.0, 0.0, 0.0), light: str = "fixed", light_dir=(0.0, 0.0, 1.0), ambient: float = 0.3,
               threads: int = 0, on_progress=None, stats: dict | None = None) -> dict[str, np.ndarray]:
        """Render C views. w2c : (C, 4, 4) OpenCV world->camera; fx.. : (C,) or scalars, pixels.

        Returns rgb (C, H, W, 3) float32, alpha (C, H, W) float32, depth (C, H, W) float32 camera z (0 =
        miss), normal (C, H, W, 3) float32 world, camera-facing (0 = miss), part_id and face_id
        (C, H, W) int32 (-1 = miss). light_dir: world direction towards the light (for light='fixed').
        threads: worker threads (0 = one per core); results do not depend on it.
        stats: if a dict, gets "tasks": [(thread name, CPU s)] per launch (for benchmarks).
        """
        w2c = np.asarray(w2c, np.float64).reshape(-1, 4, 4)
        C, H, W = len(w2c), int(height), int(width)
        if C == 0:
            raise InputError("render.mesh: no cameras to render")
        if supersample < 1:
            raise InputError(f"render.mesh: supersample must be >= 1, got {supersample}")
        if light not in LIGHT_MODES:
            raise InputError(f"render.mesh: light must be one of {tuple(LIGHT_MODES)}, got {light!r}")
        ld = np.asarray(light_dir, np.float64).reshape(3)
        if light == "fixed" and not np.linalg.norm(ld) > 0:
            raise InputError(f"render.mesh: light_dir must be a nonzero vector, got {ld.tolist()}")
        ld = ld / (np.linalg.norm(ld) or 1.0)
        intr = np.stack([np.broadcast_to(np.asarray(a, np.float64), (C,)) for a in (fx, fy, cx, cy)], 1)
        rot = w2c[:, :3, :3]
        eye = -np.einsum("cji,cj->ci", rot, w2c[:, :3, 3]) - self.origin  # camera centres, shifted frame
        args = [
            self.mesh.id,
            wp.array(rot.astype(np.float32), dtype=wp.mat33, device="cpu"),
            wp.array(eye.astype(np.float32), dtype=wp.vec3, device="cpu"),
            wp.array(intr.astype(np.float32), dtype=wp.vec4, device="cpu"),
        ]
        shading = [self._tri, self._vnormal, int(self.use_vnormal), self._fcolor, self._vcolor, int(self.use_vcolor),
                   self._fpart, LIGHT_MODES[light], wp.vec3(*ld.astype(np.float32)), float(ambient),
                   wp.vec3(*np.asarray(background, np.float32).reshape(3)), self._tx]
        outs = [wp.empty((C, H, W), dtype=wp.vec3, device="cpu"), wp.empty((C, H, W), dtype=float, device="cpu"),
                wp.empty((C, H, W), dtype=float, device="cpu"), wp.empty((C, H, W), dtype=wp.vec3, device="cpu"),
                wp.empty((C, H, W), dtype=wp.int32, device="cpu"), wp.empty((C, H, W), dtype=wp.int32, device="cpu")]
        n_threads = default_threads() if threads <= 0 else int(threads)
        if threads <= 0 and C * H * W * supersample * supersample < SMALL_RENDER_RAYS:
            n_threads = 1  # a thread pool costs more than it saves on tiny renders
        tasks = _split(C, H, n_threads * TASKS_PER_THREAD if n_threads > 1 else 1)

        task_cpu = []

        def run(task):
            c0, nc, r0, nr = task
            t0 = time.thread_time()
            wp.launch(_render_kernel, dim=(nc, nr, W), device="cpu",
                      inputs=args + [c0, r0, int(supersample), MAX_T] + shading + outs)
            task_cpu.append((threading.current_thread().name, time.thread_time() - t0))
            return nc * nr

        done = 0
        if n_threads == 1:
            for t in tasks:
                done += run(t)
                if on_progress:
                    on_progress(done, C * H)
        else:
            with ThreadPoolExecutor(max_workers=n_threads, thread_name_prefix="sb-meshrender") as pool:
                for n in pool.map(run, tasks):
                    done += n
                    if on_progress:
                        on_progress(done, C * H)
        if stats is not None:
            stats["tasks"] = task_cpu
        rgb, alpha, depth, normal, part, face = (o.numpy() for o in outs)
        return {"rgb": rgb, "alpha": alpha, "depth": depth, "normal": normal, "part_id": part, "face_id": face}


def mesh_textures(mesh: Mesh) -> dict:
    """The texture inputs of MeshRaycaster for a textured Mesh: uv (V, 2), face_tex (F,), face_tpu (F,),
    pyramids [[(H, W, 3) float32 levels]] (nodes/mesh/texture.py)."""
    from ..mesh.texture import mip_pyramid, texels_per_unit

    face_tex = np.asarray(mesh.part_textures, np.int64)[mesh.face_part]
    pyramids = [[lv[:, :, :3] for lv in mip_pyramid(t)] for t in mesh.textures]
    tpu = np.zeros(len(mesh.faces))
    for t, pyr in enumerate(pyramids):
        m = np.flatnonzero(face_tex == t)
        tpu[m] = texels_per_unit(mesh, m, pyr[0].shape[:2])
    return {"uv": mesh.vertex_uvs, "face_tex": face_tex, "face_tpu": tpu, "pyramids": pyramids}


def _texture_struct(textures: dict | None, F: int) -> _Textures:
    tx = _Textures()
    i32, f32 = np.int32, np.float32
    if textures is None:
        tx.enabled = 0
        z = wp.zeros(1, dtype=wp.int32, device="cpu")
        tx.uv, tx.face_tex = wp.zeros(1, dtype=wp.vec2, device="cpu"), z
        tx.face_tpu = wp.zeros(1, dtype=float, device="cpu")
        tx.tex_lvl0 = tx.tex_nlvl = tx.lvl_off = tx.lvl_w = tx.lvl_h = z
        tx.texels = wp.zeros(1, dtype=wp.vec3, device="cpu")
        return tx
    lvl0, nlvl, off, ws, hs, chunks = [], [], [], [], [], []
    total = 0
    for pyr in textures["pyramids"]:
        lvl0.append(len(off))
        nlvl.append(len(pyr))
        for lv in pyr:
            off.append(total)
            hs.append(lv.shape[0])
            ws.append(lv.shape[1])
            chunks.append(np.ascontiguousarray(lv, f32).reshape(-1, 3))
            total += lv.shape[0] * lv.shape[1]
    if total >= 2 ** 31:
        raise InputError(f"render.mesh: textures hold {total} texels, more than a 32-bit index reaches")
    arr = lambda a, dt, wdt: wp.array(np.ascontiguousarray(a, dt), dtype=wdt, device="cpu")  # noqa: E731
    tx.enabled = 1
    tx.uv = arr(np.asarray(textures["uv"], f32).reshape(-1, 2), f32, wp.vec2)
    tx.face_tex = arr(np.asarray(textures["face_tex"]).reshape(F), i32, wp.int32)
    tx.face_tpu = arr(np.asarray(textures["face_tpu"]).reshape(F), f32, float)
    tx.tex_lvl0, tx.tex_nlvl = arr(lvl0, i32, wp.int32), arr(nlvl, i32, wp.int32)
    tx.lvl_off, tx.lvl_w, tx.lvl_h = arr(off, i32, wp.int32), arr(ws, i32, wp.int32), arr(hs, i32, wp.int32)
    tx.texels = arr(np.concatenate(chunks), f32, wp.vec3)
    return tx


def _split(C: int, H: int, n_tasks: int) -> list[tuple[int, int, int, int]]:
    """(cam0, n_cams, row0, n_rows) launches covering C x H: whole cameras when there are enough, else bands."""
    if n_tasks <= 1:
        return [(0, C, 0, H)]
    if C >= n_tasks:
        edges = np.linspace(0, C, n_tasks + 1).round().astype(int)
        return [(int(a), int(b - a), 0, H) for a, b in zip(edges[:-1], edges[1:]) if b > a]
    bands = max(1, math.ceil(n_tasks / C))
    edges = np.linspace(0, H, min(bands, H) + 1).round().astype(int)
    return [(c, 1, int(a), int(b - a)) for c in range(C) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def default_light_dir(frame: str) -> np.ndarray:
    """A light from above and in front (azimuth 0 side) in the mesh frame: up + 0.5 e1 + 0.3 e2."""
    from ..cameras.orbit import FRAME_AXES

    e1, e2, up = FRAME_AXES[frame]
    d = up + 0.5 * e1 + 0.3 * e2
    return d / np.linalg.norm(d)


@node("render.mesh", version="2")
def render_mesh(
    mesh: Mesh,
    cameras: Cameras,
    *,
    background: Annotated[tuple[Annotated[float, Field(ge=0, le=1)], Annotated[float, Field(ge=0, le=1)],
                                Annotated[float, Field(ge=0, le=1)]],
                          Field(description="RGB in [0, 1] where no surface is hit")] = (0.0, 0.0, 0.0),
    light: Annotated[Literal["fixed", "headlight", "none"], Field(
        description="fixed: a world light (view-independent, what SH degree 0 can fit); headlight: light at "
                    "the camera; none: flat albedo")] = "fixed",
    light_dir: Annotated[tuple[float, float, float] | None, Field(
        description="world direction towards the light for light=fixed; default up + 0.5 e1 + 0.3 e2 of the "
                    "mesh frame")] = None,
    ambient: Annotated[float, Field(ge=0, le=1, description="ambient fraction of the shading")] = 0.3,
    color_source: Annotated[Literal["auto", "texture", "vertex", "part", "white"], Field(
        description="albedo: auto = base-colour texture where a part has one, else vertex colours, else part "
                    "colours; texture = require a texture")] = "auto",
    supersample: Annotated[int, Field(ge=1, le=8, description="s x s rays per pixel for anti-aliased RGB/alpha "
                                      "(depth, normal and ids come from the pixel-centre ray)")] = 1,
    threads: Annotated[int, Field(ge=0, le=256, description="worker threads, 0 = one per core; the result does "
                                  "not depend on it")] = 0,
) -> RenderSet:
    """Ground-truth renders of a mesh: Lambert RGB, alpha, camera-z depth, world normal, part and face ids.

    RGB uses the base-colour texture (perspective-correct UVs from the ray hit's barycentrics, trilinear
    mip lookup at the pixel footprint) × part colour on textured parts, else vertex colours, else
    ``part_colors`` (see ``mesh_albedo``); ``light=none`` gives the unlit albedo image. Normals are interpolated vertex
    normals when the mesh has them, else face normals, always flipped to face the camera. face id goes to
    ``extras["face_id"]``. Conventions: docs/conventions.md.
    """
    if len(cameras) == 0:
        raise InputError("render.mesh: cameras has no views")
    caster = MeshRaycaster.from_mesh(mesh, color_source=color_source)
    ld = default_light_dir(mesh.frame) if light_dir is None else np.asarray(light_dir, np.float64)
    out = caster.render(cameras.w2c, cameras.fx, cameras.fy, cameras.cx, cameras.cy, cameras.width, cameras.height,
                        supersample=supersample, background=background, light=light, light_dir=ld, ambient=ambient,
                        threads=threads, on_progress=lambda d, t: progress(d, t, "ray casting rows"))
    return RenderSet(out["rgb"], out["alpha"], out["depth"], out["normal"], out["part_id"], cameras,
                     list(mesh.part_names), {"face_id": out["face_id"]})
