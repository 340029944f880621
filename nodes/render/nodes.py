"""The ``render.gaussians`` node: every camera of a Cameras artifact through the Warp splat rasteriser;
``render.hybrid``: Gaussians and a mesh proxy in one pass (mesh depth buffer occludes, mesh colour under)."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
import torch
from pydantic import Field

from splatbridge import InputError, node, progress
from splatbridge.artifacts import Cameras, Gaussians, Mesh, RenderSet

from .autograd import rasterize
from .mesh_render import render_mesh

Background = Annotated[list[float], Field(min_length=3, max_length=3,
                                          description="RGB in [0, 1] composited under the remaining transmittance")]
ShDegree = Annotated[int | None, Field(ge=0, le=3, description="SH degree to evaluate (0-3); None: all the Gaussians carry")]
Near = Annotated[float, Field(gt=0, description="near plane, camera z in scene units; closer Gaussians are culled")]
Mode = Annotated[Literal["3dgs", "surfel"], Field(description="3dgs: EWA ellipsoids; surfel: 2DGS oriented disks "
                                                              "(ray-splat intersection, exact depth and normal)")]
PartWeights = Annotated[list[Annotated[float, Field(ge=0)]] | None, Field(
    description="per-part weight ω_p scaling the opacity of part p's Gaussians (0 removes the part, 1 keeps it); "
                "None: all 1")]
PartAlpha = Annotated[bool, Field(description="add extras['part_alpha'] (C,P,H,W): each part's share of alpha")]
Antialiased = Annotated[bool, Field(description="3dgs only: multiply each opacity by sqrt(det Σ / det(Σ + 0.3 I)) of its "
                                                "screen covariance (gsplat 'antialiased', Mip-Splatting 2D filter), "
                                                "so the 0.3 px² low-pass does not dilate splat outlines")]


def _render(gaussians: Gaussians, cameras: Cameras, where: str, *, background, sh_degree, near, mode, part_weights,
            part_alpha, mesh_views: RenderSet | None = None, antialiased: bool = False) -> RenderSet:
    K = gaussians.sh.shape[1]
    if antialiased and mode != "3dgs":
        raise InputError(f"{where}: antialiased=true applies to mode '3dgs' only, got mode '{mode}'")
    aa = {"antialiased": True} if antialiased else {}
    if sh_degree is not None and (sh_degree + 1) ** 2 > K:
        raise InputError(f"{where}: sh_degree={sh_degree} needs {(sh_degree + 1) ** 2} SH coefficients, "
                         f"the Gaussians carry {K}")
    g = {k: torch.from_numpy(np.ascontiguousarray(getattr(gaussians, k), np.float32))
         for k in ("means", "log_scales", "quats", "logit_opacities", "sh")}
    part = torch.from_numpy(np.ascontiguousarray(gaussians.part_id, np.int32))
    n_parts = len(gaussians.part_names)
    pw = None
    if part_weights is not None:
        if len(part_weights) != n_parts:
            raise InputError(f"{where}: part_weights has {len(part_weights)} entries, the Gaussians have {n_parts} "
                             f"parts {list(gaussians.part_names)}")
        pw = torch.tensor(part_weights, dtype=torch.float32)
    elif part_alpha:
        pw = torch.ones(n_parts, dtype=torch.float32)
    if pw is not None and len(part) and (int(part.min()) < 0 or int(part.max()) >= n_parts):
        raise InputError(f"{where}: part_id must lie in [0, {n_parts}) for part weights / part alpha")
    bg = torch.tensor(background, dtype=torch.float32)
    C, H, W = len(cameras), cameras.height, cameras.width
    bufs = {"rgb": np.zeros((C, H, W, 3), np.float32), "alpha": np.zeros((C, H, W), np.float32),
            "depth": np.zeros((C, H, W), np.float32), "median_depth": np.zeros((C, H, W), np.float32),
            "normal": np.zeros((C, H, W, 3), np.float32), "part_id": np.full((C, H, W), -1, np.int32)}
    extra_keys = (["part_alpha"] if part_alpha else []) + (["distortion", "depth_normal"] if mode == "surfel" else [])
    extras = {k: [] for k in extra_keys}
    with torch.no_grad():
        for i in range(C):
            intr = torch.tensor([cameras.fx[i], cameras.fy[i], cameras.cx[i], cameras.cy[i]], dtype=torch.float64)
            occ = {}
            if mesh_views is not None:
                md = np.where(mesh_views.alpha[i] > 0.5, mesh_views.depth[i], np.inf).astype(np.float32)
                occ = {"mesh_depth": torch.from_numpy(md),
                       "mesh_rgb": torch.from_numpy(np.ascontiguousarray(mesh_views.rgb[i], np.float32))}
            out = rasterize(g["means"], g["log_scales"], g["quats"], g["logit_opacities"], g["sh"],
                            torch.from_numpy(cameras.w2c[i]), intr, W, H,
                            sh_degree=sh_degree, background=bg, part_id=part, near=near, mode=mode,
                            part_weights=pw, part_alpha=part_alpha, **occ, **aa)
            for k in bufs:
                bufs[k][i] = out[k].numpy()
            for k in extras:
                extras[k].append(out[k].numpy())
            if mesh_views is not None:  # the mesh is opaque where it was hit: fold it into alpha/depth/normal/part
                T = 1.0 - bufs["alpha"][i]
                hit = mesh_views.alpha[i] > 0.5
                a_tot = np.where(hit, 1.0, bufs["alpha"][i])
                d_sum = bufs["depth"][i] * bufs["alpha"][i] + np.where(hit, T * mesh_views.depth[i], 0.0)
                bufs["depth"][i] = np.where(a_tot >= 1e-4, d_sum / np.maximum(a_tot, 1e-8), 0.0)
                if mesh_views.normal is not None:
                    bufs["normal"][i] += np.where(hit[..., None], T[..., None] * mesh_views.normal[i], 0.0)
                if mesh_views.part_id is not None:
                    bufs["part_id"][i] = np.where((bufs["part_id"][i] < 0) & hit & (T > 0.5),
                                                  mesh_views.part_id[i], bufs["part_id"][i])
                bufs["alpha"][i] = a_tot
            progress(i + 1, C, f"rendered {cameras.names[i] if cameras.names else i}")
    ex = {"median_depth": bufs["median_depth"]}
    ex.update({k: np.stack(v).astype(np.float32) for k, v in extras.items()})
    return RenderSet(rgb=bufs["rgb"], alpha=bufs["alpha"], depth=bufs["depth"], normal=bufs["normal"],
                     part_id=bufs["part_id"], cameras=cameras, part_names=list(gaussians.part_names), extras=ex)


@node("render.gaussians", version="3")  # v2: 8-pixel-run compositing (issue 19; last-digit bytes); v3: its exp by Estrin's scheme (wave 8)
def render_gaussians(
    gaussians: Gaussians,
    cameras: Cameras,
    *,
    background: Background = [0.0, 0.0, 0.0],
    sh_degree: ShDegree = None,
    near: Near = 0.01,
    mode: Mode = "3dgs",
    part_weights: PartWeights = None,
    part_alpha: PartAlpha = False,
    antialiased: Antialiased = False,
) -> RenderSet:
    """Render 3D Gaussians into every camera (Warp tile rasteriser, no gradients).

    Fills rgb (C,H,W,3), alpha, expected camera-z depth, world normal (alpha-weighted camera-facing
    shortest axes; surfel mode: disk normals), dominant part id, and extras["median_depth"] (C,H,W);
    surfel mode adds extras "distortion" and "depth_normal" (C,H,W); part_alpha adds "part_alpha"
    (C,P,H,W). ``antialiased``: the opacity compensation of the 0.3 px² low-pass (render a fit made with
    ``fit.gaussians(antialiased=true)`` this way). Conventions: docs/rasteriser.md.
    """
    return _render(gaussians, cameras, "render.gaussians", background=background, sh_degree=sh_degree, near=near,
                   mode=mode, part_weights=part_weights, part_alpha=part_alpha, antialiased=antialiased)


@node("render.hybrid", version="3")  # v2: 8-pixel-run compositing (issue 19); v3: its exp by Estrin's scheme
def render_hybrid(
    gaussians: Gaussians,
    mesh: Mesh,
    cameras: Cameras,
    *,
    background: Background = [0.0, 0.0, 0.0],
    sh_degree: ShDegree = None,
    near: Near = 0.01,
    mode: Mode = "3dgs",
    part_weights: PartWeights = None,
    light: Literal["fixed", "headlight", "none"] = "fixed",
    color_source: Literal["auto", "vertex", "part", "white"] = "auto",
) -> RenderSet:
    """Mesh proxy + Gaussians in one pass (UniMGS-style): the mesh is rendered (render.mesh) into each
    camera, then every Gaussian whose camera z lies beyond the mesh depth at a pixel is skipped there and
    the mesh colour is composited under the remaining transmittance (background where no mesh).

    alpha = 1 where the mesh is hit; depth/normal blend the Gaussians with the mesh under the remaining
    transmittance; extras["median_depth"] is that of the Gaussians only.
    """
    if gaussians.units != mesh.units:
        raise InputError(f"render.hybrid: Gaussians are in '{gaussians.units}', the mesh in '{mesh.units}'")
    mv = render_mesh(mesh, cameras, background=tuple(background), light=light, color_source=color_source)
    return _render(gaussians, cameras, "render.hybrid", background=background, sh_degree=sh_degree, near=near,
                   mode=mode, part_weights=part_weights, part_alpha=False, mesh_views=mv)
