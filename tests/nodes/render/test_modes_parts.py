"""Part-aware compositing: ω scales each part's opacity; ω = 1 is the plain render, ω_p = 0 removes part p;
gradients wrt ω; per-part alpha; the penetration term (winding-number inside test against the part meshes)."""

import numpy as np
import pytest
import torch
import trimesh

from splatbridge import InputError
from splatbridge.artifacts import Cameras, Gaussians, Mesh
from splatbridge.nodes.render import autograd as A
from splatbridge.nodes.render import reference as R
from splatbridge.nodes.render.autograd import rasterize
from splatbridge.nodes.render.nodes import render_gaussians
from splatbridge.nodes.render.parts import part_penetration, penetration_depth, penetration_penalty
from rasterkit import always_split, assert_grad_close  # noqa: F401  (always_split is an autouse fixture)

ARGS = ("means", "log_scales", "quats", "logit_opacities", "sh")
W, H = 48, 40


def _scene(seed=0, n=300):
    return R.random_scene(n, sh_degree=1, seed=seed, scale_range=(-3.5, -2.0), n_parts=3)


def _cam():
    return R.look_at_w2c((0.3, -0.2, -0.4), (0.0, 0.0, 4.0), up=(0, -1, 0)), R.intrinsics_from_fov(W, H, 60.0)


def test_unit_weights_reproduce_the_standard_render_exactly():
    s = _scene()
    w2c, K = _cam()
    args = (*(s[k] for k in ARGS), w2c, K, W, H)
    plain = rasterize(*args, part_id=s["part_id"])
    ones = rasterize(*args, part_id=s["part_id"], part_weights=torch.ones(3), part_alpha=True)
    for k in ("rgb", "alpha", "depth", "median_depth", "normal", "part_id", "radii"):
        assert torch.equal(plain[k], ones[k]), k
    pa = ones["part_alpha"]
    assert pa.shape == (3, H, W) and float(pa.min()) >= 0
    torch.testing.assert_close(pa.sum(0), plain["alpha"], atol=1e-5, rtol=0)   # Σ_p part alpha = alpha
    # independent truth: part p's alpha is the rgb of a render where part p has colour 1 and the rest 0
    for p in range(3):
        sh = torch.where((s["part_id"] == p)[:, None, None], 0.5 / R.SH_C0, -0.5 / R.SH_C0).expand(-1, 1, 3)
        ind = rasterize(*(s[k] for k in ARGS[:4]), sh.contiguous(), w2c, K, W, H)
        torch.testing.assert_close(pa[p], ind["rgb"][..., 0], atol=1e-5, rtol=0)


@pytest.mark.parametrize("p", [0, 2])
def test_zero_weight_removes_the_part_exactly(p):
    s = _scene(1)
    w2c, K = _cam()
    bg = torch.tensor([0.2, 0.5, 0.1])
    w = torch.ones(3)
    w[p] = 0.0
    got = rasterize(*(s[k] for k in ARGS), w2c, K, W, H, part_id=s["part_id"], part_weights=w, background=bg,
                    part_alpha=True)
    keep = s["part_id"] != p
    want = rasterize(*(s[k][keep] for k in ARGS), w2c, K, W, H, part_id=s["part_id"][keep], background=bg)
    for k in ("rgb", "alpha", "depth", "median_depth", "normal", "part_id"):
        torch.testing.assert_close(got[k], want[k], atol=1e-6, rtol=0, msg=k)
    assert float(got["part_alpha"][p].abs().max()) == 0.0


def test_isolating_one_part_in_the_node():
    s = _scene(2, n=150)
    w2c, K = _cam()
    gs = Gaussians(**{k: s[k].numpy() for k in ARGS}, part_id=s["part_id"].numpy(), part_names=["a", "b", "c"],
                   units="m")
    cams = Cameras(w2c.double().numpy()[None], float(K[0]), float(K[1]), float(K[2]), float(K[3]), W, H)
    rs = render_gaussians(gs, cams, part_weights=[0.0, 1.0, 0.0], part_alpha=True)
    keep = s["part_id"] == 1
    ref = rasterize(*(s[k][keep] for k in ARGS), w2c, K, W, H)
    np.testing.assert_allclose(rs.rgb[0], ref["rgb"].numpy(), atol=1e-6)
    assert rs.extras["part_alpha"].shape == (1, 3, H, W)
    assert float(np.abs(rs.extras["part_alpha"][0, [0, 2]]).max()) == 0.0
    with pytest.raises(InputError, match="part_weights has 2 entries"):
        render_gaussians(gs, cams, part_weights=[1.0, 1.0])


