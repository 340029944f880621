"""Fitting on photo-like targets (issue 20 items 3-4, issue 19 item 4 hybrid): the SfM-point init
(k-NN scale rule against a brute-force reference), the visual-hull init against the analytic sphere, a fit
that gives the same PSNR at two scene scales (m and mm), random backgrounds with masks, per-image
exposure, and mode hybrid (Gaussians trained in front of an opaque mesh)."""

import numpy as np
import pytest
import trimesh
from fitkit import orbit_cameras, raycast_render, single_torch_thread, sphere_box_mesh, surface_gaussians

from splatbridge import InputError
from splatbridge.artifacts import SH_C0, Gaussians, Mesh, RenderSet, SurfaceSamples
from splatbridge.nodes.fit import FitConfig, fit_gaussians
from splatbridge.nodes.gaussians.points import from_masks, from_points, from_points_fn


def _scaled(mesh: Mesh, s: float, units: str) -> Mesh:
    return Mesh(mesh.vertices * s, mesh.faces, face_part=mesh.face_part, part_names=list(mesh.part_names),
                part_colors=[list(c) for c in mesh.part_colors], units=units)


def test_from_points_scale_is_mean_distance_to_three_nearest():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-1, 1, (300, 3))
    cols = rng.uniform(0, 1, (300, 3))
    g = from_points(SurfaceSamples(pts, np.zeros_like(pts), colors=cols, units="m"), sh_degree=2)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)  # brute force, no k-d tree
    ref = np.sort(d, axis=1)[:, 1:4].mean(axis=1)
    np.testing.assert_allclose(np.exp(g.log_scales), np.repeat(ref[:, None], 3, 1), rtol=1e-5)
    np.testing.assert_allclose(0.5 + SH_C0 * g.sh[:, 0], cols, atol=1e-2)  # colours stored as uint8-free float
    assert g.sh.shape == (300, 9, 3) and np.all(g.sh[:, 1:] == 0)
    np.testing.assert_allclose(1 / (1 + np.exp(-g.logit_opacities)), 0.1, rtol=1e-5)
    np.testing.assert_allclose(np.abs(g.quats[:, 0]), 1.0)
    assert g.units == "m"
    # scale-aware: the same cloud in mm gives 1000x the scales
    g_mm = from_points_fn(SurfaceSamples(pts * 1000, np.zeros_like(pts), colors=cols, units="mm"))
    np.testing.assert_allclose(np.exp(g_mm.log_scales), 1000 * np.exp(g.log_scales), rtol=1e-5)


def test_from_points_rejects_too_few_and_coincident_points():
    with pytest.raises(InputError, match="at least 2 points"):
        from_points(SurfaceSamples(np.zeros((1, 3)), np.zeros((1, 3))))
    with pytest.raises(InputError, match="coincide"):
        from_points(SurfaceSamples(np.zeros((5, 3)), np.zeros((5, 3))))


def test_visual_hull_points_lie_near_the_sphere():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    mesh = Mesh(sphere.vertices, sphere.faces, face_part=np.zeros(len(sphere.faces), np.int32), part_names=["s"],
                part_colors=[[0.8, 0.3, 0.2]], units="m")
    cams = orbit_cameras(12, 64)
    target = raycast_render(mesh, cams, ss=1)
    g = from_masks(target, cams, resolution=48, units="m")
    r = np.linalg.norm(g.means, axis=1)
    voxel = np.exp(g.log_scales).mean()  # k-NN spacing of surface voxels ~ one voxel
    assert len(g) > 500
    # a visual hull contains the object and from 12 views is within a few voxels of it
    assert np.percentile(np.abs(r - 0.5), 90) < 4 * voxel, (np.percentile(np.abs(r - 0.5), 90), voxel)
    assert r.min() > 0.5 - 2 * voxel
    col = 0.5 + SH_C0 * g.sh[:, 0].mean(0)  # shaded albedo: below it, same hue
    assert np.all(col <= np.array([0.8, 0.3, 0.2]) + 0.02) and col[0] > col[1] > col[2] * 0.9, col


@pytest.mark.slow
def test_same_fit_in_metres_and_millimetres():
    """Scale-aware defaults: the sphere + box in metres and in mm (x1000) fit to the same held-out PSNR."""
    base = sphere_box_mesh()
    out = {}
    with single_torch_thread():
        for s, units in ((1.0, "m"), (1000.0, "mm")):
            mesh = _scaled(base, s, units)
            cams = orbit_cameras(8, 48, radius=2.6 * s)
            target = raycast_render(mesh, cams, ss=2)
            g0 = surface_gaussians(mesh, 500, seed=0)
            cfg = FitConfig(iterations=120, test_every=4, densify_from=50, densify_every=50, seed=0)
            out[units] = fit_gaussians(g0, cams, target, None, cfg).history
    pm, pmm = out["m"]["test"][-1]["psnr"], out["mm"]["test"][-1]["psnr"]
    assert pm > 19 and abs(pm - pmm) < 0.1, (pm, pmm)  # measured 20.32 dB at both scales
    assert abs(out["m"]["count"][-1] - out["mm"]["count"][-1]) <= 0.05 * out["m"]["count"][-1]


def _sphere_box_views(n=8, size=48):
    mesh = sphere_box_mesh()
    cams = orbit_cameras(n, size)
    return mesh, cams, raycast_render(mesh, cams, ss=2)


