"""splatbridge.gsplat.rasterization's argument handling: one error naming every unsupported or malformed
argument (no bare asserts, nothing silently ignored), and degenerate scenes."""

from __future__ import annotations

import pytest
import torch

from gsplatkit import random_scene

from splatbridge import InputError
from splatbridge.gsplat import rasterization


def test_unsupported_arguments_are_named_in_one_error():
    s = random_scene(n=20)
    with pytest.raises(InputError) as e:
        rasterization(**s, camera_model="fisheye", sparse_grad=True, with_ut=True,
                      radial_coeffs=torch.zeros(2, 6), distributed=True)
    msg = str(e.value)
    assert "5 problems" in msg, msg
    for name in ("camera_model='fisheye'", "sparse_grad", "with_ut", "radial_coeffs", "distributed"):
        assert name in msg, (name, msg)
    assert "docs/gsplat_on_cpu.md" in msg


def test_gsplat_enums_accepted():
    """gsplat's own RollingShutterType.GLOBAL (its default) is accepted; another shutter is refused."""
    from gsplat.cuda._wrapper import RollingShutterType

    s = random_scene(n=20)
    rasterization(**s, rolling_shutter=RollingShutterType.GLOBAL)
    with pytest.raises(InputError, match="rolling_shutter=ROLLING_TOP_TO_BOTTOM"):
        rasterization(**s, rolling_shutter=RollingShutterType.ROLLING_TOP_TO_BOTTOM)


def test_shape_and_dtype_problems_listed_together():
    s = random_scene(n=20)
    bad = dict(s, quats=s["quats"][:, :3], opacities=s["opacities"][:, None], Ks=s["Ks"][:1])
    with pytest.raises(InputError) as e:
        rasterization(**bad, render_mode="RGBD", rasterize_mode="aa")
    msg = str(e.value)
    for part in ("'quats' must be (N, 4)", "'opacities' must be (N,)", "'Ks' must be (C, 3, 3) with C = 2",
                 "render_mode must be one of", "rasterize_mode must be one of"):
        assert part in msg, (part, msg)
    with pytest.raises(InputError, match="'means' must be float32"):
        rasterization(**dict(s, means=s["means"].double()))
    with pytest.raises(InputError, match="batch dimensions"):
        rasterization(**dict(s, means=s["means"][None]))
    with pytest.raises(InputError, match="needs K >= 16"):
        rasterization(**dict(s, colors=torch.zeros(20, 9, 3)), sh_degree=3)
    with pytest.raises(InputError, match="'backgrounds' must be"):
        rasterization(**s, backgrounds=torch.zeros(2, 4))
    nan_means = s["means"].clone()
    nan_means[3, 1] = float("nan")
    with pytest.raises(InputError, match="'means' has 1 non-finite value"):
        rasterization(**dict(s, means=nan_means))


def test_empty_and_fully_culled_scenes():
    s = random_scene(n=20)
    empty = {k: (v[:0] if k in ("means", "quats", "scales", "opacities", "colors") else v) for k, v in s.items()}
    for scene in (empty, dict(s, means=s["means"] - torch.tensor([0.0, 0.0, 100.0]))):  # all behind the cameras
        for packed in (True, False):
            leaves = {k: (v.clone().requires_grad_(True) if k == "means" else v) for k, v in scene.items()}
            rc, ra, meta = rasterization(**leaves, packed=packed, backgrounds=torch.ones(2, 3))
            assert rc.shape == (2, s["height"], s["width"], 3) and torch.equal(rc, torch.ones_like(rc))
            assert not ra.any()
            rc.sum().backward()
            assert not leaves["means"].grad.any()


def test_signature_is_gsplats():
    """Same parameters in the same order with the same defaults as gsplat 1.5's rasterization (the one
    exception: rolling_shutter defaults to None, meaning gsplat's RollingShutterType.GLOBAL)."""
    import inspect

    from gsplat.rendering import rasterization as gs_rasterization

    ours = inspect.signature(rasterization).parameters
    theirs = inspect.signature(gs_rasterization).parameters
    assert list(ours) == list(theirs)
    for name, p in theirs.items():
        if name == "rolling_shutter":
            assert p.default.name == "GLOBAL" and ours[name].default is None
            continue
        assert ours[name].default == p.default, name
