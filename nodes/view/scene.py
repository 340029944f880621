"""The scene model of `splatbridge view`: layers (one per node output or file), each a list of drawable items
(splats, meshes, point clouds, camera frustums, GLB) as plain numpy data, built on first use so hidden layers
cost nothing at startup. No viser here: scenes are built and tested without a browser. ``sources`` turns
paths into scenes, ``layers`` artifacts into layers, ``server`` puts a scene on viser.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np


MAX_IMAGE_PX = 256  # frustum images are downscaled to this longest side (startup and websocket size)
FRUSTUM_SCALE = 0.06  # frustum size as a fraction of the scene's bbox diagonal
POINT_SIZE = 0.004  # point-cloud point size as a fraction of the bbox diagonal
HELD_OUT_RGB = (214, 39, 40)  # frustums of held-out (test) views
TRAIN_RGB = (40, 40, 40)
# the layer shown at startup: the first output of the first kind in this list (others start hidden)
STARTUP_PRIORITY = ("gaussians", "mesh_error", "mesh", "brep", "samples", "primitives", "cad_model", "glb")
FILE_KINDS = ".ply (3DGS or mesh), .glb/.gltf, .step/.stp, transforms.json, an artifact folder or a run dir"


@dataclass
class Item:
    """One scene node. kind: splats | mesh | points | frustums | glb; data holds its numpy arrays."""

    name: str
    kind: str
    data: dict
    legend: list[tuple[str, tuple[float, float, float]]] = field(default_factory=list)


@dataclass
class Layer:
    """One node output (or one file) under one toggle; ``build()`` makes its items on first use."""

    name: str
    kind: str  # gaussians | mesh | mesh_error | brep | samples | primitives | cameras | renders | metrics | ...
    op: str = ""
    origin: str = "file"  # outputs | cache | file
    build: Callable[[], list[Item]] | None = None
    notes: list[str] = field(default_factory=list)
    info: dict = field(default_factory=dict)  # metric values etc. shown as text
    visible: bool = False
    _items: list[Item] | None = None

    def items(self) -> list[Item]:
        if self._items is None:
            self._items = self.build() if self.build is not None else []
        return self._items


@dataclass
class Scene:
    title: str
    layers: list[Layer]
    frame: str = "z_up"
    bbox: np.ndarray | None = None  # (2, 3) min/max of the geometry, scene units
    camera_centres: np.ndarray | None = None  # (C, 3) every camera of the run: the start view avoids them

    @property
    def diagonal(self) -> float:
        return float(np.linalg.norm(self.bbox[1] - self.bbox[0])) if self.bbox is not None else 1.0


@dataclass
class Lazy:
    kind: str
    load: Callable[[], object]


def safe_name(s: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in s) or "_"


def bbox_of(points: np.ndarray) -> np.ndarray | None:
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    pts = pts[:: max(1, len(pts) // 50000)]  # a strided subset: percentiles barely move, startup stays fast
    pts = pts[np.all(np.isfinite(pts), 1)]
    if not len(pts):
        return None
    return np.stack([np.percentile(pts, 0.5, 0), np.percentile(pts, 99.5, 0)]) if len(pts) > 1000 else \
        np.stack([pts.min(0), pts.max(0)])


def union_bbox(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return np.stack([np.minimum(a[0], b[0]), np.maximum(a[1], b[1])])
