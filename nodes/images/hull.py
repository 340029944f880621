"""images.crop_to_hull: drop mesh surface outside the visual hull of a capture's masks.

A surface extracted from Gaussians fitted to photos (``extract.tsdf``) carries extra surface where the
object is not: background floaters, and the skirt TSDF fusion leaves where depth maps of semi-transparent
Gaussians overshoot the silhouette. The masks say where the object can be: a point whose projection falls
outside the (slightly dilated) mask of any view that sees it is not on the object (the visual hull,
Laurentini 1994). Faces with such a vertex are removed; optionally only the largest components are kept
(off by default: a well-fitted surface can split into large pieces, and keeping one loses real surface).
Optionally the surface under a known support plane (``floor``) is moved onto it.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import InputError, node
from splatbridge.artifacts import Mesh, RenderSet

MASK_INSIDE = 0.5  # a pixel is inside the object when its mask >= this (as gaussians.from_masks)
# floor="sfm": the support plane is the densest height band of the SfM points (a textured mat under the part
# carries most of them: 80 % on the benchmark captures), band = this fraction of the points' horizontal extent
PLANE_BAND = 0.01
PLANE_MIN_SHARE = 0.2  # ... holding at least this share of the points, else there is no plane to trust
PLANE_MAX_BELOW = 0.05  # ... and with at most this share below it (the top of a large part is no support plane)


def support_plane(points: np.ndarray, op: str = "images.crop_to_hull") -> float:
    """Height (z, the frame's up) of the support plane under a capture: the median z of the points in the
    most populated height band (``PLANE_BAND`` x their horizontal extent), sfm.colmap's frame being z up."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if len(p) < 10:
        raise InputError(f"{op}: floor='sfm' needs SfM points; got {len(p)}")
    z = p[:, 2]
    band = max(PLANE_BAND * float(np.ptp(p[:, :2], axis=0).max()), 1e-12)
    h, edges = np.histogram(z, bins=max(1, int(np.ceil(np.ptp(z) / band))))
    k = int(np.argmax(h))
    inl = np.abs(z - 0.5 * (edges[k] + edges[k + 1])) <= band
    below = (z < 0.5 * (edges[k] + edges[k + 1]) - band).mean()
    if inl.sum() < PLANE_MIN_SHARE * len(z) or below > PLANE_MAX_BELOW:
        raise InputError(f"{op}: floor='sfm' found no support plane in the {len(z)} SfM points (the densest "
                         f"height band holds {int(inl.sum())}, {100 * below:.0f} % lie below it); photograph the part "
                         "on a textured mat, or give floor as a number")
    return float(np.median(z[inl]))


def _dilated_masks(masks: np.ndarray, px: float) -> np.ndarray:
    """(C, H, W) bool: mask >= MASK_INSIDE, grown by ``px`` pixels (Euclidean distance transform)."""
    inside = masks >= MASK_INSIDE
    if px <= 0:
        return inside
    from scipy.ndimage import distance_transform_edt

    return np.stack([distance_transform_edt(~m) <= px for m in inside])


def outside_hull(points: np.ndarray, images: RenderSet, dilate_px: float, min_views: int = 1) -> np.ndarray:
    """(N,) bool: the point projects outside the dilated mask in at least ``min_views`` views that see it."""
    cams = images.cameras
    masks = images.mask if getattr(images, "mask", None) is not None else images.alpha
    inside = _dilated_masks(np.asarray(masks), dilate_px)
    H, W = inside.shape[1:]
    sx, sy = W / cams.width, H / cams.height  # masks may be stored at another size than the cameras
    votes = np.zeros(len(points), np.int32)
    for i in range(len(cams)):
        pc = points @ cams.w2c[i, :3, :3].T + cams.w2c[i, :3, 3]
        z = pc[:, 2]
        zs = np.where(z > 1e-12, z, 1.0)
        u = (cams.fx[i] * pc[:, 0] / zs + cams.cx[i]) * sx
        v = (cams.fy[i] * pc[:, 1] / zs + cams.cy[i]) * sy
        ui, vi = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        vis = (z > 0) & (ui >= 0) & (ui < W) & (vi >= 0) & (vi < H)
        out = np.zeros(len(points), bool)
        out[vis] = ~inside[i][vi[vis], ui[vis]]
        votes += out
    return votes >= min_views


def crop_faces(mesh: Mesh, keep: np.ndarray) -> Mesh:
    """The mesh restricted to faces ``keep`` (bool (F,)): unreferenced vertices dropped, per-face part /
    CAD ids and per-vertex normals / colours / uvs carried along, metadata kept."""
    F = mesh.faces[keep]
    used = np.unique(F)
    remap = np.full(len(mesh.vertices), -1, np.int64)
    remap[used] = np.arange(len(used))
    per_vertex = {n: getattr(mesh, n)[used] for n in ("vertex_normals", "vertex_colors", "vertex_uvs")
                  if getattr(mesh, n, None) is not None}
    per_face = {n: getattr(mesh, n)[keep] for n in ("face_part", "face_cad_id") if getattr(mesh, n, None) is not None}
    return dataclasses.replace(mesh, vertices=mesh.vertices[used], faces=remap[F], **per_vertex, **per_face)


@node("images.crop_to_hull", version="3")
def crop_to_hull(
    mesh: Mesh,
    images: RenderSet,
    *,
    dilate_px: Annotated[float, Field(ge=0, le=64, description="grow each mask by this many pixels first "
                                      "(silhouette anti-aliasing, camera error)")] = 2.0,
    min_views: Annotated[int, Field(ge=1, description="a vertex goes when it falls outside the mask in at "
                                    "least this many views (1 = the visual hull)")] = 1,
    keep_components: Annotated[int, Field(ge=0, description="then keep this many largest connected "
                                          "components; 0 = all (photos_to_cad drops small ones by area next)")] = 0,
    floor: Annotated[float | Literal["sfm", "auto"] | None, Field(description="height (+z, scene units) of the "
                                         "plane the object stands on, e.g. a turntable: vertices below it are moved onto "
                                         "it, so the never-seen bottom closes flat there; 'sfm' = the mat plane of the SfM "
                                         "points (images from sfm.colmap; an error without one); 'auto' = that plane when "
                                         "the images carry SfM points and they show one, else none; None = no plane")] = None,
) -> Mesh:
    """Remove the faces of ``mesh`` with a vertex outside the visual hull of ``images``' masks
    (RenderSet.mask, else alpha, >= 0.5, dilated by ``dilate_px``) seen by ``images.cameras``; then keep
    the ``keep_components`` largest components. The mesh and the cameras must share a frame.

    Cameras above a support plane cannot carve what lies under the object: the hull there is a keel below
    the plane. Given ``floor`` (the plane's height, from the capture rig or the SfM points of the mat),
    vertices under it are moved up onto it, closing the unseen bottom flat."""
    op = "images.crop_to_hull"
    if images.cameras is None:
        raise InputError(f"{op}: 'images' carries no cameras; give a RenderSet from images.load or sfm.colmap")
    if len(images) != len(images.cameras):
        raise InputError(f"{op}: 'images' has {len(images)} views but its cameras {len(images.cameras)}")
    if len(mesh.faces) == 0:
        raise InputError(f"{op}: 'mesh' has no faces")
    if floor in ("sfm", "auto"):
        pts = images.extras.get("sfm_points") if images.extras else None
        if pts is None and floor == "sfm":
            raise InputError(f"{op}: floor='sfm' needs 'images' from sfm.colmap (extras['sfm_points']); these "
                             "images carry no SfM points: give floor as a number, 'auto' or null")
        if pts is None:
            floor = None
        elif floor == "sfm":
            floor = support_plane(pts, op)
        else:
            try:
                floor = support_plane(pts, op)
            except InputError:
                floor = None
    out = outside_hull(np.asarray(mesh.vertices, np.float64), images, dilate_px, min_views)
    keep = ~out[mesh.faces].any(axis=1)
    if not keep.any():
        raise InputError(f"{op}: every face of the mesh lies outside the masks' visual hull "
                         f"({len(images)} views, dilate_px={dilate_px}); check that mesh and cameras share a frame")
    m = crop_faces(mesh, keep)
    if floor is not None:
        V = m.vertices.copy()
        V[:, 2] = np.maximum(V[:, 2], floor)
        m = dataclasses.replace(m, vertices=V)
    if keep_components:
        from splatbridge.nodes.extract.components import face_components

        lab = face_components(m.faces, len(m.vertices))
        _, inv, counts = np.unique(lab, return_inverse=True, return_counts=True)
        if len(counts) > keep_components:
            top = np.argsort(-counts, kind="stable")[:keep_components]
            m = crop_faces(m, np.isin(inv, top))
    return m
