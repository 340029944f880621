"""Structure from motion: cameras and sparse points estimated from photos with pycolmap (sfm.colmap,
sfm.points in colmap.py). Importing this package registers the ops (docs/photos.md)."""

from . import colmap  # noqa: F401  (importing registers sfm.colmap, sfm.points)
