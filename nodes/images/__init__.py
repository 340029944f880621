"""Captured image sets in: NeRF-synthetic and COLMAP layouts read into a RenderSet with its Cameras
(images.load, load.py). Importing this package registers the op (docs/photos.md)."""

from . import load  # noqa: F401  (importing registers images.load)
from . import hull  # noqa: F401,E402  (images.crop_to_hull)
