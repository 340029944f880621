"""Camera files: cameras.load (NeRF-synthetic / nerfstudio transforms.json, COLMAP text) and cameras.save.

Conventions (docs/conventions.md): transforms.json holds c2w with OpenGL axes, COLMAP text w2c with OpenCV
axes; the readers and writers live beside the Cameras artifact (splatbridge.artifacts.cameras).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field

from splatbridge import InputError, InputPath, NodeError, atomic, node
from splatbridge.artifacts import Cameras, Metrics
from splatbridge.artifacts.cameras import (read_colmap_binary, read_colmap_text, read_transforms_json, write_colmap_text,
                                           write_transforms_json)


def find_camera_file(path: Path) -> tuple[str, Path]:
    """('transforms_json', file) or ('colmap', folder) for a file, a dataset root or a COLMAP folder."""
    path = Path(path)
    if path.is_file():
        if path.suffix == ".json":
            return "transforms_json", path
        if path.name in ("cameras.txt", "images.txt"):
            return "colmap", path.parent
    if path.is_dir():
        for name in ("transforms.json", "transforms_train.json"):
            if (path / name).is_file():
                return "transforms_json", path / name
        for sub in (path, path / "sparse" / "0", path / "sparse"):
            if (sub / "cameras.txt").is_file():
                return "colmap", sub
            if (sub / "cameras.bin").is_file():
                return "colmap", sub
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    raise InputError(f"{path}: found no transforms.json, transforms_train.json or COLMAP cameras.txt "
                     f"(looked in ., sparse/0, sparse)")


@node("cameras.load", version="1")
def load(
    *,
    path: Annotated[InputPath, Field(min_length=1, description="transforms.json, a dataset folder or a COLMAP text folder")],
    format: Literal["auto", "transforms_json", "colmap"] = "auto",
    frame: Annotated[Literal["z_up", "y_up"] | None, Field(description="world up axis; default: the file's "
                                                            "'frame' key, else z_up")] = None,
) -> Cameras:
    """Read cameras from a NeRF-synthetic/nerfstudio transforms.json or a COLMAP text model (PINHOLE)."""
    p = Path(path).expanduser()
    if format == "auto":
        format, p = find_camera_file(p)
    if format == "transforms_json":
        return read_transforms_json(p, frame=frame)
    if p.is_file():
        p = p.parent
    for sub in (p / "sparse" / "0", p / "sparse"):
        if not (p / "cameras.txt").exists() and not (p / "cameras.bin").exists() and (
                (sub / "cameras.txt").exists() or (sub / "cameras.bin").exists()):
            p = sub
    if (p / "cameras.bin").exists():
        return read_colmap_binary(p, frame=frame or "z_up")
    return read_colmap_text(p, frame=frame or "z_up")


@node("cameras.save", version="1", always_run=True)
def save(
    cameras: Cameras,
    *,
    path: Annotated[str, Field(min_length=1, description="output folder (created)")],
    format: Literal["both", "transforms_json", "colmap"] = "both",
) -> Metrics:
    """Write ``path/transforms.json`` and/or ``path/sparse/0/{cameras,images,points3D}.txt``.

    Returns a small receipt (camera count, size, written files) rather than the cameras: an export is a
    leaf of the graph, and the receipt is what a run record should show.
    """
    out = Path(path).expanduser()
    if out.exists() and not out.is_dir():
        raise InputError(f"cameras.save: path {out} exists and is not a folder")
    created = not out.exists()
    tmp = None
    try:
        out.mkdir(parents=True, exist_ok=True)
        # write everything into a temp folder inside out, then move each file into place: a failure while
        # writing (full disk) leaves out as it was
        tmp = atomic.temp_dir(out, ".cameras.save.tmp-")
        files = []
        if format in ("both", "transforms_json"):
            write_transforms_json(cameras, tmp / "transforms.json")
            files.append("transforms.json")
        if format in ("both", "colmap"):
            files += ["sparse/0/" + f for f in write_colmap_text(cameras, tmp / "sparse" / "0")]
        for f in files:
            (out / f).parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp / f, out / f)
    except OSError as exc:  # parent is a file, read-only folder, full disk
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            tmp = None
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
        raise NodeError(f"cameras.save: cannot write to '{out}' ({exc.strerror or exc})", op="cameras.save") from exc
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return Metrics({"n_cameras": len(cameras), "width": cameras.width, "height": cameras.height},
                   provenance={"path": str(out.resolve()), "files": files})
