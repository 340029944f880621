"""The Primitives artifact: fitted primitives (type, params, inlier ids, residuals) as ``primitives.json``."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from .artifact import Artifact, read_json, write_json

@dataclass(eq=False)
class Primitives(Artifact):
    """Fitted primitives. Each item: {"type", "params": {...}, "inliers": [int...], "rms": float, ...}."""

    kind: ClassVar[str] = "primitives"
    items: list[dict]
    n_points: int = 0
    leftover: list[int] = field(default_factory=list)  # indices of points no primitive explains

    def summary(self) -> str:
        return f"Primitives({len(self.items)})"

    def save(self, directory: Path) -> list[str]:
        write_json(Path(directory) / "primitives.json", {"n_points": self.n_points, "items": self.items, "leftover": self.leftover})
        return ["primitives.json"]

    @classmethod
    def load(cls, directory: Path) -> "Primitives":
        d = read_json(Path(directory) / "primitives.json")
        return cls(d["items"], d.get("n_points", 0), d.get("leftover", []))
