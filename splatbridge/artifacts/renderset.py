"""The RenderSet artifact: per-view render buffers (rgb, alpha, depth, normal, part id, extras), saved as
``renders.npz`` with PNG previews, and the cameras they were rendered from."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from ..errors import InputError
from .artifact import Artifact, load_npz, read_json, save_npz, write_json
from .cameras import Cameras

@dataclass(eq=False)
class RenderSet(Artifact):
    """Per-view render buffers (C views of H x W).

    rgb : (C, H, W, 3) float32 in [0, 1]; alpha : (C, H, W) float32
    depth : (C, H, W) float32 camera z (0 where empty); normal : (C, H, W, 3) float32 world frame
    part_id : (C, H, W) int32 (-1 background); extras: other named (C, H, W[, k]) buffers
    mask : (C, H, W) float32 in [0, 1] or None: which pixels are the object in a photo (from its alpha or a
    segmentation); None for renders, where alpha says it. Saved only when set, so older files load unchanged.
    info : plain-data notes of the op that made it (``sfm.colmap``: registered/total, reprojection error);
    extras may also hold non-per-view arrays (``sfm_points`` (P, 3), ``sfm_colors`` (P, 3) of ``sfm.colmap``).
    """

    kind: ClassVar[str] = "render_set"
    rgb: np.ndarray
    alpha: np.ndarray
    depth: np.ndarray | None = None
    normal: np.ndarray | None = None
    part_id: np.ndarray | None = None
    cameras: Cameras | None = None
    part_names: list[str] | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    mask: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        self.rgb = np.ascontiguousarray(self.rgb, np.float32)
        if self.rgb.ndim != 4 or self.rgb.shape[-1] != 3:
            raise InputError(f"RenderSet: rgb must be (C, H, W, 3), got {self.rgb.shape}")
        self.alpha = np.ascontiguousarray(self.alpha, np.float32).reshape(self.rgb.shape[:3])
        if self.mask is not None:
            self.mask = np.ascontiguousarray(self.mask, np.float32).reshape(self.rgb.shape[:3])

    def __len__(self):
        return len(self.rgb)

    def summary(self) -> str:
        C, H, W, _ = self.rgb.shape
        return f"RenderSet(C={C}, {W}x{H})"

    def save(self, directory: Path) -> list[str]:
        from PIL import Image

        directory = Path(directory)
        arrays = {"rgb": self.rgb, "alpha": self.alpha}
        for k in ("depth", "normal", "part_id", "mask"):
            if getattr(self, k) is not None:
                arrays[k] = getattr(self, k)
        for k, a in self.extras.items():
            arrays["extra_" + k] = a
        save_npz(directory / "renders.npz", arrays)
        files = ["renders.npz"]
        (directory / "preview").mkdir(exist_ok=True)
        for i in range(len(self.rgb)):
            rgba = np.concatenate([self.rgb[i], self.alpha[i][..., None]], -1)
            name = f"preview/{i:03d}.png"
            Image.fromarray(np.clip(np.round(rgba * 255), 0, 255).astype(np.uint8), "RGBA").save(directory / name)
            files.append(name)
        meta = {"part_names": self.part_names}
        if self.info:
            meta["info"] = self.info
        if self.cameras is not None:
            (directory / "cameras").mkdir(exist_ok=True)
            files += ["cameras/" + f for f in self.cameras.save(directory / "cameras")]
        write_json(directory / "meta.json", meta)
        return files + ["meta.json"]

    @classmethod
    def load(cls, directory: Path) -> "RenderSet":
        directory = Path(directory)
        a = load_npz(directory / "renders.npz")
        meta = read_json(directory / "meta.json")
        cams = Cameras.load(directory / "cameras") if (directory / "cameras" / "transforms.json").exists() else None
        extras = {k[6:]: v for k, v in a.items() if k.startswith("extra_")}
        return cls(a["rgb"], a["alpha"], a.get("depth"), a.get("normal"), a.get("part_id"), cams,
                   meta.get("part_names"), extras, a.get("mask"),
                   meta.get("info") or {})
