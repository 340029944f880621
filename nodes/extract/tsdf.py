"""extract.tsdf: Gaussians -> depth maps (rasteriser) -> sparse TSDF (Warp) -> marching cubes -> Mesh."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import InputError, node
from splatbridge.artifacts import Cameras, Gaussians, Mesh

from . import fusion
from .components import keep_largest
from .views import check_gaussians, mesh_from, opacities, render_maps, scene_box, shortest_axes

DEFAULT_VOXEL_FRACTION = 0.004  # 2DGS: voxel 0.004 of a unit-scaled scene; here of the scene-box diagonal
# Depth maps at 2x the cameras' resolution, ray-disk (surfel) depth: on the tuning parts of
# benchmarks/extract_defaults.py (issue 18) this took the point-to-surface Chamfer from 0.29-0.34 % of the
# diagonal (3dgs, 1x) to 0.09-0.14 % (3dgs at 2x: 0.16-0.18 %; surfel at 1x: 0.31-0.40 %, coverage gaps).
DEFAULT_RENDER_SCALE = 2.0
# fill_unseen: a Gaussian is unseen when no depth map holds a sample within the truncation distance of its
# centre; unseen Gaussians with opacity >= this are integrated as oriented points (their own disks).
UNSEEN_MIN_OPACITY = 0.5
UNSEEN_DISK_SIGMAS = 2.0  # an unseen Gaussian's disk reaches this many tangent σ (at least 1.5 voxels)


def voxel_size_for(lo: np.ndarray, hi: np.ndarray, voxel_size: float | None, resolution: int | None, op: str) -> float:
    """Scale-aware voxel: explicit size, or longest box side / resolution, or 0.004 x box diagonal."""
    if voxel_size is not None and resolution is not None:
        raise InputError(f"{op}: give voxel_size or resolution, not both (got {voxel_size} and {resolution})")
    if voxel_size is not None:
        return float(voxel_size)
    ext = np.asarray(hi) - np.asarray(lo)
    if resolution is not None:
        return float(ext.max() / resolution)
    return float(DEFAULT_VOXEL_FRACTION * np.linalg.norm(ext))


def unseen_disks(gaussians: Gaussians, depth, alpha, w2c, intrinsics, *, trunc: float, voxel: float,
                 alpha_min: float, max_views: int = 0, tol: float | None = None,
                 min_opacity: float = UNSEEN_MIN_OPACITY) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, normals, radii) of the Gaussians with opacity >= ``min_opacity`` that at most ``max_views``
    depth maps observe (a sample within ``tol``, default the truncation, of the centre's camera z: ``fusion.
    observed_counts``). normal = the Gaussian's shortest axis as its rotation orients it (gaussians.
    from_samples: the sample's outward normal; fitting rotates it continuously); radius = 2 tangent σ."""
    keep = np.flatnonzero(opacities(gaussians) >= min_opacity)
    tol = trunc if tol is None else tol
    counts = fusion.observed_counts(gaussians.means[keep], depth, alpha, w2c, intrinsics, tol, alpha_min)
    un = keep[counts <= max_views]
    if not len(un):
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    n = shortest_axes(gaussians)[0][un]
    s = np.sort(np.exp(gaussians.log_scales[un].astype(np.float64)), axis=1)
    r = np.maximum(UNSEEN_DISK_SIGMAS * s[:, 1], 1.5 * voxel)
    return gaussians.means[un].astype(np.float64), n, r


def fuse_to_mesh(depth, alpha, w2c, intrinsics, lo, hi, *, voxel: float, sdf_trunc_voxels: float,
                 depth_trunc: float | None, alpha_min: float, keep_components: int, threads: int = 2,
                 disks: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                 free_space_voxels: float | None = None, disk_sdf: str = "disks", disk_weight: float = 1.0,
                 disk_band: float | None = None):
    """Integrate (+ oriented ``disks`` no view saw, ``disk_sdf`` "disks": ``fusion.integrate_points``,
    "nearest": ``fusion.integrate_nearest``, with weight ``disk_weight`` and band ``disk_band`` scene units)
    + marching cubes + keep the largest components; returns (V, F, BrickVolume)."""
    vol = fusion.integrate(depth, w2c, intrinsics, bbox_min=lo, bbox_max=hi, voxel_size=voxel, alphas=alpha,
                           sdf_trunc_voxels=sdf_trunc_voxels,
                           depth_trunc=float("inf") if depth_trunc is None else depth_trunc,
                           alpha_min=alpha_min, threads=threads, free_space_voxels=free_space_voxels)
    if disks is not None and len(disks[0]):
        if disk_sdf == "nearest":
            vol = fusion.integrate_nearest(vol, *disks, band=disk_band, weights=disk_weight)
        else:
            vol = fusion.integrate_points(vol, *disks, band=disk_band, weights=disk_weight)
    V, F = fusion.extract_surface(vol)
    V, F = keep_largest(V, F, keep_components)
    return V, F, vol


