"""Artifacts: the typed values that flow along graph edges, each saved in a format other tools open.

One module per artifact type, its file format beside it (docs/architecture.md):

- ``artifact``: the ``Artifact`` base, the registry of kinds, digests, deterministic JSON / NPZ writers
- ``frames``: world frames, camera axes (OpenCV / OpenGL), rigid inverses, wxyz quaternions
- ``sh``: spherical-harmonics constants and layout
- ``mesh`` (Mesh, PLY), ``samples`` (SurfaceSamples, PLY), ``gaussians`` (Gaussians, INRIA 3DGS PLY),
  ``cameras`` (Cameras, transforms.json + COLMAP text), ``renderset`` (RenderSet, NPZ + PNG),
  ``volume`` (Volume, NPZ), ``primitives`` (Primitives, JSON), ``metrics`` (Metrics, JSON; PSNR),
  ``report`` (Report, HTML + PNG), ``cad`` (CadModel and BRep, STEP)

``from splatbridge.artifacts import Mesh`` works for every type: the names below are imported on first
use (all type modules at once), so importing the package, as the engine does, loads the base only.
"""

from __future__ import annotations

import sys

from .artifact import ARTIFACT_TYPES, Artifact, digest_files, load_npz, read_json, register_artifact, save_npz, write_json

# public name -> the module that defines it
_EXPORTS = {
    "Mesh": "mesh", "SURFACE_TYPES": "mesh",
    "SurfaceSamples": "samples",
    "Gaussians": "gaussians", "read_gaussians_ply": "gaussians", "write_gaussians_ply": "gaussians",
    "SH_C0": "sh", "sh_coeffs_for_degree": "sh",
    "FRAMES": "frames",
    "Cameras": "cameras",
    "RenderSet": "renderset",
    "Volume": "volume",
    "Primitives": "primitives",
    "Metrics": "metrics", "psnr_from_mse": "metrics",
    "Report": "report",
    "CadModel": "cad", "BRep": "cad",
}
# built-in artifact kinds (the cache may load a kind before any node imported its type)
_KINDS = frozenset({"mesh", "surface_samples", "gaussians", "cameras", "render_set", "volume", "primitives",
                    "metrics", "report", "cad_model", "brep"})


def _load_types() -> None:
    # one literal import of every type module (they are light: numpy, and plyfile / PIL / OCP only inside
    # save and load), so the cache's code hasher (splatbridge/cache.py) sees each of them
    from . import (cad, cameras, frames, gaussians, mesh, metrics, primitives, renderset,  # noqa: F401
                   report, samples, sh, volume)


def __getattr__(name: str):
    where = _EXPORTS.get(name)
    if where is None:
        raise AttributeError(f"module 'splatbridge.artifacts' has no attribute {name!r}")
    _load_types()
    value = getattr(sys.modules[f"{__name__}.{where}"], name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))


def _load_kind(kind: str) -> None:
    if kind in _KINDS:
        _load_types()


ARTIFACT_TYPES.loader = _load_kind

__all__ = ["Artifact", "ARTIFACT_TYPES", "register_artifact", "digest_files", "read_json", "write_json",
           "save_npz", "load_npz", *_EXPORTS]
