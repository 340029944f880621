"""Cameras: orbit rigs around a target (look-at, Fibonacci sphere or rings); cameras.orbit.

Conventions (docs/conventions.md): ``Cameras.w2c`` is (C, 4, 4) world->camera with OpenCV axes (x right,
y down, z forward); fx, fy, cx, cy in pixels with pixel centres at +0.5, so cx = W/2 is the image centre.
Elevation is the angle above the horizontal plane of the mesh frame (``z_up``: xy-plane, ``y_up``: zx).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import InputError, node
from splatbridge.artifacts import Cameras, Mesh

GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))  # azimuth step of the Fibonacci sphere (rad)
DEGENERATE_UP = 1e-9  # |forward x up| below this: view direction parallel to up, use the frame's e1 instead

# per frame: (e1, e2, up), right-handed, azimuth 0 looks from +e1 towards the centre
FRAME_AXES = {
    "z_up": (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0])),
    "y_up": (np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0])),
}


def look_at(eye, target, up) -> np.ndarray:
    """World->camera (4, 4) float64, OpenCV axes, camera at ``eye`` looking at ``target``, image up ~ ``up``.

    Rows of the rotation are right = forward x up, down = forward x right, forward. When forward is
    parallel to ``up`` the image up falls back to a perpendicular axis (deterministic).
    """
    eye, target, up = (np.asarray(v, np.float64) for v in (eye, target, up))
    fwd = target - eye
    n = np.linalg.norm(fwd)
    if n == 0:
        raise InputError(f"look_at: eye and target coincide at {eye.tolist()}")
    fwd = fwd / n
    right = np.cross(fwd, up)
    if np.linalg.norm(right) < DEGENERATE_UP * max(1.0, np.linalg.norm(up)):
        alt = np.eye(3)[int(np.argmin(np.abs(fwd)))]
        right = np.cross(fwd, alt)
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    m = np.eye(4)
    m[:3, :3] = np.stack([right, down, fwd])
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def orbit_directions(n_views: int, layout: str = "fibonacci", *, min_elevation_deg: float = -90.0,
                     max_elevation_deg: float = 90.0, n_rings: int = 3, azimuth_offset_deg: float = 0.0,
                     frame: str = "z_up") -> np.ndarray:
    """(n_views, 3) float64 unit vectors from the centre towards the cameras.

    fibonacci: equal-area spiral over the elevation band (sin(elevation) uniform, golden-angle azimuth);
    rings: ``n_rings`` rings at the centres of equal elevation intervals, views split as evenly as possible,
    alternate rings offset by half an azimuth step.
    """
    if frame not in FRAME_AXES:
        raise InputError(f"orbit: frame must be one of {tuple(FRAME_AXES)}, got {frame!r}")
    if not -90.0 <= min_elevation_deg <= max_elevation_deg <= 90.0:
        raise InputError(f"orbit: need -90 <= min_elevation_deg <= max_elevation_deg <= 90, "
                         f"got {min_elevation_deg}, {max_elevation_deg}")
    e1, e2, up = FRAME_AXES[frame]
    lo, hi = math.radians(min_elevation_deg), math.radians(max_elevation_deg)
    off = math.radians(azimuth_offset_deg)
    if layout == "fibonacci":
        k = np.arange(n_views) + 0.5
        s = math.sin(lo) + k / n_views * (math.sin(hi) - math.sin(lo))
        elev = np.arcsin(np.clip(s, -1.0, 1.0))
        azim = off + GOLDEN_ANGLE * np.arange(n_views)
    elif layout == "rings":
        if not 1 <= n_rings <= n_views:
            raise InputError(f"orbit: n_rings must be in [1, n_views={n_views}], got {n_rings}")
        counts = [n_views // n_rings + (1 if r < n_views % n_rings else 0) for r in range(n_rings)]
        elev_l, azim_l = [], []
        for r, c in enumerate(counts):
            e = lo + (r + 0.5) * (hi - lo) / n_rings
            stagger = 0.5 * (r % 2)
            elev_l += [e] * c
            azim_l += [off + 2 * math.pi * (j + stagger) / c for j in range(c)]
        elev, azim = np.array(elev_l), np.array(azim_l)
    else:
        raise InputError(f"orbit: layout must be 'fibonacci' or 'rings', got {layout!r}")
    ce = np.cos(elev)[:, None]
    return ce * (np.cos(azim)[:, None] * e1 + np.sin(azim)[:, None] * e2) + np.sin(elev)[:, None] * up


def orbit_cameras(center, radius: float, *, n_views: int = 24, layout: str = "fibonacci", fov_deg: float = 50.0,
                  focal_px: float | None = None, width: int = 256, height: int = 256, distance_factor: float = 1.1,
                  min_elevation_deg: float = -90.0, max_elevation_deg: float = 90.0, n_rings: int = 3,
                  azimuth_offset_deg: float = 0.0, frame: str = "z_up") -> Cameras:
    """Cameras on a sphere around ``center`` looking at it; a ball of ``radius`` fits in every view.

    center : (3,) world point; radius : > 0, scene units. fov_deg is the horizontal field of view (used
    when ``focal_px`` is None); fx = fy. The distance is ``distance_factor * radius / sin(half_fov)`` with
    half_fov the narrower half-angle, so distance_factor >= 1 keeps the whole ball inside the image.
    """
    center = np.asarray(center, np.float64).reshape(3)
    if not np.all(np.isfinite(center)):
        raise InputError(f"orbit: center must be finite, got {center.tolist()}")
    if not (radius > 0 and math.isfinite(radius)):
        raise InputError(f"orbit: radius must be a finite number > 0, got {radius}")
    if not (distance_factor > 0 and math.isfinite(distance_factor)):
        raise InputError(f"orbit: distance_factor must be a finite number > 0, got {distance_factor}")
    if n_views < 1 or width < 1 or height < 1:
        raise InputError(f"orbit: n_views, width and height must be >= 1, got {n_views}, {width}, {height}")
    if focal_px is None:
        if not 0.0 < fov_deg < 180.0:
            raise InputError(f"orbit: fov_deg must be in (0, 180), got {fov_deg}")
        focal = 0.5 * width / math.tan(0.5 * math.radians(fov_deg))
    else:
        if not focal_px > 0:
            raise InputError(f"orbit: focal_px must be > 0, got {focal_px}")
        focal = float(focal_px)
    half = math.atan(0.5 * min(width, height) / focal)
    dist = distance_factor * radius / math.sin(half)
    dirs = orbit_directions(n_views, layout, min_elevation_deg=min_elevation_deg, max_elevation_deg=max_elevation_deg,
                            n_rings=n_rings, azimuth_offset_deg=azimuth_offset_deg, frame=frame)
    up = FRAME_AXES[frame][2]
    w2c = np.stack([look_at(center + dist * d, center, up) for d in dirs])
    return Cameras(w2c, focal, focal, 0.5 * width, 0.5 * height, width, height, None, frame)


def bounding_ball(mesh: Mesh) -> tuple[np.ndarray, float]:
    """(bbox centre (3,), max vertex distance from it): a ball holding the whole mesh, centred on its bbox."""
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise InputError("cameras.orbit: target mesh is empty (no vertices or faces)")
    used = mesh.vertices[np.unique(mesh.faces)]
    center = 0.5 * (used.min(0) + used.max(0))
    radius = float(np.max(np.linalg.norm(used - center, axis=1)))
    if radius <= 0:
        raise InputError("cameras.orbit: target mesh has zero extent (all vertices coincide)")
    return center, radius


@node("cameras.orbit", version="1")
def orbit(
    target: Mesh,
    *,
    n_views: Annotated[int, Field(gt=0, description="number of cameras")] = 24,
    layout: Literal["fibonacci", "rings"] = "fibonacci",
    fov_deg: Annotated[float, Field(gt=0, lt=180, description="horizontal field of view, degrees")] = 50.0,
    focal_px: Annotated[float | None, Field(gt=0, description="focal length in pixels; overrides fov_deg")] = None,
    width: Annotated[int, Field(gt=0, le=16384, description="image width, pixels")] = 256,
    height: Annotated[int, Field(gt=0, le=16384, description="image height, pixels")] = 256,
    distance_factor: Annotated[float, Field(ge=1.0, description="camera distance / distance where the "
                                            "bounding ball just fits (>= 1 keeps the object in view)")] = 1.1,
    min_elevation_deg: Annotated[float, Field(ge=-90, le=90, description="lowest elevation above the "
                                              "horizontal plane, degrees (0 = upper hemisphere)")] = -90.0,
    max_elevation_deg: Annotated[float, Field(ge=-90, le=90, description="highest elevation, degrees")] = 90.0,
    n_rings: Annotated[int, Field(gt=0, description="rings for layout=rings")] = 3,
    azimuth_offset_deg: Annotated[float, Field(description="rotates the rig about the up axis, degrees")] = 0.0,
) -> Cameras:
    """Cameras around the target's bbox centre, looking at it, up along the mesh frame's up axis.

    The whole mesh is in every view (its bounding ball, centred on the bbox centre, fits the narrower
    field of view); the bbox centre projects to the image centre. Deterministic.
    """
    center, radius = bounding_ball(target)
    return orbit_cameras(center, radius, n_views=n_views, layout=layout, fov_deg=fov_deg, focal_px=focal_px,
                         width=width, height=height, distance_factor=distance_factor,
                         min_elevation_deg=min_elevation_deg, max_elevation_deg=max_elevation_deg, n_rings=n_rings,
                         azimuth_offset_deg=azimuth_offset_deg, frame=target.frame)