@node("extract.tsdf", version="6", requires=("warp-lang", "scikit-image"))
def tsdf(
    gaussians: Gaussians,
    cameras: Cameras,
    *,
    voxel_size: Annotated[float | None, Field(gt=0, description="voxel edge, scene units; None = from resolution or 0.004 x scene diagonal")] = None,
    resolution: Annotated[int | None, Field(ge=8, le=4096, description="voxels along the longest scene-box side (alternative to voxel_size)")] = None,
    sdf_trunc_voxels: Annotated[float, Field(gt=0, lt=8, description="truncation distance in voxels (2DGS: 5)")] = 5.0,
    depth_trunc: Annotated[float | None, Field(gt=0, description="ignore depth beyond this camera z, scene units; None = no limit")] = None,
    depth: Literal["median", "expected"] = "median",
    mode: Annotated[Literal["3dgs", "surfel"], Field(description="rasteriser mode for the depth maps: 3dgs = "
                                                   "Gaussian-centre z; surfel = ray-disk intersection z")] = "surfel",
    render_scale: Annotated[float, Field(gt=0, le=8, description="render the depth maps at this multiple of the "
                                         "cameras' resolution (same poses, finer samples)")] = DEFAULT_RENDER_SCALE,
    alpha_min: Annotated[float, Field(ge=0, le=1, description="pixels with accumulated alpha below this are not integrated")] = 0.5,
    keep_components: Annotated[int, Field(ge=0, description="keep this many largest connected components (2DGS: 50); 0 = all")] = 50,
    fill_unseen: Annotated[bool, Field(description="integrate opaque Gaussians that no view observes as "
                                       "oriented disks (surfaces outside every camera's line of sight)")] = True,
    free_space_voxels: Annotated[float | None, Field(gt=0, description="a view marks voxels as free space at most "
                                 "this many voxels in front of its depth; None = all the way to the camera. A bound "
                                 "stops views that see through a patchy fit from carving the part's inside "
                                 "(photos_to_cad: 2)")] = None,
    unseen_views: Annotated[int, Field(ge=0, description="fill_unseen: Gaussians that at most this many depth maps "
                                       "observe count as unseen (0 = only those no view sees; the bridge: 12 of its 24, grazing views of gear flanks)")] = 0,
    seen_tol_voxels: Annotated[float | None, Field(gt=0, description="fill_unseen: a view observes a Gaussian when its "
                                                   "depth lies within this many voxels of the centre's; None = the truncation")] = None,
    unseen_min_opacity: Annotated[float, Field(ge=0, le=1, description="fill_unseen: only Gaussians at least this "
                                               "opaque become disks")] = UNSEEN_MIN_OPACITY,
    unseen_sdf: Annotated[Literal["disks", "nearest"], Field(description="fill_unseen: 'disks' = every disk covering a "
                          "voxel votes with its own plane; 'nearest' = a voxel takes the planes of its 4 nearest "
                          "disks (Hoppe 1992: no fins past sharp edges)")] = "disks",
    unseen_weight: Annotated[float, Field(gt=0, description="fill_unseen: weight of one disk's vote, in views")] = 1.0,
    unseen_band_voxels: Annotated[float | None, Field(gt=0, description="fill_unseen: disks write voxels at most this "
                                                      "many voxels off their plane; None = the truncation (a narrower "
                                                      "band keeps a disk out of gaps thinner than the truncation)")] = None,
    antialiased: Annotated[bool, Field(description="render the depth maps with the antialiased rasteriser (3dgs; "
                                       "for Gaussians fitted with fit.gaussians antialiased=true)")] = False,
) -> Mesh:
    """Render depth + alpha per camera, fuse into a sparse bricked TSDF with Warp, marching cubes at 0.

    Defaults (issue 18): median depth of the ray-disk intersection (``mode="surfel"``, no centre-depth bias
    on tilted flat Gaussians), rendered at ``render_scale=2`` x the cameras' resolution; Gaussians that no
    view observes (``fill_unseen``, e.g. the bore of a bent pipe) are added as oriented disks along their
    shortest axis, so the mesh covers what the cameras cannot see.

    The volume covers the Gaussians' box (3σ-padded) plus the truncation; only 8³ bricks near observed
    depth are allocated, so 512³ fits in memory. Faces get the part id of the nearest Gaussian.
    """
    op = "extract.tsdf"
    check_gaussians(gaussians, cameras, op)
    lo, hi = scene_box(gaussians)
    voxel = voxel_size_for(lo, hi, voxel_size, resolution, op)
    if antialiased and mode != "3dgs":
        raise InputError(f"{op}: antialiased=true applies to mode '3dgs' (the rasteriser's EWA opacity "
                         f"compensation), got mode {mode!r}")
    maps = render_maps(gaussians, cameras, depth=depth, op=op, mode=mode, scale=render_scale, antialiased=antialiased)
    disks = unseen_disks(gaussians, maps.depth, maps.alpha, maps.w2c, maps.intrinsics, trunc=sdf_trunc_voxels * voxel,
                         voxel=voxel, alpha_min=alpha_min, max_views=unseen_views,
                         tol=None if seen_tol_voxels is None else seen_tol_voxels * voxel,
                         min_opacity=unseen_min_opacity) if fill_unseen else None
    V, F, _ = fuse_to_mesh(maps.depth, maps.alpha, maps.w2c, maps.intrinsics, lo, hi, voxel=voxel,
                           sdf_trunc_voxels=sdf_trunc_voxels, depth_trunc=depth_trunc, alpha_min=alpha_min,
                           keep_components=keep_components, disks=disks, free_space_voxels=free_space_voxels,
                           disk_sdf=unseen_sdf, disk_weight=unseen_weight,
                           disk_band=None if unseen_band_voxels is None else unseen_band_voxels * voxel)
    return mesh_from(V, F, gaussians, op, f"no zero crossing in the TSDF (voxel {voxel:.4g}, "
                     f"{int((maps.alpha >= alpha_min).sum())} pixels with alpha >= {alpha_min}); "
                     "check that the cameras see the Gaussians and that alpha_min / depth_trunc are not too strict")
