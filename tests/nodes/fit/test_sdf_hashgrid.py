"""fit.sdf's hash-grid kernels (Warp) against the pure-torch reference and central finite differences."""

import numpy as np
import pytest
import torch

from splatbridge.nodes._native import warp as _warp

_warp()

from splatbridge.nodes.fit.sdf_hashgrid import HashGrid  # noqa: E402

# float32 trilinear sums of O(1) features: forward agrees to a few ulps
FWD_TOL = 1e-5
# d enc / d x scales with the level's resolution (up to 64 here); float32 relative error ~1e-6
DX_RTOL = 1e-4


def _grid(levels=4, log2_table=10, finest=64, seed=0):
    g = HashGrid(levels, 2, log2_table, 4, finest, generator=torch.Generator().manual_seed(seed))
    with torch.no_grad():
        g.table.normal_(generator=torch.Generator().manual_seed(seed + 1))
    return g


def _interior_points(grid, n, seed):
    """Points away from every level's cell faces (trilinear is C^0 across them; FD would straddle)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.02, 0.98, (4 * n, 3))
    ok = np.ones(len(x), bool)
    for r in grid.resolutions:
        f = x * r - np.floor(x * r)
        ok &= np.all((f > 0.05) & (f < 0.95), 1)
    assert ok.sum() >= n
    return torch.tensor(x[ok][:n], dtype=torch.float32)


def test_levels_dense_and_hashed():
    g = _grid()
    assert any(g.dense) and not all(g.dense)  # both index paths are exercised


def test_forward_matches_reference():
    g = _grid()
    x = torch.rand(3000, 3, generator=torch.Generator().manual_seed(2))
    enc, denc = g.encode(x)
    ref = g.reference(x)
    assert torch.allclose(enc, ref, atol=FWD_TOL)
    xr = x.clone().requires_grad_(True)
    ref = g.reference(xr)
    dref = torch.stack([torch.autograd.grad(ref[:, d].sum(), xr, retain_graph=True)[0]
                        for d in range(ref.shape[1])], 1)
    scale = dref.abs().max()
    assert (denc - dref).abs().max() <= DX_RTOL * scale
    enc2, none = g.encode(x, with_grad=False)
    assert none is None and torch.equal(enc2, enc)


def test_denc_matches_finite_differences_in_x():
    g = _grid()
    x = _interior_points(g, 200, 3).double()
    h = 1e-4
    table = g.table.detach().double()
    gd = _grid()
    gd.table = torch.nn.Parameter(table)
    _, denc = g.encode(x.float())
    for a in range(3):
        e = torch.zeros(3, dtype=torch.float64)
        e[a] = h
        fd = (gd.reference(x + e) - gd.reference(x - e)) / (2 * h)
        assert torch.allclose(denc[..., a].double(), fd, rtol=1e-3, atol=1e-3 * fd.abs().max().item())


@pytest.mark.parametrize("with_grad", [False, True])
def test_table_gradients_match_finite_differences(with_grad):
    """The hand-written backward against central differences of a scalar loss of enc (and d enc / d x)."""
    g = _grid(levels=3, log2_table=8, finest=16, seed=4)
    x = _interior_points(g, 40, 5)
    gen = torch.Generator().manual_seed(6)
    w_e = torch.randn(40, g.out_dim, generator=gen, dtype=torch.float64)
    w_d = torch.randn(40, g.out_dim, 3, generator=gen, dtype=torch.float64)

    def loss_of(table64):
        gd = _grid(levels=3, log2_table=8, finest=16, seed=4)
        gd.table = torch.nn.Parameter(table64)
        xr = x.double().requires_grad_(True)
        enc = gd.reference(xr)
        out = (w_e * enc).sum()
        if with_grad:
            denc = torch.stack([torch.autograd.grad(enc[:, d].sum(), xr, create_graph=True)[0]
                                for d in range(enc.shape[1])], 1)
            out = out + (w_d * denc).sum()
        return out

    enc, denc = g.encode(x, with_grad=with_grad)
    loss = (w_e.float() * enc).sum() + ((w_d.float() * denc).sum() if with_grad else 0)
    loss.backward()
    v_table = g.table.grad.double()
    t0 = g.table.detach().double()
    rng = np.random.default_rng(7)
    rows = torch.unique(v_table.abs().sum(1).nonzero()[:, 0])
    pick = rows[torch.from_numpy(rng.choice(len(rows), size=min(40, len(rows)), replace=False))]
    h = 1e-6
    fd = []
    for r in pick.tolist():
        for c in range(2):
            tp, tm = t0.clone(), t0.clone()
            tp[r, c] += h
            tm[r, c] -= h
            fd.append((loss_of(tp) - loss_of(tm)).item() / (2 * h))
    fd = torch.tensor(fd, dtype=torch.float64)
    an = v_table[pick].reshape(-1)
    rel_l2 = (an - fd).norm() / fd.norm()
    cos = torch.dot(an, fd) / (an.norm() * fd.norm())
    assert rel_l2 < 1e-4 and cos > 1 - 1e-6
    assert torch.allclose(an, fd, rtol=1e-3, atol=1e-4 * fd.abs().max().item())
    # rows no point touches get exactly zero
    untouched = torch.ones(len(v_table), dtype=torch.bool)
    untouched[rows] = False
    assert torch.count_nonzero(v_table[untouched]) == 0


def test_backward_is_deterministic_across_thread_splits():
    from splatbridge.nodes.fit import sdf_hashgrid as hashgrid

    hashgrid.set_threads(2)
    g = _grid()
    x = torch.rand(10000, 3, generator=torch.Generator().manual_seed(8))
    grads = []
    for _ in range(2):
        g.table.grad = None
        enc, denc = g.encode(x)
        (enc.sum() + denc.square().sum()).backward()
        grads.append(g.table.grad.clone())
    assert torch.equal(grads[0], grads[1])
    assert hashgrid._slices(10000) == [(0, 5000), (5000, 10000)]
