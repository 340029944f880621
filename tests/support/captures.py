"""Synthetic photo captures from an independent renderer (VTK through pyvista, off screen).

A textured CAD-like part (an L bracket with a through hole, mm) stands on a textured turntable mat and is
photographed from N cameras on two orbit rings with known pinhole intrinsics and extrinsics. The capture is
written in the two layouts users bring:

- NeRF-synthetic: ``transforms_train.json`` / ``transforms_test.json`` (c2w, OpenGL axes,
  ``camera_angle_x``, ``file_path`` without extension as Blender writes it) and RGBA PNGs
  ``train/r_000.png`` whose alpha is the object mask (the mat is under alpha 0);
- COLMAP: ``images/r_000.png`` (RGB, mat included) and ``sparse/0/{cameras,images,points3D}.{txt,bin}``
  (w2c OpenCV axes, PINHOLE), written here by hand from the format spec, not by splatbridge;

plus ``model.ply`` (the ground-truth part, watertight, mm) and ``truth.npz`` (w2c, K, object depth and
mask per view, train/test indices). Nothing here imports splatbridge, so captures are data splatbridge did
not make (issue 20). Use from tests (``from support import captures``: tests/ is on ``sys.path`` through its
conftest.py, and tests/support is a package) and from benchmarks (``sys.path`` + ``import captures``).
``camera_errors`` scores estimated cameras against a capture's after a Sim(3) alignment (``umeyama``), the
one place tests/nodes/test_sfm.py and benchmarks/photos_sfm.py take it from.

Conventions: w2c is world->camera with OpenCV axes; pixel centres at +0.5, so the principal point of a
W x H view is (W/2, H/2); VTK's ``view_angle`` is the vertical field of view, square pixels (fx = fy).
Lighting is one world-fixed light (Lambertian, no specular), so a surface point has the same colour in
every view, as a 3DGS fit assumes.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])
TEXEL_MM = 0.4  # texture texel size on part and mat: the finest detail (4 texels) is ~2-3 px
MAT_Z = -0.05  # mm: the mat lies just under the part (no z-fighting at its base)
COLMAP_MODEL_IDS = {"SIMPLE_PINHOLE": 0, "PINHOLE": 1, "SIMPLE_RADIAL": 2, "RADIAL": 3, "OPENCV": 4}


@dataclass
class Capture:
    """What was written, with the truth to compare against.

    w2c : (C, 4, 4) float64 world->camera (OpenCV); fx, fy, cx, cy : float pixels; width, height : int
    names : image file names (``r_000.png``); train, test : indices into the views
    scene_size : float, diagonal of the object + mat bounding box (mm); object_diag : diagonal of the part
    """

    root: Path
    w2c: np.ndarray
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    names: list[str]
    train: list[int]
    test: list[int]
    mesh_path: Path
    scene_size: float
    object_diag: float
    meta: dict = field(default_factory=dict)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def centres(self) -> np.ndarray:
        """(C, 3) camera centres in the world."""
        r, t = self.w2c[:, :3, :3], self.w2c[:, :3, 3]
        return -np.einsum("cji,cj->ci", r, t)


# --------------------------------------------------------------------------------------------------
# scene


def part_mesh():
    """The ground-truth part: an L bracket 60 x 40 x 40 mm with a 14 mm through hole, base on z = 0."""
    import trimesh

    base = trimesh.creation.box((60, 40, 16))
    base.apply_translation((0, 0, 8))
    wall = trimesh.creation.box((18, 40, 40))
    wall.apply_translation((-21, 0, 20))
    hole = trimesh.creation.cylinder(radius=7, height=40, sections=48)
    hole.apply_translation((12, 0, 8))
    return trimesh.boolean.difference([trimesh.boolean.union([base, wall]), hole])


def noise_texture(size: int, seed: int, *, beta: float = 1.2, saturation: float = 1.0) -> np.ndarray:
    """(size, size, 3) uint8 tileable colour noise with a 1/f^beta spectrum (corners for SIFT at all scales)."""
    rng = np.random.default_rng(seed)
    f = np.fft.fftfreq(size)
    fr = np.sqrt(f[:, None] ** 2 + f[None, :] ** 2)
    fr[0, 0] = 1.0
    amp = fr ** -beta
    amp[fr > 0.25] = 0  # nothing finer than 4 texels: no aliasing before mipmapping
    out = []
    for _ in range(3):
        spec = amp * np.exp(2j * np.pi * rng.random((size, size)))
        ch = np.real(np.fft.ifft2(spec))
        ch = (ch - ch.mean()) / (ch.std() + 1e-12)
        out.append(ch)
    img = np.stack(out, -1)
    grey = img.mean(-1, keepdims=True)
    img = grey + saturation * (img - grey)
    img = 0.5 + 0.22 * img
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


def _triplanar_polydata(mesh, tile_mm: float):
    """pyvista PolyData of a trimesh with unshared vertices and box-projected texture coordinates
    (each triangle takes the plane its normal points along most), so no seams stretch the texture; one
    texture tile spans ``tile_mm``."""
    import pyvista as pv

    tri = mesh.vertices[mesh.faces]  # (F, 3, 3)
    n = np.abs(mesh.face_normals)
    axis = np.argmax(n, 1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # (F, 2) coordinates kept per face
    uv = np.take_along_axis(tri, np.repeat(keep[:, None, :], 3, 1), 2) / tile_mm
    pts = tri.reshape(-1, 3)
    faces = np.hstack([np.full((len(mesh.faces), 1), 3), np.arange(len(pts)).reshape(-1, 3)]).ravel()
    poly = pv.PolyData(pts, faces)
    poly.active_texture_coordinates = uv.reshape(-1, 2).astype(np.float32)
    return poly


def _texture(img: np.ndarray):
    import pyvista as pv

    tex = pv.Texture(img)
    tex.repeat = True
    tex.interpolate = True
    return tex


def orbit_w2c(n_views: int, *, radius: float, target, elevations_deg=(22.0, 42.0), seed: int = 0) -> np.ndarray:
    """(n_views, 4, 4) w2c (OpenCV) looking at ``target`` from rings at the given elevations (z up);
    azimuths evenly spaced, rings offset by half a step, a small seeded jitter in azimuth and radius."""
    rng = np.random.default_rng(seed)
    target = np.asarray(target, float)
    out = []
    rings = len(elevations_deg)
    for i in range(n_views):
        ring = i % rings
        k = i // rings
        per_ring = math.ceil(n_views / rings)
        az = 2 * math.pi * (k + 0.5 * ring) / per_ring + rng.uniform(-0.05, 0.05)
        el = math.radians(elevations_deg[ring])
        r = radius * rng.uniform(0.95, 1.05)
        c = target + r * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        z = target - c
        z /= np.linalg.norm(z)
        x = np.cross(z, [0, 0, 1.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)  # image down = world down-ish
        rot = np.stack([x, y, z])  # rows: camera axes in world
        m = np.eye(4)
        m[:3, :3] = rot
        m[:3, 3] = -rot @ c
        out.append(m)
    return np.stack(out)


# --------------------------------------------------------------------------------------------------
# rendering


def render_views(w2c: np.ndarray, fy: float, width: int, height: int, *, mesh, mat_size: float, seed: int,
                 background=(0.82, 0.84, 0.86)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render each view: (C, H, W, 3) uint8 rgb of part + mat, (C, H, W) bool object mask, (C, H, W) float32
    object depth along the optical axis (0 off the object).

    The mask and depth come from a second render with the mat hidden. Textures are not mipmapped (llvmpipe renders 10x slower with it);
    their spectra stop at 4 texels, so they do not alias at these sizes.
    """
    import pyvista as pv

    view_angle = math.degrees(2 * math.atan(0.5 * height / fy))
    pl = pv.Plotter(off_screen=True, window_size=(width, height), lighting="none")
    pl.set_background(background)
    part = _triplanar_polydata(mesh, tile_mm=512 * TEXEL_MM)
    mat_mesh = pv.Plane(center=(0, 0, MAT_Z), direction=(0, 0, 1), i_size=mat_size, j_size=mat_size)
    mat_mesh.active_texture_coordinates = (mat_mesh.active_texture_coordinates * (mat_size / (1024 * TEXEL_MM))).astype(np.float32)
    pl.add_mesh(part, texture=_texture(noise_texture(512, seed + 1)), ambient=0.45, diffuse=0.55)
    a_mat = pl.add_mesh(mat_mesh, texture=_texture(noise_texture(1024, seed + 2, beta=1.0, saturation=0.6)),
                ambient=0.45, diffuse=0.55)
    pl.add_light(pv.Light(position=(120, -80, 200), focal_point=(0, 0, 0), light_type="scene light"))
    pl.screenshot(return_img=True)  # the first render, before the camera is set
    cam = pl.camera
    rgbs, masks, depths = [], [], []
    for m in w2c:
        rot, t = m[:3, :3], m[:3, 3]
        c = -rot.T @ t
        cam.position = tuple(c)
        cam.focal_point = tuple(c + rot[2] * 100.0)
        cam.up = tuple(-rot[1])
        cam.view_angle = view_angle
        cam.clipping_range = (10.0, 1000.0)
        a_mat.visibility = True
        pl.render()
        rgbs.append(pl.screenshot(return_img=True)[..., :3].copy())
        a_mat.visibility = False
        pl.render()
        z = -pl.get_image_depth(fill_value=np.nan, reset_camera_clipping_range=False)
        mask = np.isfinite(z)
        masks.append(mask)
        depths.append(np.where(mask, np.nan_to_num(z), 0).astype(np.float32))
    pl.close()
    return np.stack(rgbs), np.stack(masks), np.stack(depths)


