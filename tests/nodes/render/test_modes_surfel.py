"""2DGS surfel mode: Warp forward/backward vs the dense torch surfel reference, a flat plate's exact depth."""

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from splatbridge import InputError
from splatbridge.artifacts import Cameras, Gaussians
from splatbridge.nodes.render import autograd as A
from splatbridge.nodes.render import reference as R
from splatbridge.nodes.render.autograd import rasterize
from splatbridge.nodes.render.nodes import render_gaussians
from rasterkit import always_split, assert_directional_fd, assert_grad_close, fd_scene  # noqa: F401  (autouse fixture)

ARGS = ("means", "log_scales", "quats", "logit_opacities", "sh")
W, H = 48, 40
FWD_TOL = 1e-4
# the surfel cut-offs (ρ = 9, α = 1/255, T = 1e-4, the ρ3/ρ2 switch of the depth) are discontinuous: a pair
# right at one may flip between two float32 implementations; allow this fraction of pixels, nowhere else
FLIP_BUDGET = 0.003


def _scene(seed, n=200, deg=1):
    return R.random_scene(n, sh_degree=deg, seed=seed, scale_range=(-3.5, -2.0))


def _views():
    K = R.intrinsics_from_fov(W, H, 60.0)
    return [(torch.eye(4), K), (R.look_at_w2c((0.5, -0.4, -0.5), (0.0, 0.0, 4.0), up=(0, -1, 0)), K)]


@pytest.mark.parametrize("view", [0, 1])
def test_surfel_forward_matches_dense(view):
    s = _scene(view)
    w2c, K = _views()[view]
    bg = torch.tensor([0.1, 0.2, 0.3])
    got = rasterize(*(s[k] for k in ARGS), w2c, K, W, H, mode="surfel", background=bg, part_id=s["part_id"])
    want = R.rasterize_dense(*(s[k].double() for k in ARGS), w2c.double(), K.double(), W, H, mode="surfel",
                             background=bg.double(), part_id=s["part_id"])
    assert torch.equal(got["radii"], want["radii"])
    assert float(want["alpha"].max()) > 0.9 and float(want["distortion"].max()) > 0.01  # a non-trivial scene
    for k in ("rgb", "alpha", "depth", "normal", "distortion", "median_depth", "depth_normal"):
        err = (got[k].double() - want[k]).abs().reshape(H, W, -1).amax(-1)
        scale = max(1.0, float(want[k].abs().max())) if k in ("depth", "median_depth", "distortion") else 1.0
        bad = err > FWD_TOL * scale
        assert bad.float().mean() <= FLIP_BUDGET, f"{k}: {int(bad.sum())} pixels off, max {float(err.max()):.2e}"
    assert (got["part_id"] == want["part_id"]).float().mean() > 0.99


def test_surfel_gradients_match_dense():
    s = _scene(3)
    w2c, K = _views()[1]
    g = torch.Generator().manual_seed(1)
    v = {"rgb": torch.randn(H, W, 3, generator=g), "alpha": torch.randn(H, W, generator=g),
         "depth": torch.randn(H, W, generator=g), "normal": torch.randn(H, W, 3, generator=g),
         "distortion": torch.randn(H, W, generator=g), "depth_normal": torch.randn(H, W, generator=g)}

    def grads(fn, dt):
        p = [s[k].to(dt).clone().requires_grad_(True) for k in ARGS]
        out = fn(*p, w2c.to(dt), K.to(dt), W, H, mode="surfel", background=torch.tensor([0.3, 0.3, 0.3], dtype=dt))
        sum((out[k] * v[k].to(dt)).sum() for k in v).backward()
        return [t.grad.double() for t in p]

    got, want = grads(rasterize, torch.float32), grads(R.rasterize_dense, torch.float64)
    for name, a, b in zip(ARGS, got, want):
        if name == "log_scales":
            assert float(a[:, 2].abs().max()) == 0.0  # the disk has no third scale
            a, b = a[:, :2], b[:, :2]
        assert_grad_close(a, b, name)


