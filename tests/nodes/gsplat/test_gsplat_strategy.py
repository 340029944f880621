"""gsplat's own densification (gsplat.strategy.DefaultStrategy, unchanged) on splatbridge.gsplat's meta.

A 300-step fit of Gaussians to 4 ground-truth renders of a vertex-coloured sphere (render.mesh), all 4 cameras
per step (batched): the strategy's step_pre_backward / step_post_backward read meta["means2d"].grad, radii,
width, height, n_cameras; it duplicates, splits and prunes, and the fit converges. A short second run uses
packed=True + absgrad (meta["gaussian_ids"], meta["means2d"].absgrad).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch
import trimesh

from gsplatkit import always_split  # noqa: F401  (autouse fixture; imports gsplat with an install hint)

import gsplat.strategy as strategy_mod

from splatbridge.artifacts import Mesh
from splatbridge.gsplat import rasterization
from splatbridge.nodes.cameras.orbit import orbit_cameras
from splatbridge.nodes.render.mesh_render import render_mesh


RES = 40
N_INIT = 300
N_FAINT = 20  # Gaussians starting below prune_opa: the first refinement must remove them


@pytest.fixture(scope="module")
def targets():
    s = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    hue = 0.5 + 0.5 * s.vertices  # colour varies over the surface: something to fit
    colors = np.concatenate([(hue * 255).astype(np.uint8), np.full((len(hue), 1), 255, np.uint8)], 1)
    mesh = Mesh(s.vertices, s.faces, vertex_colors=colors)
    cams = orbit_cameras([0.0, 0.0, 0.0], 1.0, n_views=4, width=RES, height=RES, fov_deg=50.0)
    rs = render_mesh(mesh, cams, light="none", supersample=2)
    K = np.zeros((len(cams), 3, 3))
    K[:, 0, 0], K[:, 1, 1], K[:, 0, 2], K[:, 1, 2], K[:, 2, 2] = cams.fx, cams.fy, cams.cx, cams.cy, 1.0
    return (torch.from_numpy(rs.rgb), torch.from_numpy(cams.w2c).float(), torch.from_numpy(K).float())


def _init_params(seed=0):
    g = torch.Generator().manual_seed(seed)
    means = (torch.rand(N_INIT, 3, generator=g) - 0.5) * 1.6
    logit_op = torch.full((N_INIT,), -1.0)
    logit_op[:N_FAINT] = -12.0  # sigmoid 6e-6; Adam (lr 0.05) cannot lift it past prune_opa 0.005 in 100 steps
    params = {"means": means, "scales": torch.full((N_INIT, 3), float(np.log(0.08))),
              "quats": torch.randn(N_INIT, 4, generator=g), "opacities": logit_op,
              "colors": torch.zeros(N_INIT, 3)}
    params = torch.nn.ParameterDict({k: torch.nn.Parameter(v) for k, v in params.items()})
    lrs = {"means": 3e-3, "scales": 1e-2, "quats": 5e-3, "opacities": 5e-2, "colors": 2e-2}
    optimizers = {k: torch.optim.Adam([params[k]], lr=lr, eps=1e-15) for k, lr in lrs.items()}
    return params, optimizers


def _fit(targets, strategy, steps, *, packed, absgrad):
    gt, viewmats, Ks = targets
    params, optimizers = _init_params()
    strategy.check_sanity(params, optimizers)
    state = strategy.initialize_state(scene_scale=1.0)
    losses, sizes = [], []
    for step in range(steps):
        rc, ra, info = rasterization(params["means"], params["quats"], torch.exp(params["scales"]),
                                     torch.sigmoid(params["opacities"]), torch.sigmoid(params["colors"]),
                                     viewmats, Ks, RES, RES, packed=packed, absgrad=absgrad)
        strategy.step_pre_backward(params, optimizers, state, step, info)
        loss = (rc - gt).abs().mean()
        loss.backward()
        strategy.step_post_backward(params, optimizers, state, step, info, packed=packed)
        for opt in optimizers.values():
            opt.step()
            opt.zero_grad(set_to_none=True)
        losses.append(float(loss.detach()))
        sizes.append(len(params["means"]))
    return params, state, losses, sizes


def _refinements(out: str) -> dict[int, tuple[int, int, int]]:
    """DefaultStrategy(verbose=True)'s own report: step -> (duplicated, split, pruned)."""
    grow = r"Step (\d+): (\d+) GSs duplicated, (\d+) GSs split"
    grown = {int(m[0]): (int(m[1]), int(m[2])) for m in re.findall(grow, out)}
    pruned = {int(m[0]): int(m[1]) for m in re.findall(r"Step (\d+): (\d+) GSs pruned", out)}
    return {k: (*grown[k], pruned[k]) for k in grown}


def test_default_strategy_fit_300_steps(targets, capsys):
    strategy = strategy_mod.DefaultStrategy(refine_start_iter=50, refine_every=50, refine_stop_iter=260,
                                            reset_every=100_000, grow_grad2d=0.0002, grow_scale3d=0.05, verbose=True)
    params, state, losses, sizes = _fit(targets, strategy, 300, packed=False, absgrad=False)
    ref = _refinements(capsys.readouterr().out)
    # gsplat refines when step > refine_start_iter and step % refine_every == 0, up to refine_stop_iter
    assert sorted(ref) == [100, 150, 200, 250], ref
    assert all(sizes[k] == N_INIT for k in range(100)), "the set changed before the first refinement"
    assert ref[100][2] >= N_FAINT, f"the faint Gaussians (opacity < prune_opa) were not pruned: {ref}"
    assert sum(d + s for d, s, _ in ref.values()) > N_INIT // 2, f"little densification from our means2d.grad: {ref}"
    assert sizes[-1] == N_INIT + sum(d + s - p for d, s, p in ref.values()), (sizes[-1], ref)
    assert len(state["count"]) == sizes[-1] and state["grad2d"].abs().sum() > 0
    assert np.mean(losses[-10:]) < 0.1 * np.mean(losses[:10]), f"fit did not converge: {losses[:3]} -> {losses[-3:]}"


def test_default_strategy_packed_absgrad(targets, capsys):
    """packed=True (meta["gaussian_ids"], packed means2d) and absgrad=True (meta["means2d"].absgrad)."""
    strategy = strategy_mod.DefaultStrategy(refine_start_iter=20, refine_every=30, refine_stop_iter=100,
                                            reset_every=100_000, absgrad=True, grow_grad2d=0.0008,
                                            grow_scale3d=0.05, verbose=True)
    params, state, losses, sizes = _fit(targets, strategy, 61, packed=True, absgrad=True)
    ref = _refinements(capsys.readouterr().out)
    assert sorted(ref) == [30, 60], ref
    assert ref[30][2] >= N_FAINT and sum(d + s for d, s, _ in ref.values()) > 0, ref
    assert np.mean(losses[-5:]) < 0.7 * np.mean(losses[:5])
