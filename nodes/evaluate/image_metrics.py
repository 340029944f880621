"""Image metrics of predicted renders against targets: PSNR, SSIM, masked variants, per-part PSNR.

SSIM is Wang et al. 2004 with an 11-tap Gaussian window (sigma 1.5), K1 0.01, K2 0.03, data range 1; the
mean over the image with its 5-pixel border cropped is exactly skimage's ``structural_similarity(...,
gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1, channel_axis=-1)``. PSNR of a
view is ``-10 log10(MSE)`` over its pixels and channels; dataset figures are means over views (the
NeRF / 3DGS convention), not the PSNR of the pooled MSE.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field
from scipy.ndimage import correlate1d

from splatbridge import InputError, node
from splatbridge.artifacts import Metrics, RenderSet
from splatbridge.artifacts.metrics import psnr_from_mse

MASK_ALPHA = 0.5  # a target pixel belongs to the object when its alpha is at least this
SSIM_SIGMA = 1.5
SSIM_RADIUS = 5  # 11 taps; skimage: int(truncate * sigma + 0.5) with truncate 3.5
SSIM_C1 = (0.01 * 1.0) ** 2  # (K1 * data range)^2
SSIM_C2 = (0.03 * 1.0) ** 2


def ssim_map(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel SSIM, averaged over channels, of (H, W, 3) images in [0, 1] -> (H, W) float64.

    Separable 11-tap Gaussian (sigma 1.5) with scipy's 'reflect' borders: skimage's full SSIM map.
    skimage's mean SSIM is this map's mean with a 5-pixel border cropped (``ssim_mean``).
    """
    x = np.arange(-SSIM_RADIUS, SSIM_RADIUS + 1, dtype=np.float64)
    taps = np.exp(-0.5 * (x / SSIM_SIGMA) ** 2)
    taps /= taps.sum()

    def blur(img):
        return correlate1d(correlate1d(img, taps, axis=0, mode="reflect"), taps, axis=1, mode="reflect")

    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    mu_a, mu_b = blur(a), blur(b)
    saa = blur(a * a) - mu_a * mu_a
    sbb = blur(b * b) - mu_b * mu_b
    sab = blur(a * b) - mu_a * mu_b
    s = ((2 * mu_a * mu_b + SSIM_C1) * (2 * sab + SSIM_C2)) / ((mu_a ** 2 + mu_b ** 2 + SSIM_C1) * (saa + sbb + SSIM_C2))
    return s.mean(axis=-1)


def ssim_mean(smap: np.ndarray) -> float:
    """skimage's mean SSIM: the map's mean without the 5-pixel border the window does not fit in."""
    r = SSIM_RADIUS
    return float(smap[r:-r, r:-r].mean())


def _mean(xs: list[float]) -> float:
    """Mean ignoring NaN (views with an empty mask); NaN when nothing is left."""
    xs = [x for x in xs if not np.isnan(x)]
    return float(np.mean(xs)) if xs else float("nan")


def _check(pred: RenderSet, target: RenderSet, mask: bool, test_every: int) -> None:
    problems = []
    if pred.rgb.shape != target.rgb.shape:
        problems.append(f"'pred' rgb is {pred.rgb.shape} but 'target' rgb is {target.rgb.shape} (C, H, W, 3)")
    for name, rs in (("pred", pred), ("target", target)):
        if rs.rgb.size and not np.all(np.isfinite(rs.rgb)):
            problems.append(f"'{name}' rgb contains NaN or inf")
    if target.rgb.shape[1] < 11 or target.rgb.shape[2] < 11:
        problems.append(f"images must be at least 11x11 for the SSIM window, got {target.rgb.shape[2]}x{target.rgb.shape[1]}")
    if len(target) == 0:
        problems.append("'target' has no views")
    if problems:
        raise InputError("evaluate.images: " + "; ".join(problems))


