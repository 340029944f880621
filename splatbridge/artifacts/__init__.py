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
use, so importing the package (as the engine does) loads the base only.
"""

from __future__ import annotations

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
# built-in artifact kind -> its module (the cache may load a kind before any node imported its type)
_KINDS = {
    "mesh": "mesh", "surface_samples": "samples", "gaussians": "gaussians", "cameras": "cameras",
    "render_set": "renderset", "volume": "volume", "primitives": "primitives", "metrics": "metrics",
    "report": "report", "cad_model": "cad", "brep": "cad",
}


def _module(name: str):
    # one literal import per module, so the cache's code hasher (splatbridge/cache.py) can follow them
    if name == "mesh":
        from . import mesh as m
    elif name == "samples":
        from . import samples as m
    elif name == "gaussians":
        from . import gaussians as m
    elif name == "sh":
        from . import sh as m
    elif name == "frames":
        from . import frames as m
    elif name == "cameras":
        from . import cameras as m
    elif name == "renderset":
        from . import renderset as m
    elif name == "volume":
        from . import volume as m
    elif name == "primitives":
        from . import primitives as m
    elif name == "metrics":
        from . import metrics as m
    elif name == "report":
        from . import report as m
    elif name == "cad":
        from . import cad as m
    else:  # pragma: no cover - _EXPORTS / _KINDS name only the modules above
        raise ImportError(f"splatbridge.artifacts has no module {name!r}")
    return m


def __getattr__(name: str):
    where = _EXPORTS.get(name)
    if where is None:
        raise AttributeError(f"module 'splatbridge.artifacts' has no attribute {name!r}")
    value = getattr(_module(where), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))


def _load_kind(kind: str) -> None:
    if kind in _KINDS:
        _module(_KINDS[kind])


ARTIFACT_TYPES.loader = _load_kind

__all__ = ["Artifact", "ARTIFACT_TYPES", "register_artifact", "digest_files", "read_json", "write_json",
           "save_npz", "load_npz", *_EXPORTS]
