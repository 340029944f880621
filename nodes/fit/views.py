"""The training views of a fit: target images with their masks and backgrounds, per-image exposure, and
the mesh buffers a hybrid fit composites the Gaussians against.

* mask: ``RenderSet.mask`` when the artifact has one (real captures), else ``extras["mask"]``, else
  ``alpha`` (renders: coverage). A target is taken to be composited over ``background`` by its mask.
* random background (3DGS ``--random_background``, done consistently): each step draws a colour b; the
  target is recomposited ``rgb + (b - background)·(1 - mask)`` and the Gaussians are rendered over b, so
  empty space cannot be explained by dark splats. Held-out views use ``background``.
* exposure (per-image affine colour, as in Mip-NeRF 360 / nerfstudio's appearance): pred' = a_v ⊙ pred + b_v
  per channel (a white-balance gain and offset; a full 3x3 matrix trades colour with the splats and drifted
  in tests), a_v = 1 and b_v = 0 at the start, penalised by ``reg · (|a_v - 1|² + |b_v|²)``, the gains'
  geometric mean over the training views held at 1; held-out views are evaluated without it (it is
  fitted on training views only).
* hybrid: the mesh is rendered once per view (``render.mesh``); its camera-z depth where hit and its
  colour go to the rasteriser's ``mesh_depth`` / ``mesh_rgb`` (UniMGS one pass, docs/rasteriser.md).
"""

from __future__ import annotations

import numpy as np
import torch

from splatbridge.artifacts import Cameras, Mesh, RenderSet

# lr of the exposure matrices and offsets (Adam); the colour map moves slowly against the splats
EXPOSURE_LR = 2e-2


def target_mask(target: RenderSet) -> np.ndarray:
    """(C, H, W) float32 in [0, 1]: the object mask of each view (see the module docstring)."""
    m = getattr(target, "mask", None)
    if m is None:
        m = (getattr(target, "extras", None) or {}).get("mask")
    if m is None:
        m = target.alpha
    return np.ascontiguousarray(np.asarray(m, np.float32).reshape(target.rgb.shape[:3]))


class TrainViews:
    """Tensors of the C views: images (C, H, W, 3), masks (C, H, W), w2c (C, 4, 4), intr (C, 4) and, in
    hybrid mode, mesh_depth (C, H, W) (inf where the mesh is not hit) and mesh_rgb (C, H, W, 3)."""

    def __init__(self, cameras: Cameras, target: RenderSet, background, *, mesh: Mesh | None = None,
                 hybrid: bool = False, exposure: bool = False, exposure_reg: float = 0.0,
                 random_background: bool = False, seed: int = 0):
        self.w2c = torch.tensor(cameras.w2c, dtype=torch.float32)
        self.intr = torch.tensor(np.stack([cameras.fx, cameras.fy, cameras.cx, cameras.cy], 1), dtype=torch.float32)
        self.images = torch.from_numpy(np.ascontiguousarray(target.rgb, np.float32))
        self.masks = torch.from_numpy(target_mask(target))
        self.background = torch.tensor(background, dtype=torch.float32)
        self.random_background = random_background
        self.gen = torch.Generator().manual_seed(seed + 7919)  # its own stream: view order and splits unchanged
        self.mesh_depth = self.mesh_hit = self.mesh_rgb = None
        if hybrid:
            from ..render.mesh_render import render_mesh

            mv = render_mesh(mesh, cameras, background=tuple(float(b) for b in background))
            hit = mv.alpha > 0.5
            self.mesh_hit = torch.from_numpy(hit)
            self.mesh_depth = torch.from_numpy(np.where(hit, mv.depth, np.inf).astype(np.float32))
            self.mesh_rgb = torch.from_numpy(np.ascontiguousarray(mv.rgb, np.float32))
        C = len(self.images)
        self.exposure_reg = exposure_reg
        self.exposure = None
        if exposure:
            # one tensor per view: Adam skips a tensor without a gradient, whereas rows of one shared tensor
            # would keep moving on their momentum in steps that never saw their view
            self.exposure = {"a": [torch.ones(3, requires_grad=True) for _ in range(C)],
                             "b": [torch.zeros(3, requires_grad=True) for _ in range(C)]}
            self.exposure_opt = torch.optim.Adam(self.exposure["a"] + self.exposure["b"], lr=EXPOSURE_LR, eps=1e-15)

    def __len__(self) -> int:
        return len(self.images)

    def step_background(self) -> torch.Tensor:
        """The background of a training step: a seeded random colour, or the given one."""
        return torch.rand(3, generator=self.gen) if self.random_background else self.background

    def target(self, view: int, bg: torch.Tensor) -> torch.Tensor:
        """(H, W, 3) target of ``view`` recomposited over ``bg``."""
        img = self.images[view]
        if bg is self.background:
            return img
        return img + (bg - self.background) * (1.0 - self.masks[view])[..., None]

    def occluder(self, view: int, bg: torch.Tensor) -> dict:
        """rasterize kwargs of the hybrid mesh in ``view`` (mesh colour where hit, ``bg`` elsewhere)."""
        if self.mesh_depth is None:
            return {}
        rgb = torch.where(self.mesh_hit[view][..., None], self.mesh_rgb[view], bg.expand_as(self.mesh_rgb[view]))
        return {"mesh_depth": self.mesh_depth[view], "mesh_rgb": rgb}

    def expose(self, pred: torch.Tensor, view: int) -> torch.Tensor:
        """Apply view ``view``'s affine colour map (training views; identity when exposure is off)."""
        if self.exposure is None:
            return pred
        return pred * self.exposure["a"][view] + self.exposure["b"][view]

    def exposure_penalty(self, view: int) -> torch.Tensor | float:
        if self.exposure is None or self.exposure_reg <= 0:
            return 0.0
        a, b = self.exposure["a"][view], self.exposure["b"][view]
        return self.exposure_reg * (((a - 1.0) ** 2).sum() + (b ** 2).sum())

    def exposure_step(self, train_views) -> None:
        """Adam on the colour maps, then the gauge fix: the gains of the training views are divided by
        their geometric mean per channel (a common gain is the splats' colour, not exposure; without it
        every gain drifts while the splats' colours settle)."""
        if self.exposure is None:
            return
        self.exposure_opt.step()
        self.exposure_opt.zero_grad(set_to_none=True)
        with torch.no_grad():
            gains = [self.exposure["a"][int(v)] for v in train_views]
            norm = torch.exp(torch.log(torch.stack(gains).clamp_min(1e-6)).mean(0))
            for a in gains:
                a /= norm

    def exposure_record(self) -> list | None:
        """Per view [gain r, g, b, offset r, g, b] for the history."""
        if self.exposure is None:
            return None
        return [[float(x) for x in torch.cat([a, b]).detach()] for a, b in zip(self.exposure["a"], self.exposure["b"])]
