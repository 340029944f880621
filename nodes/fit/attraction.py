"""Mesh attraction: distance of each Gaussian mean to the source mesh, by Warp closest-point queries.

The seed's fix for "Gaussians drift off the surface": add ``weight * mean(d_i) / diag`` to the loss, d_i the
distance of mean i to the mesh. A ``wp.Mesh`` BVH answers ``wp.mesh_query_point_no_sign`` per mean; the
closest point q_i comes back as a constant, so torch's gradient of ``||m_i - q_i||`` is exactly the unit
direction (m_i - q_i) / d_i, the gradient of the true distance field (envelope theorem: moving q along
the surface does not change d to first order).

Cost: the query ran once per step for every mean (20k on the gearbox's 34k faces: ~39 ms CPU, as much as
the rest of the step). Two things make it cheap without changing its answer:
- **A per-point search radius.** Means move little per step, and by the triangle inequality the distance now is
  at most the last distance plus the distance moved, so that (plus a float32 margin) bounds the BVH search. The
  BVH prunes every node farther than the best distance so far, so a bound the true distance lies within
  returns the same face, u and v as an unbounded query; only far fewer nodes are opened.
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
QUERIES_PER_THREAD = 2000  # below this many points one launch is cheaper than waking a second thread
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
    """Build the Warp kernel on first use (importing warp is slow; nodes import this module eagerly)."""
    global _KERNEL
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

        _KERNEL = closest_points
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
        self._margin = 1e-4 * max(self.diagonal, 1e-6) + 1e-6 * float(np.abs(mesh.vertices).max(initial=0.0))
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (points, distances) of the last query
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
        """Wait for a prefetch nobody took (its ``_last`` update must land before the next query starts)."""
        if self._pending is not None:
            pending, self._pending = self._pending, None
            pending[1].result()

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """points (N, 3) -> closest surface points (N, 3) float32 and their face ids (N,) int32.

        When the last call had as many points (a fit step after the one before, no densification in
        between), each search is bounded by that call's distance plus how far the point moved."""
        self._settle()
        return self._closest(points, True)

    def _closest(self, points: np.ndarray, split: bool) -> tuple[np.ndarray, np.ndarray]:
        pts = np.ascontiguousarray(points, np.float32).reshape(-1, 3)
        n = len(pts)
        if n == 0:
            return np.zeros((0, 3), np.float32), np.zeros(0, np.int32)
        radius = np.full(n, self.max_dist, np.float32)
        if self._last is not None and len(self._last[0]) == n:
            last_pts, last_d = self._last
            moved = np.linalg.norm(pts - last_pts, axis=1)
            radius = np.minimum(radius, last_d + moved + self._margin)
        q, f = self._query(pts, radius, split)
        miss = f < 0  # a bound can only miss through float error: ask those again without it
        if miss.any() and np.any(radius[miss] < self.max_dist):
            q[miss], f[miss] = self._query(pts[miss], np.full(int(miss.sum()), self.max_dist, np.float32), split)
        # a copy: the caller's array may be the live parameter (a torch view), updated in place by the optimiser
        self._last = (pts.copy(), np.linalg.norm(pts - q, axis=1).astype(np.float32))
        return q, f

    def _query(self, pts: np.ndarray, radius: np.ndarray, split: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """One bounded BVH query per point; ``split``: over the rasteriser's threads (else one launch, for the
        prefetch thread). Each point's answer is its own launch's, whatever the split."""
        from splatbridge.nodes.render import threads

        wp = self._wp
        n = len(pts)
        p = wp.array(pts, dtype=wp.vec3, device=self.device)
        r = wp.array(radius, dtype=float, device=self.device)
        q = wp.empty(n, dtype=wp.vec3, device=self.device)
        f = wp.empty(n, dtype=wp.int32, device=self.device)

        def run(a: int, b: int) -> None:
            wp.launch(_kernel(), dim=b - a, inputs=[self.mesh.id, a, p, r], outputs=[q, f], device=self.device)

        threads.run_ranges(run, threads.split(n, threads.get_threads() if split and n >= QUERIES_PER_THREAD else 1))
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
