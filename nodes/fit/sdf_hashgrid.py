"""Multiresolution hash-grid encoding (Instant-NGP / NeuS2) in pure torch: trilinear lookups of per-level
feature tables, differentiable twice (the Eikonal loss needs d/dx of the SDF, and its gradient).

Points are in the unit cube [0, 1]³. Level l has resolution ``N_l = floor(base * b**l)`` with
``b = exp(ln(finest / base) / (L - 1))``; a level whose (N_l + 1)³ corners fit the table is indexed
densely, otherwise by the Instant-NGP spatial hash ``(x * 1) ^ (y * 2654435761) ^ (z * 805459861) mod T``.
``HashGrid.encode`` runs the Warp kernels (``sdf_kernels.py``): features and d features / d x in one pass, a
hand-written backward into the tables (``_Encode``); ``HashGrid.reference`` is the same encoding in pure
torch (autograd through indexing), the reference the kernels are tested against.
"""

from __future__ import annotations

import math

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

_PRIMES = (1, 2654435761, 805459861)
INIT_SCALE = 1e-4  # Instant-NGP: table entries ~ U(-1e-4, 1e-4)


class HashGrid(torch.nn.Module):
    """Hash-grid encoder: (P, 3) points in [0, 1]³ -> (P, L * F) features.

    n_levels L, n_features F per level, log2_table T (entries per level), base / finest resolution.
    """

    def __init__(self, n_levels: int = 16, n_features: int = 2, log2_table: int = 17, base_resolution: int = 16,
                 finest_resolution: int = 1024, *, generator: torch.Generator | None = None,
                 dtype=torch.float32):
        super().__init__()
        self.n_levels, self.n_features = n_levels, n_features
        growth = math.exp(math.log(finest_resolution / base_resolution) / max(n_levels - 1, 1))
        T = 2 ** log2_table
        res, sizes, dense = [], [], []
        for lvl in range(n_levels):
            n = int(math.floor(base_resolution * growth ** lvl))
            res.append(n)
            size = min((n + 1) ** 3, T)
            dense.append((n + 1) ** 3 <= T)
            sizes.append(size)
        self.resolutions, self.dense = res, dense
        offsets = [0]
        for s in sizes:
            offsets.append(offsets[-1] + s)
        self.register_buffer("_res", torch.tensor(res, dtype=torch.int64), persistent=False)
        self.register_buffer("_size", torch.tensor(sizes, dtype=torch.int64), persistent=False)
        self.register_buffer("_offset", torch.tensor(offsets[:-1], dtype=torch.int64), persistent=False)
        self.register_buffer("_dense", torch.tensor(dense), persistent=False)
        table = (torch.rand(offsets[-1], n_features, generator=generator, dtype=dtype) * 2 - 1) * INIT_SCALE
        self.table = torch.nn.Parameter(table)

    @property
    def out_dim(self) -> int:
        return self.n_levels * self.n_features

    def corner_indices(self, corners: torch.Tensor) -> torch.Tensor:
        """(P, L, 8, 3) int64 integer corners -> (P, L, 8) rows of ``table``."""
        res1 = (self._res + 1).view(1, -1, 1)
        dense_idx = corners[..., 0] + res1 * (corners[..., 1] + res1 * corners[..., 2])
        h = (corners[..., 0] * _PRIMES[0] ^ corners[..., 1] * _PRIMES[1] ^ corners[..., 2] * _PRIMES[2]) & 0xFFFFFFFF
        idx = torch.where(self._dense.view(1, -1, 1), dense_idx, h)
        idx = torch.remainder(idx, self._size.view(1, -1, 1))
        return idx + self._offset.view(1, -1, 1)

    def encode(self, x: torch.Tensor, with_grad: bool = True):
        """(P, 3) float32 points in [0, 1]³ -> enc (P, L*F) and, with_grad, denc (P, L*F, 3) = d enc / d x.

        Differentiable with respect to ``table`` only (the points are constants of the loss).
        """
        if self.n_features != 2 or self.table.dtype != torch.float32:
            raise ValueError("HashGrid.encode: the Warp kernels take float32 tables with 2 features per level")
        return _Encode.apply(self.table, x.detach().float().contiguous(), self, bool(with_grad))

    def reference(self, x: torch.Tensor) -> torch.Tensor:
        """Pure-torch encoding (P, L*F), differentiable in the table and in x (the kernels' reference)."""
        return self.forward(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        P = x.shape[0]
        L, Fd = self.n_levels, self.n_features
        pos = x.unsqueeze(1) * self._res.view(1, -1, 1).to(x.dtype)  # (P, L, 3)
        base = torch.floor(pos.detach())
        frac = pos - base  # differentiable in x
        base = base.to(torch.int64).clamp_(min=0)
        base = torch.minimum(base, (self._res - 1).clamp(min=0).view(1, -1, 1))
        offs = torch.tensor([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], dtype=torch.int64,
                            device=x.device)  # (8, 3)
        corners = base.unsqueeze(2) + offs.view(1, 1, 8, 3)  # (P, L, 8, 3)
        idx = self.corner_indices(corners)  # (P, L, 8)
        # trilinear weights: prod over axes of frac or 1 - frac
        o = offs.view(1, 1, 8, 3).to(x.dtype)
        f = frac.unsqueeze(2)
        w = (o * f + (1 - o) * (1 - f)).prod(-1)  # (P, L, 8)
        feats = self.table[idx.reshape(-1)].view(P, L, 8, Fd)
        return (w.unsqueeze(-1) * feats).sum(2).reshape(P, L * Fd)


_THREADS = 2
_MIN_PARALLEL = 4096  # below this many points one launch is cheaper than a second thread
_pool_ = None


def set_threads(n: int) -> None:
    """Threads for the kernels (results do not depend on it: each thread owns a fixed slice of points and
    the slices' table cotangents are summed in a fixed order)."""
    global _THREADS, _pool_
    _THREADS = max(1, int(n))
    _pool_ = None


def _pool():
    global _pool_
    if _pool_ is None:
        _pool_ = ThreadPoolExecutor(_THREADS, thread_name_prefix="sb-hashgrid")
    return _pool_


def _slices(P: int) -> list[tuple[int, int]]:
    n = _THREADS if P >= _MIN_PARALLEL else 1
    cuts = np.linspace(0, P, n + 1).astype(int)
    return [(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def _run(fns):
    if len(fns) == 1:
        return [fns[0]()]
    return [f.result() for f in [_pool().submit(fn) for fn in fns]]


def _meta(grid: HashGrid):
    import warp as wp

    key = "_wp_meta"
    m = grid.__dict__.get(key)
    if m is None:
        m = tuple(wp.array(np.asarray(a, np.int32), dtype=int, device="cpu") for a in
                  (grid.resolutions, grid._size.numpy(), grid._offset.numpy(), np.asarray(grid.dense, np.int32)))
        grid.__dict__[key] = m
    return m


class _Encode(torch.autograd.Function):
    @staticmethod
    def forward(ctx, table, x, grid, with_grad):
        import warp as wp

        from . import sdf_kernels as K

        P, L = x.shape[0], grid.n_levels
        enc = torch.from_numpy(np.zeros((P, L, 2), np.float32))
        denc = torch.from_numpy(np.zeros((P, L, 3, 2) if with_grad else (1, 1, 3, 2), np.float32))
        w_x, w_t = wp.from_torch(x), wp.from_torch(table.detach().contiguous(), dtype=wp.vec2)
        w_e, w_d = wp.from_torch(enc, dtype=wp.vec2), wp.from_torch(denc, dtype=wp.vec2)
        meta = _meta(grid)
        _run([lambda a=a, b=b: wp.launch(K.encode, (b - a, L), [w_x, w_t, *meta, a, int(with_grad)], [w_e, w_d],
                                         device="cpu") for a, b in _slices(P)])
        ctx.save_for_backward(x)
        ctx.grid, ctx.with_grad, ctx.rows = grid, with_grad, table.shape[0]
        enc = enc.reshape(P, L * 2)
        if not with_grad:
            return enc, None
        return enc, denc.permute(0, 1, 3, 2).reshape(P, L * 2, 3)

    @staticmethod
    def backward(ctx, v_enc, v_denc):
        import warp as wp

        from . import sdf_kernels as K

        (x,) = ctx.saved_tensors
        grid, L = ctx.grid, ctx.grid.n_levels
        P = x.shape[0]
        if v_enc is None:
            v_enc = torch.zeros(P, L * 2)
        v_enc = v_enc.float().reshape(P, L, 2).contiguous()
        with_grad = int(ctx.with_grad and v_denc is not None)
        if with_grad:
            v_denc = v_denc.float().reshape(P, L, 2, 3).permute(0, 1, 3, 2).contiguous()
        else:
            v_denc = torch.zeros(1, 1, 3, 2)
        w_x, w_ve, w_vd = wp.from_torch(x), wp.from_torch(v_enc, dtype=wp.vec2), wp.from_torch(v_denc, dtype=wp.vec2)
        meta = _meta(grid)
        parts = []
        fns = []
        for a, b in _slices(P):
            adj = torch.from_numpy(np.zeros((ctx.rows, 2), np.float32))
            parts.append(adj)
            fns.append(lambda a=a, b=b, adj=adj: wp.launch(K.encode_backward, b - a, [w_x, *meta, a, with_grad, w_ve, w_vd],
                                                           [wp.from_torch(adj, dtype=wp.vec2)], device="cpu"))
        _run(fns)
        v_table = parts[0]
        for p in parts[1:]:
            v_table = v_table + p
        return v_table, None, None, None
