"""Mesh attraction: Warp closest points match trimesh, the gradient is the unit direction, and fitting
with it keeps the splats on the surface (p95 distance <= 1 % of the bbox diagonal) while without it they
drift measurably further."""

import numpy as np
import pytest
import torch
import trimesh
from fitkit import orbit_cameras, raycast_render, sphere_box_mesh, surface_gaussians

from splatbridge import InputError
from splatbridge.artifacts import Mesh
from splatbridge.nodes.fit import FitConfig, fit_gaussians
from splatbridge.nodes.fit.attraction import MeshDistance


def test_closest_points_match_trimesh():
    mesh = sphere_box_mesh()
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1.2, 1.2, (500, 3))
    q, face = MeshDistance(mesh).closest(pts)
    q_ref, d_ref, _ = trimesh.proximity.closest_point(mesh.to_trimesh(), pts)
    d = np.linalg.norm(pts - q, axis=1)
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=2e-6)
    assert np.all(face >= 0)


def test_gradient_is_unit_direction_and_matches_finite_differences():
    mesh = sphere_box_mesh()
    md = MeshDistance(mesh)
    rng = np.random.default_rng(2)
    pts = torch.tensor(rng.uniform(-1.0, 1.0, (64, 3)), dtype=torch.float32, requires_grad=True)
    md.loss(pts).backward()
    q, _ = md.closest(pts.detach().numpy())
    direction = (pts.detach().numpy() - q)
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    expected = direction / (len(pts) * md.diagonal)
    np.testing.assert_allclose(pts.grad.numpy(), expected, rtol=1e-4, atol=1e-9)
    # central differences of the true unsigned distance (float64 points through the same BVH)
    h = 1e-3
    p0 = pts.detach().numpy().astype(np.float64)
    for axis in range(3):
        e = np.zeros(3)
        e[axis] = h
        fd = (md.distances(p0 + e) - md.distances(p0 - e)) / (2 * h)
        np.testing.assert_allclose(fd, direction[:, axis], atol=2e-3)


def test_empty_mesh_is_an_input_error():
    with pytest.raises(InputError, match="no faces"):
        MeshDistance(Mesh(np.zeros((3, 3)), np.zeros((0, 3), int)))


def test_attraction_needs_the_mesh_input(sphere_box):
    mesh, cams, target = sphere_box
    with pytest.raises(InputError, match="mesh"):
        fit_gaussians(surface_gaussians(mesh, 50), cams, target, None, FitConfig(iterations=1, mesh_attraction=1.0))


def test_attraction_keeps_gaussians_on_the_surface():
    mesh = sphere_box_mesh()
    cams = orbit_cameras(8, 32)
    target = raycast_render(mesh, cams)
    g0 = surface_gaussians(mesh, 400, seed=3)
    md = MeshDistance(mesh)
    p95 = {}
    for w in (0.0, 5.0):
        cfg = FitConfig(iterations=120, mesh_attraction=w, densify=False, seed=0)
        g = fit_gaussians(g0, cams, target, mesh, cfg).gaussians
        p95[w] = np.percentile(md.distances(g.means), 95) / md.diagonal
    assert p95[5.0] <= 0.01, p95
    assert p95[0.0] > 3 * p95[5.0], p95


