"""Extraction: Gaussians -> triangle mesh (TSDF fusion, screened Poisson, surfels, opacity level set,
ball pivoting)."""

from . import levelset, pivoting, poisson, surfels, tsdf  # noqa: F401  (importing registers the ops)
