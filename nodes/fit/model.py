"""The trainable splat state: per-group torch parameters, their Adam optimiser and per-Gaussian buffers.

Density control changes the number of Gaussians mid-training; ``SplatModel.keep`` and ``SplatModel.append``
edit the parameters *and* the Adam moments together (INRIA's ``cat_tensors_to_optimizer`` /
``_prune_optimizer``), so surviving Gaussians keep their optimiser history and new ones start at zero.
"""

from __future__ import annotations

import numpy as np
import torch

from splatbridge.artifacts import Gaussians

GROUPS = ("means", "log_scales", "quats", "logit_opacities", "sh_dc", "sh_rest")


class SplatModel:
    """Parameters of N Gaussians, grouped for per-group learning rates; torch's fused Adam (one kernel per
    group: ~0.6 ms a step at 30k Gaussians against ~1.2 ms for the per-op loop; ~1e-7 relative from it).

    means (N, 3), log_scales (N, 3), quats (N, 4) wxyz, logit_opacities (N,), sh_dc (N, 1, 3),
    sh_rest (N, K-1, 3) -- all float32 leaf tensors; buffers: part_id (N,) int32, from_mesh (N,) bool
    (initialised on the mesh: pruned with a lower opacity threshold), grad_accum (N,) float32 summed
    view-space gradient norm (pixels), vis_count (N,) int32 views the Gaussian was visible in,
    max_radii (N,) int32 largest screen radius seen since the last densification.
    """

    def __init__(self, g: Gaussians, sh_degree: int, lrs: dict[str, float], from_mesh: bool):
        K = (sh_degree + 1) ** 2
        sh = np.zeros((len(g), K, 3), np.float32)
        k = min(K, g.sh.shape[1])
        sh[:, :k] = g.sh[:, :k]
        t = lambda a: torch.tensor(np.ascontiguousarray(a), dtype=torch.float32)  # noqa: E731
        self.params: dict[str, torch.Tensor] = {
            "means": t(g.means), "log_scales": t(g.log_scales), "quats": t(g.quats),
            "logit_opacities": t(g.logit_opacities), "sh_dc": t(sh[:, :1]), "sh_rest": t(sh[:, 1:]),
        }
        for p in self.params.values():
            p.requires_grad_(True)
        self.optimizer = torch.optim.Adam(
            [{"params": [self.params[n]], "lr": lrs[n], "name": n} for n in GROUPS], lr=0.0, eps=1e-15, fused=True)
        n = len(g)
        self.part_id = torch.tensor(g.part_id, dtype=torch.int32)
        self.from_mesh = torch.full((n,), bool(from_mesh))
        self.reset_stats()

    # ---- sizes and views
    def __len__(self) -> int:
        return int(self.params["means"].shape[0])

    @property
    def sh(self) -> torch.Tensor:
        return torch.cat([self.params["sh_dc"], self.params["sh_rest"]], dim=1)

    def reset_stats(self) -> None:
        n = len(self)
        self.grad_accum = torch.zeros(n, dtype=torch.float32)
        self.vis_count = torch.zeros(n, dtype=torch.int32)
        self.max_radii = torch.zeros(n, dtype=torch.int32)

    def set_lr(self, name: str, lr: float) -> None:
        for group in self.optimizer.param_groups:
            if group["name"] == name:
                group["lr"] = lr

    # ---- structural edits (parameters and Adam moments together)
    def _swap(self, name: str, new: torch.Tensor, moment_fn) -> None:
        group = next(g for g in self.optimizer.param_groups if g["name"] == name)
        old = group["params"][0]
        state = self.optimizer.state.pop(old, None)
        new = new.detach().requires_grad_(True)
        group["params"][0] = new
        if state:
            for key in ("exp_avg", "exp_avg_sq"):
                state[key] = moment_fn(state[key])
            self.optimizer.state[new] = state
        self.params[name] = new

    def keep(self, mask: torch.Tensor) -> None:
        """Keep only the Gaussians where ``mask`` (N,) bool is true."""
        for name in GROUPS:
            self._swap(name, self.params[name].detach()[mask], lambda m: m[mask])
        self.part_id, self.from_mesh = self.part_id[mask], self.from_mesh[mask]
        self.grad_accum, self.vis_count = self.grad_accum[mask], self.vis_count[mask]
        self.max_radii = self.max_radii[mask]

    def append(self, new: dict[str, torch.Tensor], part_id: torch.Tensor, from_mesh: torch.Tensor) -> None:
        """Add Gaussians (one tensor per group, M rows each) with zero Adam moments."""
        m = int(new["means"].shape[0])
        for name in GROUPS:
            self._swap(name, torch.cat([self.params[name].detach(), new[name].to(torch.float32)], 0),
                       lambda s: torch.cat([s, torch.zeros((m,) + tuple(s.shape[1:]), dtype=s.dtype)], 0))
        self.part_id = torch.cat([self.part_id, part_id.to(torch.int32)])
        self.from_mesh = torch.cat([self.from_mesh, from_mesh.to(torch.bool)])
        self.grad_accum = torch.cat([self.grad_accum, torch.zeros(m)])
        self.vis_count = torch.cat([self.vis_count, torch.zeros(m, dtype=torch.int32)])
        self.max_radii = torch.cat([self.max_radii, torch.zeros(m, dtype=torch.int32)])

    # ---- export
    def to_gaussians(self, like: Gaussians, sh_degree: int) -> Gaussians:
        """The current state as a Gaussians artifact (unit quaternions, SH cut to ``sh_degree``)."""
        with torch.no_grad():
            q = self.params["quats"]
            q = q / q.norm(dim=1, keepdim=True).clamp_min(1e-12)
            sh = self.sh[:, : (sh_degree + 1) ** 2]
            return Gaussians(
                means=self.params["means"].numpy().copy(), log_scales=self.params["log_scales"].numpy().copy(),
                quats=q.numpy().copy(), logit_opacities=self.params["logit_opacities"].numpy().copy(),
                sh=sh.numpy().copy(), part_id=self.part_id.numpy().copy(), part_names=list(like.part_names),
                units=like.units, frame=like.frame)
