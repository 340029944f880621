"""Extraction: Gaussians -> triangle mesh (TSDF fusion, screened Poisson, surfels, opacity level set,
ball pivoting, Delaunay tetrahedra + opacity field, DMTet)."""

from .._native import pymeshlab as _pymeshlab, warp as _warp

_warp()
_pymeshlab()

from . import delaunay, dmtet, levelset, pivoting, poisson, surfels, tsdf  # noqa: F401  (importing registers the ops)
from . import marching_cubes  # noqa: F401,E402  (extract.marching_cubes, issue 22)
