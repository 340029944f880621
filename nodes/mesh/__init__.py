"""Meshes: outside mesh files (mesh.load, mesh.export_glb, io.py) and analytic shapes with exact surface
labels (mesh.primitive, primitives.py). Importing this package registers the ops."""

from . import io, primitives  # noqa: F401  (importing registers the ops)
from .io import mesh_defects  # noqa: F401

__all__ = ["mesh_defects"]
