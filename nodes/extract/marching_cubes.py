"""extract.marching_cubes: Volume (SDF, TSDF or density grid) -> triangle Mesh at a chosen resolution."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from splatbridge import InputError, NodeError, node
from splatbridge.artifacts import Mesh, Volume

from .components import keep_largest

# quantities whose values fall outwards (negative inside); density-like ones rise inwards
_SIGNED_DISTANCE = ("sdf", "tsdf")


def _resample(values: np.ndarray, voxel: float, resolution: int) -> tuple[np.ndarray, float]:
    """Trilinear resampling so the longest side has ``resolution`` samples; the grid keeps its corner
    samples (same extent), voxel size becomes extent / (resolution - 1)."""
    from scipy.ndimage import map_coordinates

    shape = np.asarray(values.shape)
    extent = (shape - 1) * voxel
    new_voxel = float(extent.max() / (resolution - 1))
    new_shape = np.maximum(np.floor(extent / new_voxel + 1e-9).astype(int) + 1, 2)
    axes = [np.arange(n) * new_voxel / voxel for n in new_shape]
    grid = np.meshgrid(*axes, indexing="ij")
    out = map_coordinates(values.astype(np.float32), grid, order=1, mode="nearest")
    return out.astype(np.float32), new_voxel


@node("extract.marching_cubes", version="1", requires=("scikit-image", "scipy"))
def marching_cubes(
    volume: Volume,
    *,
    level: Annotated[float | None, Field(description="iso value; None = 0 for sdf/tsdf, 0.5 x max for other quantities")] = None,
    resolution: Annotated[int | None, Field(ge=8, le=2048, description="resample the grid (trilinear) to this many samples along its longest side; None = the volume's own grid")] = None,
    keep_components: Annotated[int, Field(ge=0, description="keep this many largest connected components; 0 = all")] = 0,
    units: Annotated[str, Field(description="units of the output mesh (a Volume does not carry them)")] = "mm",
    frame: Annotated[str, Field(description="world frame of the output mesh")] = "z_up",
) -> Mesh:
    """Marching cubes (scikit-image, Lewiner) on the volume's samples; faces counter-clockwise seen from
    outside (outside = larger values for sdf/tsdf, smaller for density). Vertices in world units:
    ``origin + index * voxel_size``.
    """
    from skimage.measure import marching_cubes as _mc

    op = "extract.marching_cubes"
    values = np.asarray(volume.values, np.float32)
    if values.ndim != 3 or min(values.shape) < 2:
        raise InputError(f"{op}: volume values must be a 3-D grid with >= 2 samples a side, got shape {values.shape}")
    finite = np.isfinite(values)
    if not finite.all():
        raise InputError(f"{op}: volume has {int((~finite).sum())} NaN/inf values")
    voxel = float(volume.voxel_size)
    if resolution is not None and resolution != max(values.shape):
        values, voxel = _resample(values, voxel, resolution)
    signed = volume.quantity in _SIGNED_DISTANCE
    lvl = (0.0 if signed else 0.5 * float(values.max())) if level is None else float(level)
    if not (values.min() < lvl < values.max()):
        raise NodeError(f"{op}: no zero crossing: level {lvl:.4g} outside the volume's range "
                        f"[{values.min():.4g}, {values.max():.4g}] (quantity '{volume.quantity}')")
    V, F, _, _ = _mc(values, lvl, spacing=(voxel,) * 3, allow_degenerate=False)
    V = V.astype(np.float64) + np.asarray(volume.origin, np.float64)
    F = F.astype(np.int64)
    # orientation: skimage winds faces by the gradient's direction, which differs between sdf (rises
    # outwards) and density (falls outwards); counter-clockwise from outside = positive enclosed volume
    centred = V - V.mean(0)
    signed_volume = np.einsum("ij,ij->i", centred[F[:, 0]], np.cross(centred[F[:, 1]], centred[F[:, 2]])).sum() / 6.0
    if signed_volume < 0:
        F = F[:, ::-1].copy()
    if keep_components:
        V, F = keep_largest(V, F, keep_components)
    if len(F) == 0:
        raise NodeError(f"{op}: marching cubes produced no faces at level {lvl:.4g}")
    return Mesh(V, F, units=units, frame=frame)