def view_metrics(pred: np.ndarray, target: np.ndarray, mask: np.ndarray | None = None) -> dict[str, float]:
    """PSNR / SSIM of one view; with ``mask`` (H, W) bool also the masked variants.

    pred, target : (H, W, 3) float in [0, 1]. Masked PSNR uses the MSE over mask pixels; masked SSIM is the
    mean of skimage's full SSIM map (reflect padding) over mask pixels.
    """
    a = np.asarray(pred, np.float64)
    b = np.asarray(target, np.float64)
    err = ((a - b) ** 2).mean(-1)
    smap = ssim_map(a, b)
    out = {"psnr": psnr_from_mse(float(err.mean())), "ssim": ssim_mean(smap)}
    if mask is not None:
        m = np.asarray(mask, bool)
        if m.any():
            out["psnr_masked"] = psnr_from_mse(float(err[m].mean()))
            out["ssim_masked"] = float(smap[m].mean())
        else:
            out["psnr_masked"] = out["ssim_masked"] = float("nan")
    return out


@node("evaluate.images", version="1")
def images(pred: RenderSet, target: RenderSet, *,
           mask: Annotated[bool, Field(description="also report PSNR/SSIM inside the target's alpha >= 0.5 mask")] = False,
           test_every: Annotated[int, Field(ge=0, description="score only held-out views i % test_every == 0 "
                                            "(the fit.gaussians split); 0 = every view")] = 0,
           ) -> Metrics:
    """PSNR, SSIM (Gaussian 11/1.5, equal to skimage's), masked variants and per-part PSNR of renders.

    Values: ``psnr``, ``ssim`` (means over the scored views), ``psnr_masked``/``ssim_masked`` when ``mask``,
    ``psnr_part/<name>`` per part (target ``part_id`` buffer, names from ``part_names``; MSE pooled over
    the part's pixels of the scored views), ``n_views``; with ``test_every`` also ``psnr_train`` /
    ``ssim_train`` over the other views. ``tables["views"]`` has one row per view.
    """
    _check(pred, target, mask, test_every)
    C = len(target)
    held = (np.arange(C) % test_every == 0) if test_every > 0 else np.ones(C, bool)
    rows = []
    for c in range(C):
        m = target.alpha[c] >= MASK_ALPHA if mask else None
        r = view_metrics(np.clip(pred.rgb[c], 0, 1), np.clip(target.rgb[c], 0, 1), m)
        r.update(view=c, held_out=bool(held[c] and test_every > 0))
        rows.append(r)
    scored = [r for r, h in zip(rows, held) if h]
    values: dict[str, float] = {"n_views": len(scored)}
    keys = ["psnr", "ssim"] + (["psnr_masked", "ssim_masked"] if mask else [])
    for k in keys:
        values[k] = _mean([r[k] for r in scored])
    if test_every > 0:
        train = [r for r, h in zip(rows, held) if not h]
        for k in keys:
            values[k + "_train"] = _mean([r[k] for r in train])
    if target.part_id is not None:
        pid = np.asarray(target.part_id)
        if pid.shape != target.rgb.shape[:3]:
            raise InputError(f"evaluate.images: target part_id is {pid.shape}, expected {target.rgb.shape[:3]}")
        names = target.part_names or []
        err = ((np.clip(pred.rgb, 0, 1).astype(np.float64) - np.clip(target.rgb, 0, 1)) ** 2).mean(-1)
        sel = held[:, None, None]
        for p in np.unique(pid[pid >= 0]):
            m = (pid == p) & sel
            if m.any():
                name = names[p] if p < len(names) else f"part{p}"
                values[f"psnr_part/{name}"] = psnr_from_mse(float(err[m].mean()))
    rows = [{k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in r.items()} for r in rows]
    return Metrics(values, provenance={"op": "evaluate.images", "test_every": test_every, "mask": mask,
                                       "ssim": "gaussian window 11, sigma 1.5, K1 0.01, K2 0.03, data range 1"},
                   tables={"views": rows})