def test_dense_surfel_gradient_matches_finite_differences():
    """The oracle itself: autograd of the dense surfel reference vs float64 central differences."""
    s = R.random_scene(6, sh_degree=0, seed=5, scale_range=(-2.5, -1.8), dtype=torch.float64)
    w2c, K = _views()[1]
    w2c, K = w2c.double(), K.double()
    Ws, Hs = 16, 12
    K = K * torch.tensor([Ws / W, Hs / H, Ws / W, Hs / H], dtype=torch.float64)
    g = torch.Generator().manual_seed(2)
    vr, vd = torch.randn(Hs, Ws, 3, generator=g, dtype=torch.float64), torch.randn(Hs, Ws, generator=g, dtype=torch.float64)

    def loss(means):
        o = R.rasterize_dense(means, *(s[k] for k in ARGS[1:]), w2c, K, Ws, Hs, mode="surfel")
        return (o["rgb"] * vr).sum() + (o["depth"] * vd).sum() + o["distortion"].sum()

    m = s["means"].clone().requires_grad_(True)
    loss(m).backward()
    eps = 1e-6
    fd = torch.zeros_like(m)
    for i in range(m.shape[0]):
        for j in range(3):
            d = torch.zeros_like(m)
            d[i, j] = eps
            fd[i, j] = (loss(s["means"] + d) - loss(s["means"] - d)) / (2 * eps)
    assert float((m.grad - fd).norm() / fd.norm()) < 1e-4


def test_warp_surfel_gradients_match_central_differences_float32():
    # wide disks (σ ≈ 20-30 px) and moderate opacities: no cut-off inside the 24×20 image for a float32 step
    s, w2c, K, w, h, g = fd_scene(6, scale_range=(0.9, 1.2))
    cot = {k: torch.randn(h, w, *d, generator=g) for k, d in (("rgb", (3,)), ("alpha", ()), ("depth", ()),
                                                            ("normal", (3,)), ("distortion", ()))}

    def loss(params):
        o = rasterize(*params, w2c, K, w, h, mode="surfel", background=torch.tensor([0.2, 0.3, 0.1]))
        return sum((o[k].double() * c.double()).sum() for k, c in cot.items())

    params = [s[k].clone().requires_grad_(True) for k in ARGS]
    loss(params).backward()
    assert_directional_fd(loss, params, ARGS, g)


def test_surfel_early_stop_empty_and_culled_inputs():
    w = h = 32
    n = 40
    K = R.intrinsics_from_fov(w, h)
    zs = torch.linspace(2, 5, n)
    means = torch.stack([torch.zeros(n), torch.zeros(n), zs], -1)
    args = (means, torch.log(25.0 * zs / K[0])[:, None].repeat(1, 3), torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1),
            torch.full((n,), math.log(0.95 / 0.05)), torch.randn(n, 1, 3, generator=torch.Generator().manual_seed(0)))
    ref = R.rasterize_dense(*args, torch.eye(4), K, w, h, mode="surfel")
    out = rasterize(*args, torch.eye(4), K, w, h, mode="surfel")
    assert float(ref["alpha"].max()) > 1 - 2e-4  # the T floor is reached
    for k in ("rgb", "alpha", "depth", "median_depth", "distortion"):
        torch.testing.assert_close(out[k], ref[k], atol=1e-4, rtol=1e-4)
    bg = torch.tensor([0.1, 0.2, 0.3])
    z = torch.zeros
    empty = rasterize(z(0, 3), z(0, 3), z(0, 4), z(0), z(0, 1, 3), torch.eye(4), K, w, h, background=bg, mode="surfel")
    assert torch.allclose(empty["rgb"], bg.expand(h, w, 3)) and float(empty["alpha"].abs().max()) == 0
    params = [t.clone().requires_grad_(True) for t in args]
    params[0].data[:, 2] = -3.0  # behind the camera: culled, zero gradients
    o = rasterize(*params, torch.eye(4), K, w, h, background=bg, mode="surfel")
    assert (o["radii"] == 0).all() and torch.allclose(o["rgb"], bg.expand(h, w, 3))
    (o["rgb"].sum() + o["distortion"].sum()).backward()
    assert all(float(p.grad.abs().max()) == 0 for p in params)
    # an edge-on disk through the camera plane is culled, not rendered as a hyperbola
    edge = [t.clone() for t in args[:5]]
    edge[0][:, 2] = 0.05
    edge[2] = torch.tensor([[math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0]]).repeat(n, 1)
    assert (rasterize(*edge, torch.eye(4), K, w, h, mode="surfel")["radii"] == 0).all()


def test_mode_input_errors():
    s = _scene(0, n=10)
    w2c, K = _views()[0]
    args = (*(s[k] for k in ARGS), w2c, K, W, H)
    with pytest.raises(InputError, match="'mode' must be one of"):
        rasterize(*args, mode="2dgs")
    with pytest.raises(InputError, match="need 'part_id'"):
        rasterize(*args, part_weights=torch.ones(3))
    with pytest.raises(InputError, match="part_weights' has 2 entries"):
        rasterize(*args, part_id=s["part_id"], part_weights=torch.ones(2))
    with pytest.raises(InputError, match="must be given together"):
        rasterize(*args, mesh_depth=torch.ones(H, W))
    with pytest.raises(InputError, match=r"'mesh_rgb' must have shape \(40, 48, 3\)"):
        rasterize(*args, mesh_depth=torch.ones(H, W), mesh_rgb=torch.ones(W, H, 3))


