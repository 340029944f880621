"""render.buffers: Warp views from the data pointer equal wp.from_torch's, scratch reuse, depth-rank offsets."""

from __future__ import annotations

import numpy as np
import torch
import warp as wp

from splatbridge.nodes.render import buffers as B


def test_pointer_views_match_from_torch():
    cases = [(torch.arange(12, dtype=torch.float32).reshape(4, 3), wp.vec3),
             (torch.arange(10, dtype=torch.float32).reshape(5, 2), wp.vec2),
             (torch.arange(24, dtype=torch.float32).reshape(2, 4, 3), wp.vec3),
             (torch.eye(3).repeat(2, 1, 1), wp.mat33),
             (torch.arange(7, dtype=torch.int32), None),
             (torch.arange(6, dtype=torch.float32), None)]
    for t, dt in cases:
        got, want = B.wp_view(t, dt), (wp.from_torch(t, dtype=dt) if dt else wp.from_torch(t))
        assert got.shape == want.shape and got.dtype == want.dtype and got.ptr == t.data_ptr()
        np.testing.assert_array_equal(got.numpy(), want.numpy())
    t = torch.zeros(4, 3)
    v = B.wp_view(t, wp.vec3)
    v.numpy()[2] = (1.0, 2.0, 3.0)  # shares memory both ways
    assert t[2].tolist() == [1.0, 2.0, 3.0]
    strided = torch.arange(12, dtype=torch.float32).reshape(3, 4)[:, :3]
    np.testing.assert_array_equal(B.wp_view(strided, wp.vec3).numpy(), strided.numpy())  # copied contiguous
    assert B.wp_view(torch.zeros(0, 3), wp.vec3).shape == (0,)


def test_scratch_reuses_one_buffer_per_name_and_size():
    s = B.Scratch()
    a, _ = s.get("x", (8,))
    assert s.get("x", (8,))[0] is a
    b, _ = s.get("x", (9,))
    assert b is not a and b.shape == (9,)
    assert s.get("x", (8,))[0] is not a  # a new size replaced the old one


def test_depth_rank_offsets_against_a_loop():
    rng = np.random.default_rng(0)
    counts = rng.integers(0, 5, 50).astype(np.int32)
    order = rng.permutation(50).astype(np.int32)
    offsets, total = B.depth_rank_offsets(counts, order)
    pos, want = 0, np.zeros(50, np.int32)
    for g in order:
        want[g] = pos
        pos += counts[g]
    assert total == counts.sum() and np.array_equal(offsets, want)


def test_call_scoped_views_are_cached_by_pointer_shape_and_type():
    t = torch.arange(12, dtype=torch.float32).reshape(4, 3)
    a = B.wp_tmp(t, wp.vec3)
    assert B.wp_tmp(t, wp.vec3) is a and a.ptr == t.data_ptr() and a.shape == (4,)
    np.testing.assert_array_equal(a.numpy(), t.numpy())
    assert B.wp_tmp(t) is not a and B.wp_tmp(t).shape == (4, 3)  # another Warp type: another view
    assert B.wp_tmp(t[:2], wp.vec3).shape == (2,)  # same pointer, other shape
    nc = t.t()  # not contiguous: a fresh copy that keeps its memory
    v = B.wp_tmp(nc)
    np.testing.assert_array_equal(v.numpy(), nc.numpy())
