"""sfm.colmap: cameras estimated from photos with pycolmap (SIFT, exhaustive or sequential matching,
incremental mapping, all on the CPU), and sfm.points: the sparse points it triangulated.

The scene is normalised (docs/photos.md): the centre is the point nearest to all optical axes (the object
an orbit looks at), the up axis (+z, frame z_up) is the mean camera up vector (-y of each OpenCV camera),
and the scale makes the mean camera-to-centre distance ``camera_distance`` (a measured rig radius in the
units you want, e.g. mm), or 1 when it is not given. Cameras are w2c with OpenCV axes (docs/conventions.md).
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import InputError, NodeError, node
from splatbridge.artifacts import Cameras, RenderSet, SurfaceSamples
from splatbridge.artifacts.colmap import ColmapCamera

log = logging.getLogger(__name__)
MIN_REGISTERED = 3


def _axes_centre(c2w: np.ndarray) -> np.ndarray:
    """Least-squares point nearest to every camera's optical axis (sum of |(I - d dᵀ)(x - c)|²)."""
    A, b = np.zeros((3, 3)), np.zeros(3)
    for m in c2w:
        c, d = m[:3, 3], m[:3, 2] / np.linalg.norm(m[:3, 2])
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ c
    if np.linalg.cond(A) > 1e8:  # parallel axes (a forward-moving capture): the mean centre instead
        return c2w[:, :3, 3].mean(0)
    return np.linalg.solve(A, b)


