"""Captured image sets in: NeRF-synthetic and COLMAP layouts read into a RenderSet with its Cameras."""
