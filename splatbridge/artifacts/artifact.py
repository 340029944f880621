"""The artifact base: the ``Artifact`` class, the registry of artifact kinds, digests, and the
deterministic JSON / NPZ writers every artifact type saves with.

Every artifact has ``save(directory) -> [file names]``, ``load(directory)`` and ``digest()`` (sha256 of
its canonical saved bytes). The cache stores exactly what ``save`` writes; nothing is pickled. The engine
(cache, runner, node) imports this module only; the artifact types live beside it, one module each.
Conventions (frames, quaternion order, SH layout, units) are in docs/conventions.md.
"""

from __future__ import annotations

import hashlib
import io
import json
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Callable, ClassVar

import numpy as np

from ..errors import InputError

# --------------------------------------------------------------------------------------------------
# base + registry


class _KindRegistry(dict):
    """kind -> Artifact subclass. A built-in kind whose module is not imported yet is imported on lookup
    (``splatbridge.artifacts`` installs the loader), so the engine needs no artifact type imported."""

    loader: Callable[[str], None] | None = None

    def _load(self, kind) -> bool:
        if not dict.__contains__(self, kind) and self.loader is not None:
            self.loader(kind)
        return dict.__contains__(self, kind)

    def __contains__(self, kind) -> bool:
        return self._load(kind)

    def __missing__(self, kind):
        if self._load(kind):
            return dict.__getitem__(self, kind)
        raise KeyError(kind)

    def get(self, kind, default=None):
        return dict.__getitem__(self, kind) if self._load(kind) else default


ARTIFACT_TYPES: dict[str, type["Artifact"]] = _KindRegistry()


class Artifact:
    """Base class. Subclasses set ``kind`` and implement ``save``/``load``."""

    kind: ClassVar[str] = "artifact"

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if "kind" in cls.__dict__:
            register_artifact(cls)

    def save(self, directory: Path) -> list[str]:  # pragma: no cover - abstract
        raise NotImplementedError

    @classmethod
    def load(cls, directory: Path) -> "Artifact":  # pragma: no cover - abstract
        raise NotImplementedError

    @classmethod
    def canonical_bytes(cls, name: str, data: bytes) -> bytes:
        """Bytes that count for the digest (override to drop timestamps a format embeds)."""
        return data

    def digest(self) -> str:
        """sha256 over the canonical bytes of every saved file (name-sorted)."""
        with tempfile.TemporaryDirectory(prefix="sb-digest-") as tmp:
            files = self.save(Path(tmp))
            return digest_files(type(self), Path(tmp), files)

    def summary(self) -> str:
        """One short line for logs and error messages."""
        return type(self).__name__


def digest_files(cls: type[Artifact], directory: Path, files: list[str]) -> str:
    h = hashlib.sha256(cls.kind.encode())
    for name in sorted(files):
        data = cls.canonical_bytes(name, (directory / name).read_bytes())
        h.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    return h.hexdigest()


def register_artifact(cls: type[Artifact]) -> None:
    other = dict.get(ARTIFACT_TYPES, cls.kind)  # no loader here: this runs while a type module imports
    if other is not None and other is not cls and other.__qualname__ != cls.__qualname__:
        from ..errors import PluginError

        raise PluginError(
            f"artifact kind '{cls.kind}' is claimed by both {other.__module__}.{other.__qualname__} "
            f"and {cls.__module__}.{cls.__qualname__}"
        )
    ARTIFACT_TYPES[cls.kind] = cls


# --------------------------------------------------------------------------------------------------
# small I/O helpers shared by the artifact types


def write_json(path: Path, obj: Any) -> None:
    path.write_text(json.dumps(obj, indent=1, sort_keys=True, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_json(path: Path) -> Any:
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None


def save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """An .npz numpy can read, written with fixed zip timestamps so equal arrays give equal bytes."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            buf = io.BytesIO()
            np.save(buf, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            zf.writestr(info, buf.getvalue())


def load_npz(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (zipfile.BadZipFile, ValueError, OSError) as exc:
        raise InputError(f"{path}: not a readable .npz ({exc})") from None


def _check_finite(name: str, arr: np.ndarray, where: str) -> None:
    if arr.size and not np.all(np.isfinite(arr)):
        bad = int((~np.isfinite(arr)).any(axis=tuple(range(1, arr.ndim))).sum()) if arr.ndim > 1 else int((~np.isfinite(arr)).sum())
        raise InputError(f"{where}: '{name}' has {bad} row(s) with NaN or inf")


def _opt(arr, dtype):
    return None if arr is None else np.ascontiguousarray(arr, dtype=dtype)


__all__ = ["Artifact", "ARTIFACT_TYPES", "register_artifact", "digest_files", "write_json", "read_json",
           "save_npz", "load_npz"]