def _plate(normal, centre, n_side=15, spacing=0.08, sigma=0.06):
    """Surfels on a grid in the plane through ``centre`` with unit ``normal`` (world = camera frame)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    t1 = np.cross(n, [0.0, 1.0, 0.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    k = (np.arange(n_side) - (n_side - 1) / 2) * spacing
    uu, vv = np.meshgrid(k, k)
    pts = np.asarray(centre) + uu.reshape(-1, 1) * t1 + vv.reshape(-1, 1) * t2
    xyzw = Rotation.from_matrix(np.stack([t1, t2, n], 1)).as_quat()
    N = len(pts)
    return {"means": torch.tensor(pts, dtype=torch.float32),
            "log_scales": torch.tensor(np.log([[sigma, sigma, 1e-4]] * N), dtype=torch.float32),
            "quats": torch.tensor(np.tile(np.r_[xyzw[3], xyzw[:3]], (N, 1)), dtype=torch.float32),
            "logit_opacities": torch.full((N,), 5.0), "sh": torch.rand(N, 1, 3, generator=torch.Generator().manual_seed(0))}, n


@pytest.mark.parametrize("normal", [(0.0, 0.0, -1.0), (0.35, -0.25, -0.9)])
def test_flat_plate_depth_is_the_ray_depth_and_normal_the_plate_normal(normal):
    centre = np.array([0.05, -0.03, 2.5])
    p, n = _plate(normal, centre)
    Wp = Hp = 64
    K = R.intrinsics_from_fov(Wp, Hp, 40.0)
    out = rasterize(*(p[k] for k in ARGS), torch.eye(4), K, Wp, Hp, mode="surfel")
    fx, fy, cx, cy = K.double().tolist()
    ys, xs = np.meshgrid(np.arange(Hp) + 0.5, np.arange(Wp) + 0.5, indexing="ij")
    d = np.stack([(xs - cx) / fx, (ys - cy) / fy, np.ones_like(xs)], -1)
    ray_z = (n @ centre) / (d @ n)                     # camera z of the ray-plane intersection
    inside = out["alpha"].numpy() > 0.99
    assert inside.mean() > 0.3
    rel = np.abs(out["depth"].numpy() - ray_z) / ray_z
    assert rel[inside].max() < 1e-4, rel[inside].max()
    nrm = out["normal"].numpy() / np.maximum(out["alpha"].numpy(), 1e-6)[..., None]
    facing = n if n[2] < 0 else -n                     # facing the camera at the origin
    assert np.abs(nrm[inside] - facing).max() < 1e-4
    nfd = out["normal_from_depth"].numpy()
    inner = inside & (np.linalg.norm(nfd, axis=-1) > 0)
    assert np.abs(nfd[inner] - facing).max() < 1e-2
    # 1 − normal·n_depth with the alpha-weighted (unnormalised) normal, as in 2DGS: = 1 − alpha on a plane
    dn = out["depth_normal"].numpy() - (1 - out["alpha"].numpy())
    assert np.abs(dn[inner]).max() < 1e-2 and np.median(np.abs(dn[inner])) < 1e-4
    # one plane: every blended pair has the same depth, so the distortion vanishes
    assert float(out["distortion"].numpy()[inside].max()) < 1e-6 * float(ray_z.max()) ** 2


def test_render_gaussians_surfel_node():
    p, n = _plate((0.0, 0.0, -1.0), np.array([0.0, 0.0, 2.5]), n_side=9)
    gs = Gaussians(**{k: v.numpy() for k, v in p.items()}, units="m")
    K = R.intrinsics_from_fov(32, 32, 40.0)
    cams = Cameras(np.eye(4)[None], float(K[0]), float(K[1]), float(K[2]), float(K[3]), 32, 32)
    rs = render_gaussians(gs, cams, mode="surfel")
    assert rs.extras["distortion"].shape == (1, 32, 32) and rs.extras["depth_normal"].shape == (1, 32, 32)
    inside = rs.alpha[0] > 0.99
    assert inside.mean() > 0.05
    np.testing.assert_allclose(rs.depth[0][inside], 2.5, rtol=1e-5)
    nz = rs.normal[0][inside][:, 2] / rs.alpha[0][inside]     # the normal output is alpha-weighted
    np.testing.assert_allclose(nz, -1.0, rtol=1e-5)