# --------------------------------------------------------------------------------------------------
# layouts


def _qvec(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (independent of splatbridge.frames)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(r).as_quat()
    q = np.array([w, x, y, z])
    return -q if w < 0 else q


def write_nerf(root: Path, cap: Capture, rgb: np.ndarray, mask: np.ndarray, *, with_ext: bool = False) -> None:
    from PIL import Image

    angle_x = 2 * math.atan(0.5 * cap.width / cap.fx)
    for split, idx in (("train", cap.train), ("test", cap.test)):
        (root / split).mkdir(parents=True, exist_ok=True)
        frames = []
        for i in idx:
            stem = Path(cap.names[i]).stem
            rgba = np.concatenate([rgb[i], (mask[i] * 255).astype(np.uint8)[..., None]], -1)
            Image.fromarray(rgba, "RGBA").save(root / split / f"{stem}.png")
            c2w_gl = np.linalg.inv(cap.w2c[i]) @ GL_FROM_CV
            frames.append({"file_path": f"./{split}/{stem}" + (".png" if with_ext else ""),
                           "rotation": 0.0, "transform_matrix": c2w_gl.tolist()})
        (root / f"transforms_{split}.json").write_text(json.dumps({"camera_angle_x": angle_x, "frames": frames}, indent=1))


def write_colmap(root: Path, cap: Capture, rgb: np.ndarray, points: np.ndarray, colours: np.ndarray) -> None:
    """``images/`` (RGB PNG) and ``sparse/0`` in text and binary, one PINHOLE camera, no 2D tracks."""
    from PIL import Image

    (root / "images").mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(cap.names):
        Image.fromarray(rgb[i], "RGB").save(root / "images" / name)
    sp = root / "sparse" / "0"
    sp.mkdir(parents=True, exist_ok=True)
    params = [cap.fx, cap.fy, cap.cx, cap.cy]
    (sp / "cameras.txt").write_text("# Camera list with one line of data per camera:\n"
                                    "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n# Number of cameras: 1\n"
                                    f"1 PINHOLE {cap.width} {cap.height} " + " ".join(repr(float(p)) for p in params) + "\n")
    lines = ["# Image list with two lines of data per image:", "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
             "#   POINTS2D[] as (X, Y, POINT3D_ID)", f"# Number of images: {len(cap.names)}"]
    qts = []
    for i, name in enumerate(cap.names):
        q, t = _qvec(cap.w2c[i, :3, :3]), cap.w2c[i, :3, 3]
        qts.append((q, t))
        lines.append(f"{i + 1} " + " ".join(repr(float(v)) for v in [*q, *t]) + f" 1 {name}")
        lines.append("")
    (sp / "images.txt").write_text("\n".join(lines) + "\n")
    pl = ["# 3D point list with one line of data per point:",
          "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)"]
    pl += [f"{j + 1} {p[0]!r} {p[1]!r} {p[2]!r} {c[0]} {c[1]} {c[2]} 0.0"
           for j, (p, c) in enumerate(zip(points.tolist(), colours.tolist()))]
    (sp / "points3D.txt").write_text("\n".join(pl) + "\n")
    # binary: little-endian, as COLMAP's src/colmap/scene/reconstruction_io.cc
    with open(sp / "cameras.bin", "wb") as f:
        f.write(struct.pack("<Q", 1))
        f.write(struct.pack("<iiQQ", 1, COLMAP_MODEL_IDS["PINHOLE"], cap.width, cap.height))
        f.write(struct.pack("<4d", *params))
    with open(sp / "images.bin", "wb") as f:
        f.write(struct.pack("<Q", len(cap.names)))
        for i, name in enumerate(cap.names):
            q, t = qts[i]
            f.write(struct.pack("<i7di", i + 1, *q, *t, 1))
            f.write(name.encode() + b"\0")
            f.write(struct.pack("<Q", 0))
    with open(sp / "points3D.bin", "wb") as f:
        f.write(struct.pack("<Q", len(points)))
        for j, (p, c) in enumerate(zip(points, colours)):
            f.write(struct.pack("<Q3d3BdQ", j + 1, *map(float, p), *map(int, c), 0.0, 0))


def make_capture(root, *, n_views: int = 24, width: int = 320, height: int = 240, fov_y_deg: float = 40.0,
                 radius: float = 190.0, test_every: int = 8, seed: int = 0, mat_size: float = 200.0,
                 with_ext: bool = False) -> Capture:
    """Render and write a capture under ``root`` (``root/nerf`` and ``root/colmap``); returns the truth.

    n_views : cameras on two rings (22° and 42° elevation) around the part's centre; radius in mm
    test_every : every k-th view goes to transforms_test.json (NeRF layout), the rest to train
    with_ext : NeRF ``file_path`` with ``.png`` (Blender writes it without)
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    mesh = part_mesh()
    fy = 0.5 * height / math.tan(math.radians(fov_y_deg) / 2)
    target = np.array([0.0, 0.0, 15.0])
    w2c = orbit_w2c(n_views, radius=radius, target=target, seed=seed)
    rgb, mask, depth = render_views(w2c, fy, width, height, mesh=mesh, mat_size=mat_size, seed=seed)
    names = [f"r_{i:03d}.png" for i in range(n_views)]
    test = [i for i in range(n_views) if test_every and i % test_every == 0]
    train = [i for i in range(n_views) if i not in test]
    lo = np.minimum(mesh.bounds[0], [-mat_size / 2, -mat_size / 2, 0])
    hi = np.maximum(mesh.bounds[1], [mat_size / 2, mat_size / 2, 0])
    cap = Capture(root, w2c, fy, fy, width / 2, height / 2, width, height, names, train, test, root / "model.ply",
                  float(np.linalg.norm(hi - lo)), float(np.linalg.norm(mesh.bounds[1] - mesh.bounds[0])),
                  {"seed": seed, "fov_y_deg": fov_y_deg, "radius": radius})
    mesh.export(root / "model.ply")
    write_nerf(root / "nerf", cap, rgb, mask, with_ext=with_ext)
    rng = np.random.default_rng(seed)
    pts, _ = __import__("trimesh").sample.sample_surface(mesh, 500, seed=seed)
    write_colmap(root / "colmap", cap, rgb, np.asarray(pts), rng.integers(0, 256, (len(pts), 3)))
    np.savez_compressed(root / "truth.npz", w2c=w2c, K=cap.K, mask=mask, depth=depth, train=train, test=test)
    return cap


# --------------------------------------------------------------------------------------------------
# scoring estimated cameras


def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """s, R, t minimising |s R src + t - dst|² over (N, 3) point sets (Umeyama 1991, with the reflection fix)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    U, S, Vt = np.linalg.svd(b.T @ a / len(src))
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt))
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / (a ** 2).sum(1).mean())
    return s, R, mu_d - s * R @ mu_s


