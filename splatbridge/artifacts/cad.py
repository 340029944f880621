"""The CAD artifacts, both saved as STEP: CadModel (labelled, coloured assembly; ``model.step`` +
``parts.json``) and BRep (one reverse-engineered shape; ``brep.step`` + ``info.json``), and the STEP
canonicalisation their digests use. The STEP reading and writing itself (OCP's XCAF) is
``splatbridge.cad_io``; build123d/OCP are imported lazily there: they are slow to import."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from .. import cad_io
from ..errors import InputError
from .artifact import Artifact, read_json, write_json


def _strip_step_header(data: bytes) -> bytes:
    """STEP headers carry a timestamp and the writer's name: drop FILE_NAME for the digest."""
    out, skip = [], False
    for line in data.split(b"\n"):
        if line.startswith(b"FILE_NAME"):
            skip = True
        if not skip:
            out.append(line)
        if skip and line.rstrip().endswith(b";"):
            skip = False
    return b"\n".join(out)


class _StepArtifact(Artifact):
    """An artifact saved as STEP: its digest ignores the STEP header's timestamp and writer name."""

    @classmethod
    def canonical_bytes(cls, name: str, data: bytes) -> bytes:
        return _strip_step_header(data) if name.endswith(".step") else data


@dataclass(eq=False)
class CadModel(_StepArtifact):
    """A B-rep assembly: one solid per labelled part.

    parts : list of build123d shapes (Solid/Compound), in occurrence order (o1.1, o1.2 ...)
    labels : human part names; colors : per part RGB in [0, 1]
    params : the template parameters that built it; units: always "mm" for CAD
    """

    kind: ClassVar[str] = "cad_model"
    parts: list
    labels: list[str]
    colors: list[list[float]]
    name: str = "assembly"
    params: dict = field(default_factory=dict)
    units: str = "mm"
    frame: str = "z_up"

    def __post_init__(self):
        if not (len(self.parts) == len(self.labels) == len(self.colors)):
            raise InputError(f"CadModel: {len(self.parts)} parts, {len(self.labels)} labels, {len(self.colors)} colours")
        if len(set(self.labels)) != len(self.labels):
            raise InputError(f"CadModel: part labels must be unique, got {self.labels}")

    def summary(self) -> str:
        return f"CadModel({self.name}, parts={len(self.parts)})"

    def save(self, directory: Path) -> list[str]:
        directory = Path(directory)
        cad_io.write_step_assembly(self, directory / "model.step")
        write_json(directory / "parts.json", {"name": self.name, "labels": self.labels, "colors": self.colors,
                                              "params": self.params, "units": self.units, "frame": self.frame})
        return ["model.step", "parts.json"]

    @classmethod
    def load(cls, directory: Path) -> "CadModel":
        directory = Path(directory)
        model = read_step_assembly(directory / "model.step")
        pj = directory / "parts.json"
        if pj.exists():
            meta = read_json(pj)
            if meta["labels"] != model.labels:
                raise InputError(f"{directory}: STEP part names {model.labels} differ from parts.json {meta['labels']}")
            model.name, model.params, model.units, model.frame = meta["name"], meta["params"], meta["units"], meta["frame"]
            model.colors = meta["colors"]
        return model


def read_step_assembly(path) -> CadModel:
    """Read a STEP file into a CadModel (see ``cad_io.read_step_parts``). The model remembers the file's
    bytes, so saving it unmodified writes the same file back (save -> load -> save keeps the digest)."""
    path = Path(path)
    name, parts, labels, colors = cad_io.read_step_parts(path)
    model = CadModel(parts, labels, colors, name=name)
    shapes = [p.wrapped.Located(p.wrapped.Location()) for p in model.parts]  # value copies of the handles
    model._step_source = {"bytes": path.read_bytes(), "parts": list(model.parts), "shapes": shapes, "labels": list(labels),
                          "colors": [list(c) for c in colors], "name": model.name}
    return model


@dataclass(eq=False)
class BRep(_StepArtifact):
    """A reverse-engineered B-rep (solid or sewn shell) as STEP, with how it was built."""

    kind: ClassVar[str] = "brep"
    shape: Any  # build123d Shape
    info: dict = field(default_factory=dict)  # is_solid, is_valid, n_faces, face_types, why_not_solid ...

    def summary(self) -> str:
        return f"BRep(faces={self.info.get('n_faces')}, solid={self.info.get('is_solid')})"

    def save(self, directory: Path) -> list[str]:
        cad_io.write_step_shape(self.shape, Path(directory) / "brep.step")
        write_json(Path(directory) / "info.json", self.info)
        return ["brep.step", "info.json"]

    @classmethod
    def load(cls, directory: Path) -> "BRep":
        return cls(cad_io.read_step_shape(Path(directory) / "brep.step"), read_json(Path(directory) / "info.json"))


__all__ = ["CadModel", "BRep", "read_step_assembly"]
