"""Interop proof for the 3DGS PLY: PlayCanvas' splat-transform (npm, via npx) converts our gaussians.ply to
.spz (Niantic's compressed format) and back. Counts match; every attribute agrees to the format's quantisation.
Run with `pytest -m interop` (needs node/npx and the npm registry; the package is fetched on first use)."""

import shutil
import subprocess

import numpy as np
import pytest
from tiny_run import gaussians, gt_mesh

from splatbridge.artifacts import read_gaussians_ply

SPLAT_TRANSFORM = "@playcanvas/splat-transform@3.10.2"  # pinned: the quantisation below is this version's SPZ v2+
SPZ_POSITION_STEP = 2.0 ** -12  # 24-bit fixed point, 12 fractional bits
SPZ_LOG_SCALE_STEP = 1.0 / 16  # uint8: (log_scale + 10) * 16
SPZ_DC_SCALE = 0.15  # uint8 colour = 0.5 + 0.15 * f_dc, clamped to [0, 1]
SPZ_ALPHA_STEP = 1.0 / 255


def _npx(*args, cwd):
    npx = shutil.which("npx")
    if npx is None:
        pytest.fail("npx is missing: install Node.js >= 20 (Debian: apt-get install -y nodejs npm)")
    r = subprocess.run([npx, "-y", SPLAT_TRANSFORM, *args], cwd=cwd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"splat-transform {' '.join(args)} failed:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    return r.stdout


@pytest.mark.interop
def test_gaussians_ply_round_trips_through_spz(tmp_path):
    g = gaussians(gt_mesh(), n=4000)
    g.sh[:5, 0] = 5.0  # out of SPZ's colour range: clamped, and the check below knows it
    g.save(tmp_path)
    _npx("gaussians.ply", "out.spz", cwd=tmp_path)
    _npx("out.spz", "back.ply", cwd=tmp_path)
    a, b = read_gaussians_ply(tmp_path / "gaussians.ply"), read_gaussians_ply(tmp_path / "back.ply")
    assert len(a) == len(b) == 4000
    assert np.abs(a.means - b.means).max() <= SPZ_POSITION_STEP / 2 + 1e-6
    assert np.abs(a.log_scales - b.log_scales).max() <= SPZ_LOG_SCALE_STEP / 2 + 1e-5
    qa = a.quats / np.linalg.norm(a.quats, axis=1, keepdims=True)
    qb = b.quats / np.linalg.norm(b.quats, axis=1, keepdims=True)
    assert np.abs((qa * qb).sum(1)).min() > 0.9999
    sig = lambda x: 1 / (1 + np.exp(-x))  # noqa: E731
    assert np.abs(sig(a.logit_opacities) - sig(b.logit_opacities)).max() <= SPZ_ALPHA_STEP / 2 + 1e-4
    lim = 0.5 / SPZ_DC_SCALE
    dc_step = 1.0 / (255 * SPZ_DC_SCALE)
    assert np.abs(np.clip(a.sh[:, 0], -lim, lim) - b.sh[:, 0]).max() <= dc_step / 2 + 1e-4
