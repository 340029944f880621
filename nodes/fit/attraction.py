"""Mesh attraction: distance of each Gaussian mean to the source mesh, by Warp closest-point queries.

The seed's fix for "Gaussians drift off the surface": add ``weight * mean(d_i) / diag`` to the loss, d_i the
distance of mean i to the mesh. A ``wp.Mesh`` BVH answers ``wp.mesh_query_point_no_sign`` per mean; the
closest point q_i comes back as a constant, so torch's gradient of ``||m_i - q_i||`` is exactly the unit
direction (m_i - q_i) / d_i, the gradient of the true distance field (envelope theorem: moving q along
the surface does not change d to first order).

Cost: the query ran once per step for every mean (20k on the gearbox's 34k faces: ~30 ms CPU unbounded, ~17 ms
with a bounded search, as much as the rest of the step). So each point tracks its nearest faces:
- **Tracked faces with a clearance (issue 19).** When a point is refreshed it records its nearest face, the
  runner-up (the next nearest face) and the clearance c: its distance to the nearest face other than those two
  (every face within a radius has its bounding box in a box query around the point; none: c = that radius). At a
  later step, after moving by δ from that reference position, every other face is at least c − δ away (triangle
  inequality), so while the nearer of the two tracked faces, at distance d, satisfies d + margin <= c − δ, it is
  the nearest face and the answer is its closest point: two point-triangle tests instead of a BVH descent (one,
  while the nearest face alone is certified by the clearance past it, c1).
  Otherwise the point is refreshed from one box query of radius d + margin + ``reach`` (``BOX_REFRESH``; a point
  with no face yet takes a BVH query first). The runner-up matters: a mean just outside a convex edge (tooth tips,
  rims) is equally near both faces of the edge, so one tracked face could never be certified; on the demo's fit
  late steps sent 1 614 of 26 271 means a call to the BVH with one face and 34 with two. The demo's means move
  0.01–0.08 mm a step early in the fit (Adam's steps are ~lr, 5e-4 of the 89 mm extent) and 1e-4 mm at the end;
  measured on its recorded motion (``benchmarks/support/attraction_replay.py``), the query took 18 / 8.4 / 5.6 ms
  CPU a call (steps 1–100 / 501–560 / 901–960) with one tracked face and a BVH refresh, 6.9 / 2.5 / 1.9 ms now.
  Faces are evaluated by the BVH's own per-face arithmetic (``FACE_QUERY_SNIPPET``, Warp's leaf test as native
  code): an answer on the face the unbounded BVH query returns has its bytes; an answer on another face only
  happens at a tie (a point over the edge or vertex both faces share: the same distance to float32 rounding,
  ~0.4 % of the demo's answers early in the fit), where the BVH's pick depends on its traversal order.
- **Both threads.** The queries are independent: they are cut into the rasteriser's ranges and run on its pool.
- **Beside the step (issue 19).** The query reads only the means, which do not change between the start of a
  step and its Adam update: ``prefetch`` starts it on a thread of its own when the step begins, as one launch,
  and ``loss`` picks up its answer. It then runs while the rasteriser's serial parts (sorts, Python, the loss,
  Adam) leave a core idle, instead of after the render. The answer is the same query's, so the same bytes.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
import torch

from splatbridge import InputError
from splatbridge.artifacts import Mesh

_KERNEL = None
_TRACKED = None
FACE_QUERY_SNIPPET = """
const wp::Mesh& m = *(const wp::Mesh*)(mesh);
int i = m.indices[face * 3 + 0];
int j = m.indices[face * 3 + 1];
int k = m.indices[face * 3 + 2];
wp::vec3 p = m.points[i];
wp::vec3 q = m.points[j];
wp::vec3 r = m.points[k];
wp::vec3 e0 = q - p;
wp::vec3 e1 = r - p;
wp::vec3 e2 = r - q;
wp::vec3 normal = wp::cross(e0, e1);
if (wp::length(normal) / (wp::dot(e0, e0) + wp::dot(e1, e1) + wp::dot(e2, e2)) < 1.e-6f)
    return wp::vec3(0.0f, 0.0f, 1.0e30f);