def _with_floaters(g0, n=150, seed=0):
    """g0 plus n opaque black balls in a shell around the object: invisible against a black background."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return Gaussians(np.concatenate([g0.means, d * rng.uniform(1.0, 1.3, (n, 1))]),
                     np.concatenate([g0.log_scales, np.full((n, 3), np.log(0.04))]),
                     np.concatenate([g0.quats, np.tile([1.0, 0, 0, 0], (n, 1))]),
                     np.concatenate([g0.logit_opacities, np.full(n, 2.0)]),
                     np.concatenate([g0.sh, np.full((n, 1, 3), -0.5 / SH_C0, np.float32)]), units="m")


@pytest.mark.slow
def test_random_background_removes_floaters_a_black_background_hides():
    """Black floaters cost nothing against the black background the targets were rendered over; a random
    background (target recomposited by its alpha) exposes them. Scored on a held-out view over white."""
    from splatbridge.nodes.render.nodes import render_gaussians

    mesh, cams, target = _sphere_box_views()
    g = _with_floaters(surface_gaussians(mesh, 500, seed=1))
    white = target.rgb[0] + (1.0 - target.alpha[0])[..., None]
    scores = {}
    with single_torch_thread():
        for rb in (False, True):
            res = fit_gaussians(g, cams, target, None, FitConfig(iterations=120, test_every=4, random_background=rb,
                                                                 densify=False, seed=0))
            pred = render_gaussians(res.gaussians, cams.subset([0]), background=[1.0, 1.0, 1.0]).rgb[0]
            scores[rb] = -10 * np.log10(np.mean((np.clip(pred, 0, 1) - white) ** 2))
            assert res.history["test"][-1]["psnr"] > 18
    assert scores[True] > scores[False] + 2.0, scores  # measured 12.9 vs 9.3 dB


@pytest.mark.slow
def test_per_image_exposure_absorbs_a_gain_per_view():
    """Training views carry gains 0.7-1.15: with exposure the training views fit better and the held-out
    view (gain 1) too; the fitted gains follow the true ones (few views: a surface seen by one view can
    take its gain into its colour, so only a correlation is asserted)."""
    mesh, cams, target = _sphere_box_views()
    gains = np.array([1.0, 0.75, 1.15, 0.8, 1.0, 1.1, 0.7, 1.15])  # views 0 and 4 are held out
    gained = RenderSet(np.clip(target.rgb * gains[:, None, None, None], 0, 1), target.alpha, cameras=cams)
    g0 = surface_gaussians(mesh, 500, seed=2)
    kw = dict(iterations=160, test_every=4, densify=False, lambda_dssim=0.0, seed=0)
    with single_torch_thread():
        plain = fit_gaussians(g0, cams, gained, None, FitConfig(**kw)).history
        exp = fit_gaussians(g0, cams, gained, None, FitConfig(**kw, exposure=True)).history
    # measured: held-out 25.5 vs 24.65 dB, training (last 30 steps) 24.4 vs 22.5 dB, correlation 0.71
    assert exp["test"][-1]["psnr"] > plain["test"][-1]["psnr"] + 0.3, (exp["test"], plain["test"])
    assert np.mean(exp["psnr"][-30:]) > np.mean(plain["psnr"][-30:]) + 1.0
    fitted = np.asarray(exp["exposure"])[:, :3].mean(1)
    train = [1, 2, 3, 5, 6, 7]
    assert np.all(fitted[[0, 4]] == 1.0)  # held-out views keep the identity
    assert np.corrcoef(fitted[train], gains[train])[0, 1] > 0.5, fitted


def test_hybrid_fits_gaussians_in_front_of_a_mesh():
    """Target: render.mesh of sphere + box. Mesh input: the box alone; Gaussians start on the sphere. The
    hybrid fit composites the box, so it scores far higher than a Gaussians-only fit of the same splats."""
    from splatbridge.nodes.render.mesh_render import render_mesh

    full = sphere_box_mesh()
    cams = orbit_cameras(8, 48)
    target = render_mesh(full, cams, supersample=2)
    sphere_faces = full.face_part == 0
    box = Mesh(full.vertices, full.faces[~sphere_faces], face_part=np.zeros((~sphere_faces).sum(), np.int32),
               part_names=["box"], part_colors=[list(full.part_colors[1])], units="m")
    sphere = Mesh(full.vertices, full.faces[sphere_faces], face_part=np.zeros(sphere_faces.sum(), np.int32),
                  part_names=["sphere"], part_colors=[list(full.part_colors[0])], units="m")
    g0 = surface_gaussians(sphere, 400, seed=0)
    kw = dict(iterations=120, test_every=4, densify_from=50, densify_every=50, seed=0)
    with single_torch_thread():
        hyb = fit_gaussians(g0, cams, target, box, FitConfig(**kw, mode="hybrid")).history
        alone = fit_gaussians(g0, cams, target, None, FitConfig(**kw)).history
    # measured: 22.95 dB hybrid (18.3 before training), 16.3 dB Gaussians alone
    assert hyb["test"][-1]["psnr"] > 21, hyb["test"]
    assert hyb["test"][-1]["psnr"] > alone["test"][-1]["psnr"] + 4, (hyb["test"], alone["test"])
    with pytest.raises(InputError, match="hybrid.*needs the 'mesh'"):
        fit_gaussians(g0, cams, target, None, FitConfig(iterations=1, mode="hybrid"))