@dataclass
class CameraErrors:
    """Estimated cameras against a capture's true ones after the Sim(3) that maps the estimated camera
    centres onto the true ones (x_true ≈ s R x_est + t).

    idx : index into ``cap.names`` of each estimated camera; rot_deg : (C,) rotation error, degrees;
    pos : (C,) camera-centre error after the alignment, mm; pos_rel : pos / ``cap.scene_size``
    """

    idx: list[int]
    s: float
    R: np.ndarray
    t: np.ndarray
    rot_deg: np.ndarray
    pos: np.ndarray
    pos_rel: np.ndarray

    def to_true(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points of the estimated frame mapped into the capture's frame."""
        return (self.s * (self.R @ np.asarray(points, np.float64).T)).T + self.t


def view_index(cap: "Capture", names) -> list[int]:
    """Index into ``cap.names`` of image names as loaders write them (``r_003.png``, ``train/r_003``)."""
    stems = [Path(n).stem for n in cap.names]
    return [stems.index(Path(n).stem) for n in names]


def camera_errors(cap: "Capture", c2w: np.ndarray, names) -> CameraErrors:
    """Score (C, 4, 4) estimated camera-to-world matrices (OpenCV axes) named ``names`` against ``cap``."""
    idx = view_index(cap, names)
    est, true = np.asarray(c2w, np.float64), np.linalg.inv(cap.w2c[idx])
    s, R, t = umeyama(est[:, :3, 3], true[:, :3, 3])
    pos = np.linalg.norm((s * (R @ est[:, :3, 3].T)).T + t - true[:, :3, 3], axis=1)
    cos = [(np.trace(true[i, :3, :3].T @ R @ est[i, :3, :3]) - 1) / 2 for i in range(len(idx))]
    rot = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return CameraErrors(idx, s, R, t, rot, pos, pos / cap.scene_size)


if __name__ == "__main__":  # python tests/support/captures.py OUT [n_views] : writes a capture to look at
    import sys
    import time

    t0 = time.perf_counter()
    c = make_capture(sys.argv[1], n_views=int(sys.argv[2]) if len(sys.argv) > 2 else 24)
    print(f"{len(c.names)} views {c.width}x{c.height} in {time.perf_counter() - t0:.1f} s -> {c.root}")


def session_capture(tmp_path_factory, **kw) -> Capture:
    """``make_capture(**kw)`` once per test session (and per xdist worker): cached by its arguments under
    the session's base temp folder, so test files sharing a capture render it once."""
    key = "capture_" + "_".join(f"{k}-{v}" for k, v in sorted(kw.items()))
    if key not in _SESSION:
        _SESSION[key] = make_capture(tmp_path_factory.getbasetemp() / key, **kw)
    return _SESSION[key]


_SESSION: dict[str, Capture] = {}