wp::vec2 barycentric = wp::closest_point_to_triangle(p, q, r, point);
float u = barycentric[0];
float v = barycentric[1];
float w = 1.f - u - v;
wp::vec3 c = u * p + v * q + w * r;
float dist_sq = wp::length_sq(c - point);
return wp::vec3(1.0f - v - w, v, dist_sq);
"""
QUERIES_PER_THREAD = 2000  # below this many points one launch is cheaper than waking a second thread
TRACK = True  # each point keeps its nearest faces while a clearance certifies them (False: the wave-6 query, a BVH
# search per point bounded by its last distance plus its move; kept for the benchmarks' "before" path)
BOX_REFRESH = True  # a tracked point that lapses is refreshed from one box query (False: BVH descent + box)
SECOND = True  # also track each point's runner-up face (False: the nearest face alone, as in wave 7)
CLEARANCE_REACH = 2e-3  # the clearance looks this share of the diagonal past the nearest face
PREFETCH = True  # the trainer starts each step's query beside the render (False: the query runs inside the loss)
_BACKGROUND: ThreadPoolExecutor | None = None  # the prefetch thread (one per process, started on first use)
_BACKGROUND_LOCK = threading.Lock()


def _background() -> ThreadPoolExecutor:
    global _BACKGROUND
    with _BACKGROUND_LOCK:
        if _BACKGROUND is None:
            _BACKGROUND = ThreadPoolExecutor(max_workers=1, thread_name_prefix="splat-attract")
        return _BACKGROUND


def _kernel():
    """Build the Warp kernels on first use (importing warp is slow; nodes import this module eagerly)."""
    global _KERNEL, _TRACKED
    if _KERNEL is None:
        import warp as wp

        @wp.kernel
        def closest_points(mesh: wp.uint64, begin: int, points: wp.array(dtype=wp.vec3),
                           max_dist: wp.array(dtype=float), out_points: wp.array(dtype=wp.vec3),
                           out_face: wp.array(dtype=wp.int32)):
            i = begin + wp.tid()
            p = points[i]
            q = wp.mesh_query_point_no_sign(mesh, p, max_dist[i])
            if q.result:
                out_points[i] = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
                out_face[i] = q.face
            else:
                out_points[i] = p
                out_face[i] = -1

        # one face of Warp's own closest-point query (native/mesh.h, mesh_query_point_no_sign's leaf loop), as
        # native code in this kernel's unit: the same float operations, so for the face the BVH would return it
        # gives the BVH's (u, v) bit for bit; and the squared distance the query compares (slivers: +inf, as the
        # query skips them). Returns (u, v, squared distance).
        @wp.func_native(FACE_QUERY_SNIPPET)
        def face_query(mesh: wp.uint64, face: int, point: wp.vec3) -> wp.vec3:
            return wp.vec3()  # (the snippet is the body; naming wp here lets Warp resolve the annotations)

        @wp.func
        def nearest_in_box(mesh: wp.uint64, p: wp.vec3, r: float, skip: int):
            """The three nearest faces within r of p but ``skip`` (every face within r has its box overlapping the
            query box; none: r): (nearest face, its distance, runner-up, its distance, the third's distance, the
            nearest's u, v); faces -1 when none."""
            g = int(-1)
            k2 = int(-1)
            c1 = r
            c2 = r
            c3 = r
            bu = float(0.0)
            bv = float(0.0)
            box = wp.mesh_query_aabb(mesh, p - wp.vec3(r), p + wp.vec3(r))
            k = int(0)
            while wp.mesh_query_next(box, k):
                if k != skip:
                    kq = face_query(mesh, k, p)
                    dk = wp.sqrt(kq[2])
                    if dk < c1:
                        c3 = c2
                        c2 = c1
                        k2 = g
                        c1 = dk
                        g = k
                        bu = kq[0]
                        bv = kq[1]
                    elif dk < c2:
                        c3 = c2
                        c2 = dk
                        k2 = k
                    elif dk < c3:
                        c3 = dk
            return g, c1, k2, c2, c3, bu, bv

        @wp.kernel
        def tracked_closest(mesh: wp.uint64, begin: int, points: wp.array(dtype=wp.vec3), max_dist: float,
                            margin: float, reach: float, second: int, box_refresh: int, ref: wp.array(dtype=wp.vec3),
                            face: wp.array(dtype=wp.int32), face2: wp.array(dtype=wp.int32),
                            clear1: wp.array(dtype=float), clear: wp.array(dtype=float),
                            out_points: wp.array(dtype=wp.vec3), out_face: wp.array(dtype=wp.int32),
                            asked: wp.array(dtype=wp.int32)):
            i = begin + wp.tid()
            p = points[i]
            f = face[i]
            bound = max_dist
            if f >= 0:
                fq = face_query(mesh, f, p)
                d = wp.sqrt(fq[2])
                moved = wp.length(p - ref[i])
                # every face but the nearest was >= clear1[i] from ref[i], so >= clear1[i] - moved from p
                if d + margin <= clear1[i] - moved:
                    out_points[i] = wp.mesh_eval_position(mesh, f, fq[0], fq[1])
                    out_face[i] = f
                    asked[i] = 0
                    return
                g2 = face2[i]
                if g2 >= 0:  # the runner-up: the other face of an edge the point sits over, or across the nearest edge
                    fq2 = face_query(mesh, g2, p)
                    if fq2[2] < fq[2]:
                        fq = fq2
                        f = g2
                        d = wp.sqrt(fq[2])
                # every face but the tracked two was >= clear[i] from ref[i], so >= clear[i] - moved from p
                if d + margin <= clear[i] - moved:
                    out_points[i] = wp.mesh_eval_position(mesh, f, fq[0], fq[1])
                    out_face[i] = f
                    asked[i] = 0
                    return
                bound = d + margin  # the tracked faces bound the distance: a short BVH search
            asked[i] = 1
            g = int(-1)
            c2 = float(0.0)
            c3 = float(0.0)
            k2 = int(-1)
            bu = float(0.0)
            bv = float(0.0)
            if f >= 0 and box_refresh != 0:
                # one box query of radius bound + reach: the nearest, the runner-up and the clearance past them
                g, c1, k2, c2, c3, bu, bv = nearest_in_box(mesh, p, bound + reach, -1)
            if g < 0:
                hit = wp.mesh_query_point_no_sign(mesh, p, bound)
                if not hit.result and bound < max_dist:  # a bound can only miss through float error: ask without it
                    hit = wp.mesh_query_point_no_sign(mesh, p, max_dist)
                if not hit.result:
                    out_points[i] = p
                    out_face[i] = -1
                    face[i] = -1
                    return
                g = hit.face
                bu = hit.u
                bv = hit.v
                d0 = wp.length(p - wp.mesh_eval_position(mesh, g, bu, bv))
                # the BVH's face, then the runner-up and the clearance past it from the other faces within reach
                k2, c2, k3, c3, c4, u2, v2 = nearest_in_box(mesh, p, d0 + reach, g)
            q = wp.mesh_eval_position(mesh, g, bu, bv)
            ref[i] = p
            face[i] = g
            clear1[i] = c2
            if second != 0:
                face2[i] = k2
                clear[i] = c3
            else:
                face2[i] = -1
                clear[i] = c2
            out_points[i] = q
            out_face[i] = g

        _KERNEL = closest_points
        _TRACKED = tracked_closest
    return _KERNEL


def _loaded_kernel():
    """The query kernel with its Warp module compiled and loaded (on the calling thread)."""
    global _LOADED
    kernel = _kernel()
    if not _LOADED:
        import warp as wp

        wp.load_module(kernel.module, device="cpu")
        _LOADED = True
    return kernel


_LOADED = False


def _run_split(run, n: int, split: bool) -> None:
    """``run(a, b)`` over n points: cut into the rasteriser's thread ranges when ``split`` and n is large enough,
    else one launch (the prefetch thread's, or a few points)."""
    from splatbridge.nodes.render import threads

    threads.run_ranges(run, threads.split(n, threads.get_threads() if split and n >= QUERIES_PER_THREAD else 1))


class MeshDistance:
    """Closest-point queries against one triangle mesh (BVH built once, reused every step).

    mesh : Mesh with (V, 3) vertices and (F, 3) faces in the frame of the Gaussians.
    """

    def __init__(self, mesh: Mesh):
        import warp as wp

        if len(mesh.faces) == 0:
            raise InputError("mesh attraction: the mesh has no faces")
        self._wp = wp
        self.device = "cpu"
        self._points = wp.array(np.asarray(mesh.vertices, np.float32), dtype=wp.vec3, device=self.device)
        self._faces = wp.array(np.asarray(mesh.faces, np.int32).reshape(-1), dtype=wp.int32, device=self.device)
        self.mesh = wp.Mesh(points=self._points, indices=self._faces)
        lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
        self.diagonal = float(np.linalg.norm(hi - lo))
        self.max_dist = 1e3 * max(self.diagonal, 1e-6)
        # float32 slack of the bound: distances and moves are rounded to ~1e-7 of the coordinates
        scale = float(np.abs(mesh.vertices).max(initial=0.0))
        self._margin = 1e-4 * max(self.diagonal, 1e-6) + 1e-6 * scale
        # the tracked query's slack (a distance, a clearance and a move, each within a few float32 ulps of the
        # coordinates) and how far past the nearest face its clearance looks (faces within reach are listed)
        self._cert_margin = 1e-6 * max(self.diagonal, 1e-6) + 8e-7 * scale
        self._reach = CLEARANCE_REACH * max(self.diagonal, 1e-6)
        # per point (Warp arrays): reference position, nearest face, runner-up face, the clearances past the nearest
        # and past both
        self._track = None
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # TRACK off: (points, distances) of the last query
        self.asked = 0  # points of the last query that went to the BVH (the rest kept their face)
        self._pending: tuple[tuple, Future] | None = None  # a prefetched query: (key of its means, future)

    @staticmethod
    def _key(means: torch.Tensor) -> tuple:
        """Which values a tensor holds now: storage, shape, and its version (bumped by every in-place update)."""
        return (means.data_ptr(), tuple(means.shape), means.dtype, means._version)

    def prefetch(self, means: torch.Tensor) -> None:
        """Start ``closest`` of ``means`` on the background thread; the next ``loss`` of the same, unchanged
        tensor takes its answer (a changed or other tensor: ``loss`` queries again itself). The points are
        copied here, so the query never reads memory the optimiser is writing."""
        self._settle()
        _loaded_kernel()  # compiled here: Warp's code generation must not run on two threads at once
        pts = means.detach().cpu().numpy().astype(np.float32, copy=True).reshape(-1, 3)
        self._pending = (self._key(means), _background().submit(self._closest, pts, False))

    def _settle(self):
        """Wait for a prefetch nobody took (its tracked-face update must land before the next query starts)."""
        if self._pending is not None:
            pending, self._pending = self._pending, None
            pending[1].result()

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """points (N, 3) -> closest surface points (N, 3) float32 and their face ids (N,) int32.

        When the last call had as many points (a fit step after the one before, no densification in
        between), each point keeps its face while its clearance certifies it (module docstring)."""
        self._settle()
        return self._closest(points, True)

    def _closest(self, points: np.ndarray, split: bool) -> tuple[np.ndarray, np.ndarray]:
        pts = np.ascontiguousarray(points, np.float32).reshape(-1, 3)
        n = len(pts)
        if n == 0:
            return np.zeros((0, 3), np.float32), np.zeros(0, np.int32)
        if TRACK:
            return self._tracked(pts, split)
        self.asked = n
        # before the tracked query: each search bounded by the last distance plus the distance moved
        radius = np.full(n, self.max_dist, np.float32)
        if self._last is not None and len(self._last[0]) == n:
            last_pts, last_d = self._last
            radius = np.minimum(radius, last_d + np.linalg.norm(pts - last_pts, axis=1) + self._margin)
        q, f = self._query(pts, radius, split)
        miss = f < 0  # a bound can only miss through float error: ask those again without it
        if miss.any() and np.any(radius[miss] < self.max_dist):
            q[miss], f[miss] = self._query(pts[miss], np.full(int(miss.sum()), self.max_dist, np.float32), split)
        # a copy: the caller's array may be the live parameter (a torch view), updated in place by the optimiser
        self._last = (pts.copy(), np.linalg.norm(pts - q, axis=1).astype(np.float32))
        return q, f

    def _tracked(self, pts: np.ndarray, split: bool) -> tuple[np.ndarray, np.ndarray]:
        """Closest points by the tracked query (module docstring): per point, its last nearest face (or runner-up)
        while the clearance certifies it, else a box query that refreshes both faces and the clearances."""
        wp = self._wp
        n = len(pts)
        if self._track is None or self._track[0].shape[0] != n:  # first call, or densified: no face known
            self._track = (wp.zeros(n, dtype=wp.vec3, device=self.device),
                           wp.full(n, -1, dtype=wp.int32, device=self.device),
                           wp.full(n, -1, dtype=wp.int32, device=self.device),
                           wp.zeros(n, dtype=float, device=self.device),
                           wp.zeros(n, dtype=float, device=self.device))
        ref, face, face2, clear1, clear = self._track
        p = wp.array(pts, dtype=wp.vec3, device=self.device)  # a copy: the caller's array may be the live means
        q = wp.empty(n, dtype=wp.vec3, device=self.device)
        f = wp.empty(n, dtype=wp.int32, device=self.device)
        asked = wp.empty(n, dtype=wp.int32, device=self.device)
        _loaded_kernel()

        def run(a: int, b: int) -> None:
            wp.launch(_TRACKED, dim=b - a, inputs=[self.mesh.id, a, p, self.max_dist, self._cert_margin, self._reach,
                                                   int(SECOND), int(BOX_REFRESH), ref, face, face2, clear1, clear],
                      outputs=[q, f, asked], device=self.device)

        _run_split(run, n, split)
        self.asked = int(asked.numpy().sum())
        return q.numpy(), f.numpy()

    def _query(self, pts: np.ndarray, radius: np.ndarray, split: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """One bounded BVH query per point; ``split``: over the rasteriser's threads (else one launch, for the
        prefetch thread). Each point's answer is its own launch's, whatever the split."""
        wp = self._wp
        n = len(pts)
        p = wp.array(pts, dtype=wp.vec3, device=self.device)
        r = wp.array(radius, dtype=float, device=self.device)
        q = wp.empty(n, dtype=wp.vec3, device=self.device)
        f = wp.empty(n, dtype=wp.int32, device=self.device)

        def run(a: int, b: int) -> None:
            wp.launch(_kernel(), dim=b - a, inputs=[self.mesh.id, a, p, r], outputs=[q, f], device=self.device)

        _run_split(run, n, split)
        return q.numpy(), f.numpy()

    def distances(self, points: np.ndarray) -> np.ndarray:
        """Unsigned distance (N,) float64 of each point to the mesh."""
        q, _ = self.closest(points)
        return np.linalg.norm(np.asarray(points, np.float64) - q, axis=1)

    def loss(self, means: torch.Tensor) -> torch.Tensor:
        """mean_i ||m_i - q_i|| / diagonal, differentiable in the means (gradient = unit direction away from
        the closest point, scaled by 1 / (N diagonal))."""
        pending, self._pending = self._pending, None
        if pending is not None and pending[0] == self._key(means):
            q, _ = pending[1].result()
        else:
            if pending is not None:
                pending[1].result()
            q, _ = self.closest(means.detach().cpu().numpy())
        q = torch.from_numpy(q).to(means.dtype)
        d = (means - q).norm(dim=1)
        return d.mean() / self.diagonal