def test_tracked_query_of_moving_points_equals_the_unbounded_query(monkeypatch):
    """Each point keeps its nearest face while its clearance certifies it; the answer must not change. The
    points take steps of four sizes (tiny, a tenth of the size, jumps across the part) and the tracked answer is
    the unbounded BVH query's (same face: the same bytes, by the BVH's own per-face arithmetic; another face only
    at a tie, the same distance), the same bytes on one and on two threads, and trimesh's distances."""
    from splatbridge.nodes.render import threads

    mesh = sphere_box_mesh()
    tm = mesh.to_trimesh()
    rng = np.random.default_rng(4)
    X0 = rng.uniform(-1.1, 1.1, (3000, 3)).astype(np.float32)
    answers = {}
    for n_threads in (1, 2):
        monkeypatch.setattr(threads, "_N_THREADS", n_threads)
        md = MeshDistance(mesh)
        X, run, steps = X0, [], np.random.default_rng(5)
        for scale in (1e-3, 0.1, 1.0, 1e-3):
            X = X + steps.normal(0, scale, X.shape).astype(np.float32)
            q, f = md.closest(X)
            run.append((q, f))
            _assert_unbounded_answer(md, X, q, f)
            _, d_ref, _ = trimesh.proximity.closest_point(tm, X)
            np.testing.assert_allclose(np.linalg.norm(X - q, axis=1), d_ref, rtol=0, atol=2e-6)
        answers[n_threads] = run
        q10, f10 = md.closest(X[:10])  # another point count (densification): every point queried, still right
        assert md.asked == 10
        np.testing.assert_array_equal(f10, md._query(X[:10], np.full(10, md.max_dist, np.float32))[1])
    for (q1, f1), (q2, f2) in zip(answers[1], answers[2]):
        np.testing.assert_array_equal(q1, q2)
        np.testing.assert_array_equal(f1, f2)


def test_points_near_the_surface_keep_their_face_without_a_bvh_query():
    """Means on the surface that move a little (a fit step) are answered from their tracked face: few go to the
    BVH, and the answers are the unbounded BVH query's (near the surface trimesh's own closest_point misses the
    nearest face of a few points by up to 3e-5, so it is not the reference here). The points are updated in place
    (the optimiser moves the live means), and a jump across the part sends every moved point back to the BVH."""
    mesh = sphere_box_mesh()
    tm = mesh.to_trimesh()
    rng = np.random.default_rng(9)
    X = (tm.sample(2000, seed=3) + rng.normal(0, 1e-3, (2000, 3))).astype(np.float32)
    md = MeshDistance(mesh)
    md.closest(X)
    assert md.asked == len(X)
    for _ in range(3):
        X += rng.normal(0, 1e-4, X.shape).astype(np.float32)  # in place, as the optimiser does
        q, f = md.closest(X)
        assert md.asked <= 0.05 * len(X), md.asked
        _assert_unbounded_answer(md, X, q, f, max_ties=0.01)  # on the surface few points sit over an edge
    X[:500] += rng.normal(0, 0.5, (500, 3)).astype(np.float32)
    q, f = md.closest(X)
    assert md.asked >= 450, md.asked
    _assert_unbounded_answer(md, X, q, f)


def _assert_unbounded_answer(md, X, q, f, max_ties=1.0):
    """The unbounded BVH query's answer: where the face is the same, the same bytes (the BVH's own per-face
    arithmetic); another face only where both are equally near (a point over the edge or vertex they share: the
    same distance to float32 rounding), and at most ``max_ties`` of the points."""
    q_ref, f_ref = md._query(X, np.full(len(X), md.max_dist, np.float32))
    same = f == f_ref
    np.testing.assert_array_equal(q[same], q_ref[same])
    np.testing.assert_allclose(np.linalg.norm(X - q, axis=1), np.linalg.norm(X - q_ref, axis=1), rtol=0, atol=1e-6)
    assert (~same).mean() <= max_ties, f"{int((~same).sum())} of {len(X)} answers on another face"


def test_points_over_an_edge_keep_both_faces_without_a_bvh_query(monkeypatch):
    """A mean just outside a convex edge (a gear's tooth tip, a box's rim) is equally near both faces of the edge,
    so one tracked face can never be certified: the runner-up face is tracked too (issue 19; in the demo's fit
    1 614 of 26 271 means a call went to the BVH late in the fit without it, 34 with it)."""
    from splatbridge.nodes.fit import attraction

    tb = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    box = Mesh(np.asarray(tb.vertices, np.float64), np.asarray(tb.faces, np.int64))
    rng = np.random.default_rng(2)
    t = rng.uniform(-0.8, 0.8, 600)
    off = rng.uniform(0.02, 0.2, (600, 1)) * np.array([[1.0, 1.0]]) / np.sqrt(2.0)
    X = np.column_stack([1.0 + off[:, 0], 1.0 + off[:, 1], t]).astype(np.float32)  # outside the edge x = y = 1
    asked = {}
    for second in (True, False):
        monkeypatch.setattr(attraction, "SECOND", second)
        md = MeshDistance(box)
        Y = X.copy()
        md.closest(Y)
        for _ in range(3):
            Y += rng.normal(0, 1e-4, Y.shape).astype(np.float32)
            q, f = md.closest(Y)
            _assert_unbounded_answer(md, Y, q, f)  # every point is at a tie here
            np.testing.assert_allclose(q[:, :2], 1.0, atol=1e-5)  # the closest point is on the edge
        asked[second] = md.asked
    assert asked[True] <= 0.02 * len(X) and asked[False] >= 0.9 * len(X), asked


