"""images.load: a captured image set (NeRF-synthetic ``transforms*.json`` or COLMAP ``sparse/0`` + ``images/``)
read into a RenderSet of the photos with their Cameras.

Conventions (docs/conventions.md): Cameras are w2c with OpenCV axes, pixel centres at +0.5; downscaling by
d divides fx, fy, cx, cy by d exactly (the image is box-filtered to W/d x H/d). Alpha (RGBA PNG) becomes
``RenderSet.mask`` and ``alpha``, and rgb is composited over ``background``; images without alpha have
no mask. With alpha, ``extras['unmasked_rgb']`` (C, H, W, 3) uint8 keeps the photo's own colour under the
mask too (a capture's background texture), which ``sfm.colmap`` matches on. Layouts and capture advice: docs/photos.md.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import InputError, InputPath, node
from splatbridge.artifacts import Cameras, RenderSet
from splatbridge.artifacts.cameras import read_transforms_json
from splatbridge.artifacts.colmap import ColmapCamera, find_model, read_model

log = logging.getLogger(__name__)
_EXTS = ("", ".png", ".jpg", ".jpeg", ".JPG", ".PNG", ".JPEG")
_SPLITS = ("train", "val", "test")


# --------------------------------------------------------------------------------------------------
# image files


def _resolve(base: Path) -> Path | None:
    """The file ``base`` names, trying the extensions NeRF-synthetic leaves out (``./train/r_0``)."""
    for ext in _EXTS:
        cand = base.with_name(base.name + ext) if ext else base
        if cand.is_file():
            return cand
    return None


def _read_image(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(H, W, 3) float32 rgb in [0, 1] and (H, W) float32 alpha or None. Greyscale, palette and 16-bit
    images are converted; an EXIF orientation other than 1 is refused (the cameras refer to stored pixels)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            orient = im.getexif().get(0x0112, 1)
            if orient not in (1, None):
                raise InputError(f"{path}: EXIF orientation {orient} (the image is shown rotated or mirrored); "
                                 f"cameras refer to the stored pixels, so re-save it upright with orientation 1 "
                                 f"(e.g. PIL ImageOps.exif_transpose) and estimate the cameras on the upright "
                                 f"images")
            im.load()
            mode = im.mode
            if mode in ("I;16", "I;16B", "I;16L", "I"):
                a = np.asarray(im, np.float32)
                grey = a / (65535.0 if a.max() > 255 or mode.startswith("I;16") else 255.0)
                return np.repeat(np.clip(grey, 0, 1)[..., None], 3, -1), None
            if mode in ("RGBA", "LA", "PA") or (mode == "P" and "transparency" in im.info):
                a = np.asarray(im.convert("RGBA"), np.float32) / 255.0
                return a[..., :3], a[..., 3]
            return np.asarray(im.convert("RGB"), np.float32) / 255.0, None
    except InputError:
        raise
    except FileNotFoundError:
        raise InputError(f"{path}: image file not found") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise InputError(f"{path}: not a readable image ({exc}); expected PNG or JPEG") from None


def _downscaled_path(path: Path, root: Path, factor: int) -> Path | None:
    """``images_2/NAME`` beside ``images/NAME`` (nerfstudio / COLMAP convention) when it exists."""
    try:
        rel = path.relative_to(root)
    except ValueError:
        return None
    if not rel.parts:
        return None
    cand = root / f"{rel.parts[0]}_{factor}" / Path(*rel.parts[1:])
    return cand if cand.is_file() else None


def _box_downscale(a: np.ndarray, factor: int) -> np.ndarray:
    H, W = a.shape[:2]
    h, w = H // factor, W // factor
    a = a[: h * factor, : w * factor]
    return a.reshape(h, factor, w, factor, *a.shape[2:]).mean((1, 3))


def _load_all(files: list[Path], root: Path, size: tuple[int, int], factor: int, where: str):
    """Read every image; check each has the camera's size (before downscaling); one error lists all."""
    rgbs, alphas, problems = [], [], []
    W, H = size
    for p in files:
        small = _downscaled_path(p, root, factor) if factor > 1 else None
        rgb, alpha = _read_image(small or p)
        expect = (H // factor, W // factor) if small else (H, W)
        if rgb.shape[:2] != expect:
            problems.append(f"{small or p}: {rgb.shape[1]}x{rgb.shape[0]} pixels, but {where} declares "
                            f"{expect[1]}x{expect[0]}")
            continue
        if factor > 1 and small is None:
            rgb = _box_downscale(rgb, factor)
            alpha = None if alpha is None else _box_downscale(alpha, factor)
        rgbs.append(rgb)
        alphas.append(alpha)
    if problems:
        raise InputError(f"{where}: {len(problems)} image(s) do not match the camera size (all images of one "
                         f"camera must share its size):\n" + "\n".join(f"  - {m}" for m in problems[:12]))
    return rgbs, alphas


def _render_set(rgbs, alphas, cams: Cameras, background) -> RenderSet:
    bg = np.asarray(background, np.float32)
    has_mask = any(a is not None for a in alphas)
    masks = [np.ones(r.shape[:2], np.float32) if a is None else a for r, a in zip(rgbs, alphas)]
    rgb = np.stack([r * m[..., None] + bg * (1 - m[..., None]) for r, m in zip(rgbs, masks)])
    mask = np.stack(masks)
    extras = {}
    if has_mask:  # the photo as taken (what is under alpha 0 too): sfm.colmap matches on it, not on the cut-out
        extras["unmasked_rgb"] = np.stack([np.clip(np.round(r * 255), 0, 255).astype(np.uint8) for r in rgbs])
    return RenderSet(rgb, mask, cameras=cams, mask=mask if has_mask else None, extras=extras)


def _scale(cams: Cameras, factor: int) -> Cameras:
    if factor == 1:
        return cams
    # the box filter drops the right/bottom remainder, so pixel edges scale by exactly 1/factor
    w, h, f = cams.width // factor, cams.height // factor, 1.0 / factor
    return Cameras(cams.w2c, cams.fx * f, cams.fy * f, cams.cx * f, cams.cy * f, w, h, cams.names, cams.frame)


def _pick(n: int, split: str, test_every: int) -> list[int]:
    if split == "all" or test_every == 0:
        return list(range(n))
    test = [i for i in range(n) if i % test_every == 0]
    return test if split == "test" else [i for i in range(n) if i % test_every != 0]


# --------------------------------------------------------------------------------------------------
# layouts


def _nerf_files(root: Path, split: str) -> list[Path]:
    if root.is_file():
        return [root]
    per_split = {s: root / f"transforms_{s}.json" for s in _SPLITS if (root / f"transforms_{s}.json").is_file()}
    if (root / "transforms.json").is_file() and not per_split:
        return [root / "transforms.json"]
    if not per_split:
        raise InputError(f"{root}: no transforms.json or transforms_{{train,val,test}}.json")
    if split == "all":
        return list(per_split.values())
    if split not in per_split:
        raise InputError(f"{root}: split {split!r} asked for, but there is no transforms_{split}.json "
                         f"(found {sorted(per_split)})")
    return [per_split[split]]


def _load_nerf(path: Path, split: str, test_every: int, factor: int, background) -> RenderSet:
    files = _nerf_files(path, split)
    own_split = len(files) > 1 or files[0].name != "transforms.json"
    all_rgb, all_alpha, all_cams = [], [], []
    for jf in files:
        cams = read_transforms_json(jf)
        doc = json.loads(jf.read_text())
        paths, missing = [], []
        for fr in doc["frames"]:
            p = _resolve(jf.parent / fr["file_path"])
            if p is None:
                missing.append(fr["file_path"])
            paths.append(p)
        if missing:
            raise InputError(f"{jf}: {len(missing)} image(s) named by file_path not found (tried extensions "
                             f"{[e for e in _EXTS if e]}): {missing[:8]}")
        idx = list(range(len(paths))) if own_split else _pick(len(paths), split, test_every)
        names = [str(paths[i].relative_to(jf.parent)) for i in idx]
        cams = Cameras(cams.w2c[idx], cams.fx[idx], cams.fy[idx], cams.cx[idx], cams.cy[idx], cams.width,
                       cams.height, names, cams.frame)
        rgb, alpha = _load_all([paths[i] for i in idx], jf.parent, (cams.width, cams.height), factor, str(jf))
        all_rgb += rgb
        all_alpha += alpha
        all_cams.append(_scale(cams, factor))
    c0 = all_cams[0]
    if any((c.width, c.height) != (c0.width, c0.height) for c in all_cams):
        raise InputError(f"{path}: the split files declare different image sizes "
                         f"{[(c.width, c.height) for c in all_cams]}")
    cams = Cameras(np.concatenate([c.w2c for c in all_cams]), *(np.concatenate([getattr(c, k) for c in all_cams])
                   for k in ("fx", "fy", "cx", "cy")), c0.width, c0.height, sum((c.names for c in all_cams), []),
                   c0.frame)
    return _render_set(all_rgb, all_alpha, cams, background)


def _undistort(rgbs, cam: ColmapCamera, files: list[Path]):
    """Undistort through pycolmap (COLMAP's image_undistorter, blank_pixels=0: only valid pixels kept);
    returns the images and the pinhole [fx, fy, cx, cy, w, h]."""
    try:
        import pycolmap
    except ImportError as exc:
        raise InputError(f"{files[0]}: distorted camera model {cam.model} needs pycolmap to undistort "
                         f"(pip install pycolmap)") from exc
    pc = pycolmap.Camera.create_from_model_name(1, cam.model, float(cam.params[0]), cam.width, cam.height)
    pc.params = list(map(float, cam.params))
    opt = pycolmap.UndistortCameraOptions()
    out, new = [], None
    for r in rgbs:
        bm = pycolmap.Bitmap.from_array(np.clip(np.round(r * 255), 0, 255).astype(np.uint8))
        ub, new = pycolmap.undistort_image(opt, bm, pc)
        out.append(np.asarray(ub.to_array(), np.float32).reshape(ub.height, ub.width, -1)[..., :3] / 255.0)
    k = [new.focal_length_x, new.focal_length_y, new.principal_point_x, new.principal_point_y, new.width, new.height]
    return out, k


SPLIT_LISTS = ("{}_list.txt", "{}.txt")  # COLMAP layout: image names, one a line, beside images/


def _split_lists(root: Path) -> dict[str, Path] | None:
    """{'train': file, 'test': file} when the capture root holds a pair of split lists, else None."""
    for pattern in SPLIT_LISTS:
        found = {s: root / pattern.format(s) for s in ("train", "test") if (root / pattern.format(s)).is_file()}
        if found:
            return found
    return None


def _pick_listed(images, lists: dict[str, Path], split: str, sparse: Path) -> list[int]:
    if split not in lists:
        raise InputError(f"{sparse}: split {split!r} asked for, but the capture's split lists are only "
                         f"{sorted(str(p) for p in lists.values())}")
    f = lists[split]
    names = [ln.strip() for ln in f.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    by_name = {im.name: i for i, im in enumerate(images)}
    by_stem = {Path(im.name).stem: i for i, im in enumerate(images)}
    idx, unknown = [], []
    for n in names:
        i = by_name.get(n, by_name.get(Path(n).name, by_stem.get(Path(n).stem)))
        (unknown if i is None else idx).append(n if i is None else i)
    if unknown:
        raise InputError(f"{f}: {len(unknown)} listed images are not in the model: {unknown[:5]}")
    return sorted(set(idx))


def _load_colmap(path: Path, split: str, test_every: int, factor: int, background) -> RenderSet:
    sparse = find_model(path)
    model = read_model(sparse)
    root = sparse.parent.parent if sparse.parent.name == "sparse" else (
        sparse.parent if sparse.name == "sparse" else sparse)
    img_dir = next((d for d in (root / "images", path / "images") if d.is_dir()), None)
    if img_dir is None:
        raise InputError(f"{sparse}: no images/ folder beside the model (looked in {root / 'images'})")
    images = sorted(model.images, key=lambda im: im.name)
    lists = _split_lists(root)
    idx = _pick(len(images), split, test_every) if lists is None or split == "all" else \
        _pick_listed(images, lists, split, sparse)
    images = [images[i] for i in idx]
    cams_used = {im.camera_id for im in images}
    missing_cam = sorted(c for c in cams_used if c not in model.cameras)
    if missing_cam:
        raise InputError(f"{sparse}: images refer to camera ids {missing_cam} not in cameras.{'bin' if model.binary else 'txt'}")
    sizes = {(model.cameras[c].width, model.cameras[c].height) for c in cams_used}
    if len(sizes) > 1:
        raise InputError(f"{sparse}: cameras of different sizes {sorted(sizes)}; a RenderSet holds one size "
                         f"(load each camera's images separately)")
    files = []
    for im in images:
        p = img_dir / im.name
        if not p.is_file():
            raise InputError(f"{p}: image file not found (named in {sparse / ('images.bin' if model.binary else 'images.txt')})")
        files.append(p)
    w, h = sizes.pop()
    rgbs, alphas, intr = [], [], []
    for cid in sorted(cams_used):
        cam = model.cameras[cid]
        sel = [i for i, im in enumerate(images) if im.camera_id == cid]
        rgb, alpha = _load_all([files[i] for i in sel], img_dir.parent, (w, h), 1 if cam.distorted else factor,
                               str(sparse))
        k = cam.intrinsics + [w, h]
        if cam.distorted:
            log.info("images.load: undistorting %d images of camera %d (%s)", len(sel), cid, cam.model)
            rgb, k = _undistort(rgb, cam, [files[i] for i in sel])
            alpha = [None] * len(rgb)
            if factor > 1:
                rgb = [_box_downscale(r, factor) for r in rgb]
        if factor > 1:
            k = [k[0] / factor, k[1] / factor, k[2] / factor, k[3] / factor, int(k[4]) // factor, int(k[5]) // factor]
        for j, i in enumerate(sel):
            rgbs.append((i, rgb[j], alpha[j], k))
    rgbs.sort(key=lambda t: t[0])
    if len({(t[3][4], t[3][5]) for t in rgbs}) > 1:
        raise InputError(f"{sparse}: undistorted cameras have different sizes; load each camera separately")
    k = np.array([t[3] for t in rgbs], np.float64)
    W, H = int(k[0, 4]), int(k[0, 5])
    cams = Cameras(np.stack([im.w2c for im in images]), k[:, 0], k[:, 1], k[:, 2], k[:, 3], W, H,
                   [im.name for im in images])
    return _render_set([t[1] for t in rgbs], [t[2] for t in rgbs], cams, background)


@node("images.load", version="2")
def load(
    *,
    path: Annotated[InputPath, Field(min_length=1, description="capture folder (NeRF-synthetic transforms*.json, or "
                                     "COLMAP sparse/0 + images/), a transforms*.json file or a COLMAP model folder")],
    format: Literal["auto", "nerf", "colmap"] = "auto",
    split: Annotated[Literal["all", "train", "test"], Field(description="which views: a dataset's own "
                     "transforms_{train,test}.json or COLMAP {train,test}_list.txt / {train,test}.txt (image names, one a "
                     "line, beside images/), else every test_every-th view (sorted by name) is test")] = "all",
    test_every: Annotated[int, Field(ge=0, description="without split files, view i is test when i % test_every "
                                     "== 0 (0: no test views)")] = 8,
    downscale: Annotated[Literal[1, 2, 4, 8], Field(description="image size divisor: images_2/4/8 when present, "
                                                     "else a box filter; intrinsics scale with it")] = 1,
    background: Annotated[list[float], Field(min_length=3, max_length=3, description="RGB in [0, 1] that "
                                             "transparent pixels are composited over")] = [1.0, 1.0, 1.0],
) -> RenderSet:
    """Read photos and their cameras; alpha becomes the mask. Distorted COLMAP cameras are undistorted."""
    p = Path(path).expanduser()
    if not p.exists():
        raise InputError(f"images.load: path {p} does not exist")
    if any(not 0 <= b <= 1 for b in background):
        raise InputError(f"images.load: background must be RGB in [0, 1], got {background}")
    if format == "auto":
        if p.is_file() and p.suffix == ".json":
            format = "nerf"
        elif p.is_dir() and (any(p.glob("transforms*.json"))):
            format = "nerf"
        else:
            try:
                find_model(p)
                format = "colmap"
            except InputError:
                raise InputError(f"{p}: neither a NeRF-synthetic capture (transforms*.json) nor a COLMAP one "
                                 f"(sparse/0/cameras.bin or .txt, images/)") from None
    if format == "nerf":
        return _load_nerf(p, split, test_every, downscale, background)
    return _load_colmap(p, split, test_every, downscale, background)