def test_weight_gradient_matches_dense_and_finite_differences():
    s = _scene(3, n=120)
    w2c, K = _cam()
    g = torch.Generator().manual_seed(0)
    vr, vd = torch.randn(H, W, 3, generator=g), torch.randn(H, W, generator=g)
    # part 2's weight > 1: opacities above 1, whose cut-off lies beyond the polynomial exp's domain (the
    # compositing runs take the per-lane exp for them, kernels.EXP8_MAX_THR)
    w0 = torch.tensor([0.8, 0.4, 1.6])

    def loss(fn, w, dt, grads=False):
        p = [s[k].to(dt).clone().requires_grad_(grads) for k in ARGS]
        out = fn(*p, w2c.to(dt), K.to(dt), W, H, part_id=s["part_id"], part_weights=w)
        return (out["rgb"] * vr.to(dt)).sum() + (out["depth"] * vd.to(dt)).sum(), p

    wg = w0.clone().requires_grad_(True)
    L, p = loss(rasterize, wg, torch.float32, True)
    L.backward()
    wd = w0.double().clone().requires_grad_(True)
    Ld, pd = loss(R.rasterize_dense, wd, torch.float64, True)
    Ld.backward()
    assert_grad_close(wg.grad.double(), wd.grad, "part_weights")
    for name, a, b in zip(ARGS, p, pd):
        assert_grad_close(a.grad.double(), b.grad, name)
    eps = 1e-6  # float64 central differences of the dense reference (smooth in ω away from the cut-offs)
    fd = []
    for j in range(3):
        d = torch.zeros(3, dtype=torch.float64)
        d[j] = eps
        fd.append((loss(R.rasterize_dense, w0.double() + d, torch.float64)[0]
                   - loss(R.rasterize_dense, w0.double() - d, torch.float64)[0]) / (2 * eps))
    fd = torch.stack(fd).detach()
    assert float((wd.grad - fd).norm() / fd.norm()) < 1e-4


def _two_boxes():
    a = trimesh.creation.box(extents=(2.0, 2.0, 2.0))                       # [-1, 1]^3
    b = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    b.apply_translation((1.5, 0.0, 0.0))                                     # [0.5, 2.5] x [-1, 1]^2
    V = np.vstack([a.vertices, b.vertices])
    F = np.vstack([a.faces, b.faces + len(a.vertices)])
    fp = np.r_[np.zeros(len(a.faces), np.int32), np.ones(len(b.faces), np.int32)]
    return Mesh(V, F, face_part=fp, part_names=["a", "b"], units="m")


def _box_depth(x, lo, hi):
    """Distance from x inside the box [lo, hi] to its surface (0 outside)."""
    inside = np.all((x > lo) & (x < hi), axis=1)
    return np.where(inside, np.minimum(x - lo, hi - x).min(1), 0.0)


def test_penetration_is_positive_only_inside_another_part():
    mesh = _two_boxes()
    rng = np.random.default_rng(0)
    x = rng.uniform([-1.5, -1.4, -1.4], [3.0, 1.4, 1.4], size=(600, 3))
    pid = rng.integers(0, 2, size=600)
    depth = penetration_depth(x, pid, mesh)
    in_a = _box_depth(x, np.array([-1.0, -1, -1]), np.array([1.0, 1, 1]))
    in_b = _box_depth(x, np.array([0.5, -1, -1]), np.array([2.5, 1, 1]))
    want = np.where(pid == 0, in_b, in_a)                 # only the other part's solid counts
    assert (want > 0).sum() > 50 and (want == 0).sum() > 50
    np.testing.assert_array_equal(depth > 1e-6, want > 1e-6)
    np.testing.assert_allclose(depth, want, atol=1e-5)
    # the differentiable penalty has the same values and pushes the point out along the shortest way
    xt = torch.tensor(x, requires_grad=True)
    pen = penetration_penalty(xt, pid, mesh)
    np.testing.assert_allclose(pen.detach().numpy(), want, atol=1e-5)
    pen.sum().backward()
    k = int(np.argmax(want))
    assert np.isclose(np.linalg.norm(xt.grad[k].numpy()), 1.0)


def test_part_penetration_node_lowers_only_penetrating_opacities():
    mesh = _two_boxes()
    means = np.array([[0.0, 0, 0], [0.8, 0, 0], [0.8, 0, 0], [2.0, 0, 0], [-2.0, 0, 0]], np.float32)
    pid = np.array([0, 0, 1, 1, 1], np.int32)            # #1: a inside b; #2: b inside a; #3 own part; #4 outside
    gs = Gaussians(means=means, log_scales=np.full((5, 3), -3.0, np.float32), quats=np.tile([1.0, 0, 0, 0], (5, 1)).astype(np.float32),
                   logit_opacities=np.full(5, 2.0, np.float32), sh=np.zeros((5, 1, 3), np.float32), part_id=pid,
                   part_names=["a", "b"], units="m")
    out = part_penetration(gs, mesh, falloff=0.1)
    o0 = 1 / (1 + np.exp(-2.0))
    o = 1 / (1 + np.exp(-out.logit_opacities.astype(np.float64)))
    np.testing.assert_allclose(o[[1, 2]], o0 * np.exp(-np.array([0.3, 0.2]) / 0.1), rtol=1e-4)  # depths 0.3, 0.2
    np.testing.assert_array_equal(out.logit_opacities[[0, 3, 4]], gs.logit_opacities[[0, 3, 4]])
