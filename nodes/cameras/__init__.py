"""Cameras: orbit rigs around a target (cameras.orbit, orbit.py) and camera files (cameras.load,
cameras.save, io.py). Importing this package registers the ops (docs/cameras.md)."""

from . import io, orbit  # noqa: F401  (importing registers the ops)
from . import of_images  # noqa: F401  (cameras.of_images)
from .orbit import FRAME_AXES, bounding_ball, look_at, orbit_cameras, orbit_directions  # noqa: F401

__all__ = ["FRAME_AXES", "bounding_ball", "look_at", "orbit_cameras", "orbit_directions"]
