"""Torch tensors shared with Warp's CPU device: zero-filled allocation, Warp views, and reused scratch.

Both rasterisers (``render.autograd``, ``gsplat.autograd``) allocate through here. ``zeros`` takes numpy's
calloc (single-threaded, lazy): ``torch.zeros`` runs an OpenMP region that stalls for milliseconds on an
oversubscribed machine. ``Scratch`` keeps buffers whose contents never leave a call (per-pixel running
state of the backward, depth keys of the sort) across calls of the same size, so a fit step does not
allocate and fault them in again each time.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np
import torch
import warp as wp

_NP = {torch.float32: np.float32, torch.int32: np.int32, torch.int64: np.int64}
_WP_DT = {(torch.float32, 2): wp.vec2, (torch.float32, 3): wp.vec3, (torch.float32, 4): wp.vec4}


def zeros(*shape, dtype=torch.float32) -> torch.Tensor:
    """Zero tensor from numpy's calloc (see the module docstring)."""
    if 0 in shape:  # numpy gives empty arrays strides Warp rejects
        return torch.zeros(shape, dtype=dtype)
    return torch.from_numpy(np.zeros(shape, dtype=_NP[dtype]))


_SCALAR = {torch.float32: wp.float32, torch.int32: wp.int32, torch.int64: wp.int64, torch.float64: wp.float64}


def wp_view(t: torch.Tensor, dtype=None):
    """Warp array sharing ``t``'s memory (made contiguous first), with Warp element type ``dtype``.

    CPU tensors take a direct constructor from the data pointer (~3× cheaper than ``wp.from_torch``, which
    a fit step called ~80 times); anything else, or a dtype that does not fit, goes through ``from_torch``
    (and its checks)."""
    t = t.contiguous()
    scalar = _SCALAR.get(t.dtype)
    if t.device.type == "cpu" and scalar is not None and t.dim() > 0 and t.numel() > 0:
        if dtype is None:
            dtype, shape = scalar, tuple(t.shape)
        elif wp.types.type_is_matrix(dtype):
            shape = tuple(t.shape[:-2]) if tuple(t.shape[-2:]) == tuple(dtype._shape_) else None
        elif wp.types.type_is_vector(dtype):
            shape = tuple(t.shape[:-1]) if t.shape[-1] == dtype._length_ else None
        else:
            shape = tuple(t.shape)
        if shape and getattr(dtype, "_wp_scalar_type_", dtype) == scalar:
            a = wp.array(ptr=t.data_ptr(), dtype=dtype, shape=shape, device="cpu", copy=False)
            a._tensor = t  # keeps the memory alive, as from_torch does
            return a
    return wp.from_torch(t, dtype=dtype) if dtype is not None else wp.from_torch(t)


_TMP_VIEWS: "OrderedDict[tuple, wp.array]" = OrderedDict()
_TMP_MAX = 512


def wp_tmp(t: torch.Tensor, dtype=None):
    """``wp_view`` for a view used only while the caller holds ``t`` (inside one rasteriser call): cached by
    (data pointer, shape, dtype), so the same buffer from one call to the next (a fit's parameters, gradients,
    pooled scratch) is wrapped once (~30 µs a wrap under load, ~70 wraps a step). The cached array does not
    keep ``t`` alive; the key pins address, size and type, so a hit is the same memory view whatever tensor
    now owns it."""
    if t.device.type != "cpu" or not t.is_contiguous() or t.numel() == 0:
        return wp_view(t, dtype)
    key = (t.data_ptr(), tuple(t.shape), t.dtype, dtype)
    a = _TMP_VIEWS.get(key)
    if a is None:
        a = wp_view(t, dtype)
        a._tensor = None  # not kept alive by the cache (see above)
        _TMP_VIEWS[key] = a
        if len(_TMP_VIEWS) > _TMP_MAX:
            _TMP_VIEWS.popitem(last=False)
    return a


def wp_views(tensors):
    """Warp views of float/int tensors, vec2/vec3/vec4 by their last dimension when 2-D."""
    return [wp_view(t, _WP_DT.get((t.dtype, t.shape[-1] if t.dim() > 1 else 1))) for t in tensors]


class Scratch:
    """Per-thread reusable buffers keyed by (name, shape, dtype): ``get`` returns the same tensor (and its
    Warp view) for the same key, uninitialised. Only for values a call overwrites before reading and never
    returns: two calls on one thread must not use one buffer at the same time."""

    MAX_BYTES = 256 * 2**20  # kept per thread; larger requests are allocated fresh

    def __init__(self):
        self._local = threading.local()

    def get(self, name: str, shape: tuple, dtype=torch.float32, wp_dtype=None):
        store = getattr(self._local, "store", None)
        if store is None:
            store = self._local.store = {}
        key = (name, tuple(shape), dtype, wp_dtype)
        hit = store.get(key)
        if hit is None:
            t = torch.empty(shape, dtype=dtype)
            hit = (t, wp_view(t, wp_dtype))
            if t.numel() * t.element_size() <= self.MAX_BYTES:
                for k in [k for k in store if k[0] == name]:  # one size per name: a new size replaces it
                    del store[k]
                store[key] = hit
        return hit


scratch = Scratch()


def depth_rank_offsets(counts: np.ndarray, order: np.ndarray) -> tuple[np.ndarray, int]:
    """Where each Gaussian's tile entries start when the chunks are laid out in depth order: ``counts`` (n,)
    entries per Gaussian, ``order`` (n,) Gaussian ids by depth. Returns (offsets (n,) int32, total); numpy, so
    single-threaded (no OpenMP stalls). The caller checks ``total`` against its int32 buffers."""
    by_rank = counts[order].astype(np.int64)
    ends_rank = np.cumsum(by_rank)
    total = int(ends_rank[-1]) if len(ends_rank) else 0
    offsets = np.empty(len(order), dtype=np.int32)
    if total < 2**31 - 1:
        offsets[order] = ends_rank - by_rank  # chunk of Gaussian g starts at its depth rank
    return offsets, total

