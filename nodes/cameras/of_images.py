"""The cameras a RenderSet was rendered or photographed from, as a graph value (``cameras.of_images``):
what ``images.load`` / ``sfm.colmap`` attach to their images, handed to ops that take Cameras."""

from __future__ import annotations

from splatbridge import InputError, node
from splatbridge.artifacts import Cameras, RenderSet


@node("cameras.of_images", version="1")
def of_images(images: RenderSet) -> Cameras:
    """The Cameras stored with ``images`` (one per view, same size); an error when it carries none."""
    cams = images.cameras
    if cams is None:
        raise InputError("cameras.of_images: the RenderSet carries no cameras (render.* and images.load attach "
                         "them; give the cameras as their own input instead)")
    C, H, W = images.rgb.shape[:3]
    if len(cams) != C or (cams.width, cams.height) != (W, H):
        raise InputError(f"cameras.of_images: the RenderSet has {C} views of {W}x{H} but its cameras are "
                         f"{len(cams)} of {cams.width}x{cams.height}")
    return cams
