"""The NeuS model: an SDF network (hash grid + small MLP, plus an analytic sphere prior), a colour network,
and the unbiased volume rendering of packed ray samples (logistic density of the SDF, NeuS eq. 13).

Coordinates: ``u`` is the normalised frame, the scene cube mapped to [-1, 1]³ (``u = (x - centre) / half``);
SDF values are in u units (world = u * half). Samples are packed: one row per kept sample, sorted by ray,
``ray_id`` naming the ray; ``delta`` is the step length.
"""

from __future__ import annotations

import torch

from .sdf_hashgrid import HashGrid

GEO_FEATURES = 15
S_MAX = 1e4  # inverse standard deviation cap (u units): 1e-4 of the cube, far below a voxel


class SdfNetwork(torch.nn.Module):
    """f(u) = (|u| - r0) + MLP([hash(u), u]) and geometry features; the last SDF layer starts at zero, so
    the initial zero level set is the sphere of radius r0."""

    def __init__(self, *, n_levels: int, log2_table: int, base_resolution: int, finest_resolution: int,
                 hidden: int, sphere_radius: float, generator: torch.Generator):
        super().__init__()
        self.grid = HashGrid(n_levels, 2, log2_table, base_resolution, finest_resolution, generator=generator)
        self.r0 = float(sphere_radius)
        d_in = self.grid.out_dim + 3
        self.l1 = torch.nn.Linear(d_in, hidden)
        self.l2 = torch.nn.Linear(hidden, 1 + GEO_FEATURES)
        for lin in (self.l1, self.l2):
            bound = 1.0 / lin.in_features ** 0.5
            with torch.no_grad():
                lin.weight.uniform_(-bound, bound, generator=generator)
                lin.bias.zero_()
        with torch.no_grad():
            self.l2.weight[0].zero_()
        self.act = torch.nn.Softplus(beta=100)

    def _head(self, enc: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        h = self.act(self.l1(torch.cat([enc, u], 1)))
        out = self.l2(h)
        return torch.cat([out[:, :1] + (u.norm(dim=1, keepdim=True) - self.r0), out[:, 1:]], 1)

    def sdf(self, u: torch.Tensor) -> torch.Tensor:
        """(P,) SDF without gradients through x (evaluation, occupancy updates)."""
        enc, _ = self.grid.encode((u + 1) * 0.5, with_grad=False)
        return self._head(enc, u)[:, 0]

    def forward(self, u: torch.Tensor, create_graph: bool = True):
        """(sdf (P,), gradient d sdf / d u (P, 3), geometry features (P, 15)), differentiable in the weights."""
        enc, denc = self.grid.encode((u + 1) * 0.5, with_grad=True)
        u = u.detach().requires_grad_(True)
        if not enc.requires_grad:
            enc = enc.requires_grad_(True)
        out = self._head(enc, u)
        sdf = out[:, 0]
        g_enc, g_u = torch.autograd.grad(sdf.sum(), [enc, u], create_graph=create_graph)
        grad = 0.5 * torch.einsum("pd,pda->pa", g_enc, denc) + g_u
        return sdf, grad, out[:, 1:]


class ColorNetwork(torch.nn.Module):
    """rgb(u, normal, view direction, geometry features) in [0, 1] (NeuS's rendering network, smaller)."""

    def __init__(self, hidden: int, generator: torch.Generator):
        super().__init__()
        self.l1 = torch.nn.Linear(9 + GEO_FEATURES, hidden)
        self.l2 = torch.nn.Linear(hidden, hidden)
        self.l3 = torch.nn.Linear(hidden, 3)
        for lin in (self.l1, self.l2, self.l3):
            bound = 1.0 / lin.in_features ** 0.5
            with torch.no_grad():
                lin.weight.uniform_(-bound, bound, generator=generator)
                lin.bias.zero_()

    def forward(self, u, normals, dirs, feats):
        h = torch.relu(self.l1(torch.cat([u, normals, dirs, feats], 1)))
        h = torch.relu(self.l2(h))
        return torch.sigmoid(self.l3(h))


def neus_alpha(sdf, grad, dirs, delta, inv_s, cos_anneal: float):
    """Per-sample opacity of a section of length ``delta`` (NeuS: Φ_s at the section's two ends, the ends'
    SDF estimated from the centre value and the directional derivative, annealed to the true cosine)."""
    true_cos = (dirs * grad).sum(1)
    iter_cos = -(torch.relu(-true_cos * 0.5 + 0.5) * (1.0 - cos_anneal) + torch.relu(-true_cos) * cos_anneal)
    prev_cdf = torch.sigmoid((sdf - iter_cos * delta * 0.5) * inv_s)
    next_cdf = torch.sigmoid((sdf + iter_cos * delta * 0.5) * inv_s)
    return ((prev_cdf - next_cdf + 1e-5) / (prev_cdf + 1e-5)).clamp(0.0, 1.0)


def composite(alpha, ray_id, n_rays: int):
    """Weights w_i = α_i Π_{j<i} (1 - α_j) per ray of packed, ray-sorted samples."""
    log1m = torch.log((1.0 - alpha).clamp_min(1e-7)).double()
    cs = torch.cumsum(log1m, 0)
    excl = cs - log1m
    first = torch.ones_like(ray_id, dtype=torch.bool)
    first[1:] = ray_id[1:] != ray_id[:-1]
    head = torch.cummax(torch.where(first, torch.arange(len(ray_id)), 0), 0).values  # each sample's ray start
    T = torch.exp(excl - excl[head]).float()
    return alpha * T


def segment_sum(values, ray_id, n_rays: int):
    """Sum of per-sample values (P,) or (P, k) per ray (deterministic index_add)."""
    shape = (n_rays,) + tuple(values.shape[1:])
    return torch.zeros(shape, dtype=values.dtype).index_add(0, ray_id, values)
