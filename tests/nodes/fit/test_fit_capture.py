"""Fitting on photos splatbridge did not render (issue 20 item 5): the pyvista capture in
tests/data/captures/bracket64 (12 views of 64², views 0, 4, 8 held out), given cameras, visual-hull init,
random background and mask loss; held-out PSNR must clear a bound and beat the init by a margin."""

from pathlib import Path

import numpy as np
from fitkit import single_torch_thread

from splatbridge.artifacts import Cameras, RenderSet
from splatbridge.nodes.fit import FitConfig, fit_gaussians
from splatbridge.nodes.gaussians.points import from_masks

CAPTURE = Path(__file__).parents[2] / "data" / "captures" / "bracket64"


def _photos():
    """Masked photos over black and the true cameras, read here with PIL and numpy (no splatbridge reader)."""
    from PIL import Image

    t = np.load(CAPTURE / "truth.npz")
    test = set(t["test"].tolist())
    rgb, alpha = [], []
    for i in range(len(t["w2c"])):
        a = np.asarray(Image.open(CAPTURE / "nerf" / ("test" if i in test else "train") / f"r_{i:03d}.png"),
                       np.float32) / 255.0
        rgb.append(a[..., :3] * a[..., 3:])
        alpha.append(a[..., 3])
    K, C = t["K"], len(t["w2c"])
    cams = Cameras(t["w2c"], np.full(C, K[0, 0]), np.full(C, K[1, 1]), np.full(C, K[0, 2]), np.full(C, K[1, 2]),
                   rgb[0].shape[1], rgb[0].shape[0])
    return RenderSet(np.stack(rgb), np.stack(alpha), cameras=cams), cams, sorted(test)


def test_fit_to_photos_reaches_a_held_out_psnr():
    photos, cams, test = _photos()
    g0 = from_masks(photos, cams, resolution=32, units="mm")
    cfg = dict(test_every=4, random_background=True, mask_loss=0.1, densify_from=50, densify_every=50, seed=0)
    with single_torch_thread():
        init = fit_gaussians(g0, cams, photos, None, FitConfig(iterations=1, **cfg)).history
        res = fit_gaussians(g0, cams, photos, None, FitConfig(iterations=200, **cfg)).history
    assert res["test_views"] == test == [0, 4, 8]
    psnr, psnr0 = res["test"][-1]["psnr"], init["test"][-1]["psnr"]
    assert psnr > 23.5 and psnr > psnr0 + 3.5, (psnr, psnr0)  # measured 25.54 vs 20.71 dB