def test_prefetched_query_is_the_loss_query_run_beside_the_step(monkeypatch):
    """issue 19: the trainer starts each step's query with ``prefetch`` (one launch on the background thread)
    and ``loss`` takes its answer: the same value and gradient bytes as a plain ``loss`` (up to ties once a stale
    prefetch gave the two another history), one query per step,
    not on the caller's thread. Means changed in place after the prefetch are queried again."""
    import threading

    mesh = sphere_box_mesh()
    md, ref = MeshDistance(mesh), MeshDistance(mesh)
    rng = np.random.default_rng(6)
    X = torch.tensor(rng.uniform(-1.1, 1.1, (3000, 3)), dtype=torch.float32, requires_grad=True)
    calls = []
    query = md._tracked
    monkeypatch.setattr(md, "_tracked", lambda p, split: (calls.append((threading.current_thread().name, split)),
                                                          query(p, split))[1])
    for step in range(4):
        md.prefetch(X)
        if step == 2:  # the optimiser moved the means after the prefetch: its answer is stale
            with torch.no_grad():
                X += torch.from_numpy(rng.normal(0, 0.05, (3000, 3)).astype(np.float32))
        v = md.loss(X)
        (g,) = torch.autograd.grad(v, X)
        v_ref = ref.loss(X)
        (g_ref,) = torch.autograd.grad(v_ref, X)
        if step < 2:
            assert torch.equal(v, v_ref) and torch.equal(g, g_ref), step
        else:  # md's tracked faces now come from the stale prefetch: another history, the same answer up to ties
            torch.testing.assert_close(v, v_ref, rtol=1e-6, atol=0)
            torch.testing.assert_close(g, g_ref, rtol=0, atol=1e-4 * float(g_ref.abs().max()))
        with torch.no_grad():
            X += torch.from_numpy(rng.normal(0, 1e-3, (3000, 3)).astype(np.float32))
    main = threading.current_thread().name
    background = [c for c in calls if c[0] != main]
    assert len(background) == 4 and all(c[0].startswith("splat-attract") and c[1] is False for c in background)
    assert [c for c in calls if c[0] == main] == [(main, True)]  # the stale step only


def test_fit_with_prefetched_queries_gives_the_same_bytes(monkeypatch):
    """The trainer prefetches each step's query (attraction.PREFETCH); a fit with it gives the bytes of one
    that queries inside the loss, and it prefetched once per step."""
    from splatbridge.nodes.fit import attraction

    mesh = sphere_box_mesh()
    cams = orbit_cameras(4, 32)
    target = raycast_render(mesh, cams)
    g0 = surface_gaussians(mesh, 300, seed=4)
    cfg = FitConfig(iterations=12, mesh_attraction=2.0, densify=False, seed=0)
    calls = []
    prefetch = MeshDistance.prefetch
    monkeypatch.setattr(MeshDistance, "prefetch", lambda self, m: (calls.append(1), prefetch(self, m))[1])
    out = {}
    for on in (False, True):
        monkeypatch.setattr(attraction, "PREFETCH", on)
        g = fit_gaussians(g0, cams, target, mesh, cfg).gaussians
        out[on] = [g.means, g.log_scales, g.quats, g.logit_opacities, g.sh]
    assert len(calls) == 12
    for a, b in zip(out[False], out[True]):
        np.testing.assert_array_equal(a, b)