def normalise(w2c: np.ndarray, points: np.ndarray, camera_distance: float | None):
    """(w2c, points, similarity (s, R, t) with x_new = s R x + t) of the normalised scene."""
    c2w = np.linalg.inv(w2c)
    centre = _axes_centre(c2w)
    up = -c2w[:, :3, 1].mean(0)
    up /= np.linalg.norm(up)
    # rotation taking up to +z (Rodrigues), x axis towards the first camera's projection
    z = up
    first = c2w[0, :3, 3] - centre
    x = first - z * (first @ z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-12 else np.cross(z, [1.0, 0, 0])
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: new axes in the old frame
    dist = np.linalg.norm(c2w[:, :3, 3] - centre, axis=1).mean()
    s = (camera_distance or 1.0) / dist
    t = -s * R @ centre
    new_c2w = c2w.copy()
    new_c2w[:, :3, :3] = R @ c2w[:, :3, :3]
    new_c2w[:, :3, 3] = (s * (R @ c2w[:, :3, 3].T)).T + t
    pts = (s * (R @ points.T)).T + t if len(points) else points
    return np.linalg.inv(new_c2w), pts, (s, R, t)


@node("sfm.colmap", version="1")
def colmap(
    images: RenderSet,
    *,
    camera_model: Annotated[Literal["SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "OPENCV"], Field(
        description="one camera shared by all photos; distorted models are undistorted after mapping")] = "SIMPLE_RADIAL",
    max_features: Annotated[int, Field(ge=100, description="SIFT features per image")] = 4000,
    sequential_above: Annotated[int, Field(ge=2, description="exhaustive matching up to this many images, "
                                           "sequential (video order, overlap 10) above")] = 80,
    camera_distance: Annotated[float | None, Field(gt=0, description="mean camera-to-centre distance in the "
                                                   "output units (a measured rig radius); None: 1")] = None,
    seed: int = 0,
    threads: Annotated[int, Field(ge=1, description="CPU threads for pycolmap")] = 2,
) -> RenderSet:
    """Estimate cameras (and sparse points with colours, ``extras['sfm_points'/'sfm_colors']``) from photos.

    Returns the registered photos (undistorted when the model is) with their estimated Cameras; ``info``
    holds registered/total and the mean reprojection error (px). Fewer than 3 registered is an error that
    lists the unregistered images.
    """
    try:
        import pycolmap
    except ImportError as exc:
        raise InputError("sfm.colmap needs pycolmap (pip install pycolmap)") from exc
    from PIL import Image

    C = len(images)
    names = list(images.cameras.names) if images.cameras is not None else [f"r_{i:03d}.png" for i in range(C)]
    flat = [n.replace("/", "__") for n in names]
    if len(set(flat)) != C:
        flat = [f"{i:05d}_{n}" for i, n in enumerate(flat)]
    if C < MIN_REGISTERED:
        raise InputError(f"sfm.colmap: {C} images given; structure from motion needs at least {MIN_REGISTERED}")
    pycolmap.set_random_seed(seed)
    with tempfile.TemporaryDirectory(prefix="splatbridge-sfm-") as tmp:
        tmp = Path(tmp)
        img_dir = tmp / "images"
        img_dir.mkdir()
        raw = images.extras.get("unmasked_rgb")  # images.load keeps the uncut photo: its background has texture
        for i, n in enumerate(flat):
            u8 = raw[i] if raw is not None else np.clip(np.round(images.rgb[i] * 255), 0, 255).astype(np.uint8)
            Image.fromarray(np.asarray(u8, np.uint8)).save(img_dir / Path(n).with_suffix(".png"))
        flat = [str(Path(n).with_suffix(".png")) for n in flat]
        db = tmp / "database.db"
        ro = pycolmap.ImageReaderOptions()
        ro.camera_model = camera_model
        eo = pycolmap.FeatureExtractionOptions()
        eo.num_threads = threads
        eo.sift.max_num_features = max_features
        log.info("sfm.colmap: SIFT on %d images", C)
        pycolmap.extract_features(db, img_dir, camera_mode=pycolmap.CameraMode.SINGLE, reader_options=ro,
                                  extraction_options=eo, device=pycolmap.Device.cpu)
        mo = pycolmap.FeatureMatchingOptions()
        mo.num_threads = threads
        if C <= sequential_above:
            log.info("sfm.colmap: exhaustive matching (%d pairs)", C * (C - 1) // 2)
            pycolmap.match_exhaustive(db, matching_options=mo, device=pycolmap.Device.cpu)
        else:
            log.info("sfm.colmap: sequential matching (%d images)", C)
            pycolmap.match_sequential(db, matching_options=mo, device=pycolmap.Device.cpu)
        po = pycolmap.IncrementalPipelineOptions()
        po.num_threads = threads
        out = tmp / "sparse"
        out.mkdir()
        log.info("sfm.colmap: incremental mapping")
        recs = pycolmap.incremental_mapping(db, img_dir, out, options=po)
        rec = max(recs.values(), key=lambda r: r.num_reg_images()) if recs else None
        reg = {} if rec is None else {im.name: im for im in rec.images.values() if im.has_pose}
        missing = [names[i] for i, n in enumerate(flat) if n not in reg]
        if len(reg) < MIN_REGISTERED:
            raise NodeError(f"sfm.colmap: only {len(reg)} of {C} images registered (need {MIN_REGISTERED}); "
                            f"unregistered: {missing[:40]}{' ...' if len(missing) > 40 else ''}. Photos need "
                            f"texture and overlap (docs/photos.md)", op="sfm.colmap")
        keep = [i for i, n in enumerate(flat) if n in reg]
        w2c = np.stack([_w2c(reg[flat[i]]) for i in keep])
        pts = np.array([p.xyz for p in rec.points3D.values()], np.float64).reshape(-1, 3)
        cols = np.array([p.color for p in rec.points3D.values()], np.float64).reshape(-1, 3) / 255.0
        cam = next(iter(rec.cameras.values()))
        ccam = ColmapCamera(cam.model_name if hasattr(cam, "model_name") else str(cam.model).split(".")[-1],
                            cam.width, cam.height, list(map(float, cam.params)))
        info = {"registered": len(keep), "total": C, "unregistered": missing,
                "mean_reprojection_error_px": float(rec.compute_mean_reprojection_error()),
                "points": int(len(pts)), "camera_model": ccam.model, "camera_params": ccam.params}
    rgb = [images.rgb[i] for i in keep]
    alpha = [images.alpha[i] for i in keep]
    mask = None if images.mask is None else [images.mask[i] for i in keep]
    k = ccam.intrinsics + [ccam.width, ccam.height]
    if ccam.distorted:
        from splatbridge.nodes.images.load import _undistort

        rgb, k = _undistort(rgb, ccam, [Path(names[keep[0]])])
        # alpha and mask through the same warp (as grey images; 8-bit like the photos)
        alpha = [a[..., 0] for a in _undistort([np.repeat(a[..., None], 3, -1) for a in alpha], ccam, [Path(names[keep[0]])])[0]]
        if mask is not None:
            mask = [m[..., 0] for m in _undistort([np.repeat(m[..., None], 3, -1) for m in mask], ccam, [Path(names[keep[0]])])[0]]
    w2c, pts, (s, R, t) = normalise(w2c, pts, camera_distance)
    info["normalisation"] = {"scale": float(s), "rotation": R.tolist(), "translation": t.tolist()}
    log.info("sfm.colmap: %d/%d registered, mean reprojection error %.3f px, %d points",
             len(keep), C, info["mean_reprojection_error_px"], len(pts))
    cams = Cameras(w2c, k[0], k[1], k[2], k[3], int(k[4]), int(k[5]), [names[i] for i in keep], "z_up")
    return RenderSet(np.stack(rgb), np.stack(alpha), cameras=cams, mask=None if mask is None else np.stack(mask), info=info,
                     extras={"sfm_points": pts, "sfm_colors": cols.astype(np.float32)})


def _w2c(im) -> np.ndarray:
    cfw = im.cam_from_world() if callable(im.cam_from_world) else im.cam_from_world
    m = np.eye(4)
    m[:3, :4] = cfw.matrix()
    return m


@node("sfm.points", version="1")
def points(images: RenderSet) -> SurfaceSamples:
    """The sparse points and colours ``sfm.colmap`` triangulated, as SurfaceSamples (for gaussians.from_points);
    normals point from each point towards the mean camera centre (SfM has no normals)."""
    pts = images.extras.get("sfm_points")
    if pts is None or len(pts) == 0:
        raise InputError("sfm.points: the RenderSet has no 'sfm_points' (it must come from sfm.colmap)")
    cols = images.extras.get("sfm_colors")
    centre = images.cameras.c2w[:, :3, 3].mean(0)
    n = centre - pts
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return SurfaceSamples(pts, n, colors=cols, units="scene")
