"""The Report artifact: a self-contained HTML report plus its PNG figures, saved as the files themselves."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from .artifact import Artifact

@dataclass(eq=False)
class Report(Artifact):
    """A self-contained HTML report plus its PNG figures. files: relative name -> bytes."""

    kind: ClassVar[str] = "report"
    files: dict[str, bytes]
    index: str = "report.html"

    def save(self, directory: Path) -> list[str]:
        for name, data in self.files.items():
            p = Path(directory) / name
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)
        return sorted(self.files)

    @classmethod
    def load(cls, directory: Path) -> "Report":
        directory = Path(directory)
        files = {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}
        return cls(files)
