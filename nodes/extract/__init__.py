"""Extraction: Gaussians -> triangle mesh (TSDF fusion, screened Poisson, surfels, opacity level set,
ball pivoting, Delaunay tetrahedra + opacity field, DMTet)."""

from . import delaunay, dmtet, levelset, pivoting, poisson, surfels, tsdf  # noqa: F401  (importing registers the ops)
