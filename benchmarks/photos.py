"""Photos benchmark (issue 20): captures rendered by an independent renderer (pyvista / VTK,
tests/support/captures.py) of a textured L bracket on a textured mat.

Fitting section (this file's ``fitting``): given cameras, 200x200 views, the capture's own train / test
split rule (every 8th view of the loaded order held out, never trained on): visual-hull init (``gaussians.from_masks``) ->
``fit.gaussians`` on the masked photos (object over black, random background, mask loss) -> held-out PSNR,
fit time; then photos -> mesh: ``extract.tsdf`` of the fitted Gaussians from the photo cameras, Chamfer-L1
against the part's model as a fraction of its bbox diagonal (``evaluate.mesh``). Tuned on the capture of
seed TUNE_SEED, reported on seed REPORT_SEED (other textures, other camera jitter); both are printed.
The SfM section (cameras estimated by ``sfm.colmap``) is the other half of benchmarks/results/photos.md.

    python benchmarks/photos.py            # full: 24 views of 200², both seeds; writes results/photos.md (fitting section)
    python benchmarks/photos.py --tiny     # seconds-scale smoke run (CI), writes results/photos_tiny.md
    python benchmarks/photos.py --seeds 0 --cameras sfm   # the sweep's SfM arm: sfm.colmap cameras (results: sfmarm section)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "tests" / "support"))
sys.path.insert(0, str(Path(__file__).resolve().parent / "support"))
from sections import write_marked  # noqa: E402

TUNE_SEED, REPORT_SEED = 1, 0
FULL = dict(views=24, size=200, hull=128, iterations=2000, test_every=8, tsdf=256)
TINY = dict(views=8, size=48, hull=24, iterations=30, test_every=4, tsdf=48)
# max_normal_scale + opacity_entropy (issue 20, chosen on seed TUNE_SEED): thin, opaque-or-gone Gaussians, so
# their centres lie on the surface (3dgs depth) and haze does not become TSDF surface
FIT = dict(random_background=True, mask_loss=0.1, sh_increase_every=500, densify_from=200, densify_every=200,
           lr_sh=5e-3, max_normal_scale=0.004, opacity_entropy=0.01)
TSDF_MODE = "3dgs"  # the fit trains 3DGS ellipsoids; surfel-mode depth assumes flat disks
# extract.tsdf with fill_unseen off (opaque Gaussians no view sees are hull interior, not unseen surface),
# free space only 2 voxels in front of each depth sample and a 3-voxel truncation (issue 20, chosen on seed
# TUNE_SEED: views that see through a patchy fit no longer carve the part's inside, which left a second shell
# one truncation behind the observed faces), then images.crop_to_hull (as graphs/photos_to_cad.yaml; no
# small-component removal: with these settings it only removed real surface); FLOOR: the capture's mat
# plane, z = 0 in its frame
TSDF_KW = dict(fill_unseen=False, render_scale=1.0, free_space_voxels=2.0, sdf_trunc_voxels=3.0)
FLOOR = 0.0
# sfm.colmap for the SfM arm (--cameras sfm), as benchmarks/photos_sfm.py
SFM = dict(camera_model="SIMPLE_RADIAL", max_features=4000, camera_distance=190.0)
TINY_FIT = dict(random_background=True, mask_loss=0.1, densify_from=10, densify_every=10)


def _capture(root: Path, cfg: dict, seed: int):
    import captures

    return captures.make_capture(root, n_views=cfg["views"], width=cfg["size"], height=cfg["size"],
                                 test_every=cfg["test_every"], seed=seed)


def _photos(cap) -> tuple:
    """(RenderSet of the masked photos over black, Cameras, loader name): ``images.load`` on the NeRF layout
    when the op is registered, else the PNGs read here with the capture's true cameras (same numbers: the
    capture writes exactly these cameras into its transforms*.json)."""
    from splatbridge.registry import get_registry

    try:
        spec = get_registry().get("images.load")
    except Exception:  # noqa: BLE001  (op not there yet: read the files directly)
        spec = None
    if spec is not None:
        rs = spec.fn(path=str(cap.root / "nerf"), background=[0.0, 0.0, 0.0])
        return rs, rs.cameras, "images.load"
    from PIL import Image

    from splatbridge.artifacts import Cameras, RenderSet

    rgb, alpha = [], []
    for i, name in enumerate(cap.names):
        split = "test" if i in cap.test else "train"
        a = np.asarray(Image.open(cap.root / "nerf" / split / name), np.float32) / 255.0
        alpha.append(a[..., 3])
        rgb.append(a[..., :3] * a[..., 3:])
    C = len(cap.names)
    cams = Cameras(cap.w2c, np.full(C, cap.fx), np.full(C, cap.fy), np.full(C, cap.cx), np.full(C, cap.cy),
                   cap.width, cap.height, names=list(cap.names))
    return RenderSet(np.stack(rgb), np.stack(alpha), cameras=cams), cams, "PNG + true cameras"


def fitting(cfg: dict, fit_kw: dict, seed: int, workdir: Path, cameras: str = "photos") -> dict:
    """One capture: fit with given cameras (``cameras="photos"``) or with the cameras ``sfm.colmap`` estimates
    from the same photos (``"sfm"``: the mesh is mapped into the capture's frame by the Sim(3) of the camera
    centres before scoring), held-out PSNR, photos -> mesh Chamfer. Returns the numbers."""
    import torch

    from splatbridge.artifacts import Mesh
    from splatbridge.nodes.evaluate.mesh_metrics import evaluate_mesh
    from splatbridge.nodes.extract.tsdf import tsdf
    from splatbridge.nodes.fit import FitConfig, fit_gaussians
    from splatbridge.nodes.gaussians.points import from_masks
    from splatbridge.nodes.images.hull import crop_to_hull
    from splatbridge.nodes.repair.cleanup import remove_small_components

    torch.set_num_threads(1)  # the trainer's advice: torch threads fight the rasteriser's Warp threads
    c0 = time.process_time()
    t0 = time.perf_counter()
    cap = _capture(workdir / f"capture_{seed}", cfg, seed)
    t_cap = time.perf_counter() - t0
    photos, cams, loader = _photos(cap)
    sfm = {}
    if cameras == "sfm":
        import captures

        from splatbridge.nodes.sfm.colmap import colmap

        ts, cs = time.perf_counter(), time.process_time()
        photos = colmap(photos, **SFM)
        cams = photos.cameras
        err = captures.camera_errors(cap, cams.c2w, cams.names)
        sfm = {"registered": photos.info["registered"], "total": photos.info["total"], "sfm_points": photos.info["points"],
               "reproj_px": photos.info["mean_reprojection_error_px"], "rot_mean": float(err.rot_deg.mean()),
               "rot_max": float(err.rot_deg.max()), "pos_mean": 100 * float(err.pos_rel.mean()),
               "pos_max": 100 * float(err.pos_rel.max()), "sfm_s": time.perf_counter() - ts,
               "sfm_cpu_s": time.process_time() - cs, "to_true": err.to_true}
        loader += " + sfm.colmap"
    t1, c1 = time.perf_counter(), time.process_time()
    g0 = from_masks(photos, cams, resolution=cfg["hull"], units="mm")
    res = fit_gaussians(g0, cams, photos, None, FitConfig(iterations=cfg["iterations"], test_every=cfg["test_every"],
                                                          seed=0, **fit_kw))
    t_fit, c_fit = time.perf_counter() - t1, time.process_time() - c1
    from splatbridge.artifacts import write_gaussians_ply

    write_gaussians_ply(res.gaussians, workdir / f"fitted_{seed}_{cfg['iterations']}{'_sfm' if sfm else ''}.ply")
    import trimesh

    model = trimesh.load(cap.mesh_path)
    ref = Mesh(model.vertices, model.faces, units="mm")
    t2 = time.perf_counter()
    surface = tsdf(res.gaussians, cams, resolution=cfg["tsdf"], mode=TSDF_MODE, **TSDF_KW)  # ellipsoids: centre depth
    carved = crop_to_hull(surface, photos)  # as the graph
    t_tsdf = time.perf_counter() - t2
    import dataclasses

    def true_frame(mesh: Mesh, floor: float | None = None) -> Mesh:
        """The mesh in the capture's frame (SfM arm: through the camera Sim(3)), optionally floored at z = floor."""
        V = sfm["to_true"](mesh.vertices) if sfm else np.array(mesh.vertices, np.float64)
        if floor is not None:
            V[:, 2] = np.maximum(V[:, 2], floor)
        return dataclasses.replace(mesh, vertices=V)

    raw = evaluate_mesh(true_frame(surface), ref, n_samples=50_000, quality=False).values
    m = evaluate_mesh(true_frame(carved), ref, n_samples=50_000, quality=False).values
    fl = evaluate_mesh(true_frame(carved, FLOOR), ref, n_samples=50_000, quality=False).values
    small = evaluate_mesh(true_frame(remove_small_components(carved, min_area_fraction=0.01)), ref, n_samples=50_000,
                          quality=False).values  # the wave-4 graph's clean-up step, for the record
    test = res.history["test"][-1]
    held = [int(v) for v in res.history["test_views"]]  # every test_every-th view of the loaded order
    return {"seed": seed, "views": cfg["views"], "train": len(res.history["train_views"]), "test": len(held),
            "size": cfg["size"], "init": len(g0), "final": len(res.gaussians), "iterations": cfg["iterations"],
            "psnr": test["psnr"], "ssim": test["ssim"], "fit_s": t_fit, "fit_cpu_s": c_fit,
            "cpu_s": time.process_time() - c0, "capture_s": t_cap, "tsdf_s": t_tsdf,
            "chamfer_rel": m["chamfer_l1_rel"], "chamfer_mm": m["chamfer_l1"], "fscore": m.get("fscore_1pct", float("nan")),
            "acc_mm": m["accuracy"], "comp_mm": m["completeness"], "raw_rel": raw["chamfer_l1_rel"],
            "floor_rel": fl["chamfer_l1_rel"], "floor_fscore": fl.get("fscore_1pct", float("nan")),
            "small_rel": small["chamfer_l1_rel"], "diag_mm": cap.object_diag, "loader": loader, "cameras": cameras,
            **{k: v for k, v in sfm.items() if k != "to_true"}}


def _section(rows: list[dict], cmd: str) -> str:
    lines = ["<!-- fitting:begin -->", "### Fitting to photos, given cameras (issue 20 items 3-5)", "",
             f"`{cmd}` — capture by pyvista (tests/support/captures.py), not by splatbridge; masked photos "
             "(object over black), every 8th view of the loaded order held out (never trained on); visual-hull init "
             f"(`gaussians.from_masks`, hull {FULL['hull']}³ at full size), `fit.gaussians` with random background, mask loss, "
             "max_normal_scale 0.004 and opacity_entropy 0.01, torch threads 1; "
             f"photos → mesh by `extract.tsdf` from the photo cameras (depth mode {TSDF_MODE}, {TSDF_KW}), then "
             "`images.crop_to_hull` (drop faces outside the masks' visual hull), as graphs/photos_to_cad.yaml; "
             "Chamfer-L1 (½(acc+comp), DTU, 50k samples) against the part's model, as a share of its diagonal; "
             "'with floor' also moves what lies under the capture's mat plane onto it (`floor`, the support plane a "
             "turntable rig knows); 'wave-4 clean-up' adds the old graph's `repair.remove_small_components` (1 % of "
             "the area). The fit settings were chosen on the 64² test capture (tests/data/captures/bracket64, seed 3) "
             f"and the sphere + box of the unit tests, the photos → mesh settings on capture seed {TUNE_SEED}; other "
             "seeds are captures neither saw (other textures and camera jitter). Wall seconds under the shared "
             "2-core machine's load, CPU seconds beside them. Targets: held-out PSNR ≥ 28 dB within 10 min, "
             "Chamfer ≤ 1 % of the diagonal.", "",
             "| capture seed | role | views (train/test) | size | Gaussians init → final | steps | held-out PSNR dB | "
             "SSIM | fit s wall (CPU) | Chamfer, TSDF only | Chamfer-L1 mm (acc / comp) | **Chamfer / diagonal** (graph) | F@1% | "
             f"with floor z = {FLOOR:g} | wave-4 clean-up |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        role = "tuning" if r["seed"] == TUNE_SEED else "held out"
        lines.append(_row(r, role))
    lines += ["", "<!-- fitting:end -->"]
    return "\n".join(lines) + "\n"


def _row(r: dict, role: str) -> str:
    return (f"| {r['seed']} | {role} | {r['train']}/{r['test']} | {r['size']}² | {r['init']} → {r['final']} | "
            f"{r['iterations']} | {r['psnr']:.2f} | {r['ssim']:.3f} | {r['fit_s']:.0f} ({r['fit_cpu_s']:.0f} CPU) | "
            f"{100 * r['raw_rel']:.2f} % | {r['chamfer_mm']:.3f} ({r['acc_mm']:.2f} / {r['comp_mm']:.2f}) | "
            f"**{100 * r['chamfer_rel']:.2f} %** | {r['fscore']:.3f} | {100 * r['floor_rel']:.2f} % | {100 * r['small_rel']:.2f} % |")


def _sfm_section(rows: list[dict], cmd: str) -> str:
    lines = ["<!-- sfmarm:begin -->", "### The SfM arm: photos → sfm.colmap cameras → fit → mesh (issue 20 item 4, "
             "graphs/sweeps/photos_cameras.yaml's `params.cameras=sfm`)", "",
             f"`{cmd}` — the same capture, fit and extraction as the given-camera rows above, but the cameras are "
             f"estimated by `sfm.colmap` {SFM} from the same photos (the unmasked photo, mat texture included); the "
             "held-out split is the same views. Camera errors after the Sim(3) (Umeyama) of the camera centres onto "
             "the true ones, position as % of the scene diagonal (part + mat); the mesh is mapped into the capture's "
             "frame by that Sim(3) before the Chamfer.", "",
             "| capture seed | registered | SfM points | reproj. px | rot. mean / max ° | pos. mean / max % | SfM s wall (CPU) | "
             "steps | held-out PSNR dB | fit s wall (CPU) | Chamfer, TSDF only | Chamfer-L1 mm (acc / comp) | "
             f"**Chamfer / diagonal** (graph) | F@1% | with floor z = {FLOOR:g} |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['seed']} | {r['registered']}/{r['total']} | {r['sfm_points']} | {r['reproj_px']:.3f} | "
                     f"{r['rot_mean']:.3f} / {r['rot_max']:.3f} | {r['pos_mean']:.3f} / {r['pos_max']:.3f} | "
                     f"{r['sfm_s']:.0f} ({r['sfm_cpu_s']:.0f} CPU) | {r['iterations']} | {r['psnr']:.2f} | "
                     f"{r['fit_s']:.0f} ({r['fit_cpu_s']:.0f} CPU) | {100 * r['raw_rel']:.2f} % | "
                     f"{r['chamfer_mm']:.3f} ({r['acc_mm']:.2f} / {r['comp_mm']:.2f}) | **{100 * r['chamfer_rel']:.2f} %** | "
                     f"{r['fscore']:.3f} | {100 * r['floor_rel']:.2f} % |")
    lines += ["", "<!-- sfmarm:end -->"]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tiny", action="store_true", help="seconds-scale smoke run")
    ap.add_argument("--seeds", default=None, help="comma-separated capture seeds (default: tuning and held-out)")
    ap.add_argument("--workdir", default=None, help="where captures are written (default: a temp dir)")
    ap.add_argument("--iterations", type=int, default=None, help="fit steps (default: the size's)")
    ap.add_argument("--cameras", choices=["photos", "sfm"], default="photos",
                    help="the capture's own cameras, or sfm.colmap's from the same photos (the sweep's SfM arm)")
    args = ap.parse_args()
    import tempfile

    cfg, fit_kw = (TINY, TINY_FIT) if args.tiny else (FULL, FIT)
    if args.iterations:
        cfg = {**cfg, "iterations": args.iterations}
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else [TUNE_SEED, REPORT_SEED]
    with tempfile.TemporaryDirectory(prefix="splat_photos_") as tmp:
        work = Path(args.workdir or tmp)
        rows = []
        for s in seeds:
            r = fitting(cfg, fit_kw, s, work, args.cameras)
            print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}, flush=True)
            rows.append(r)
    cmd = "python benchmarks/photos.py" + (" --tiny" if args.tiny else "") + (f" --seeds {args.seeds}" if args.seeds else "") + \
        (f" --iterations {args.iterations}" if args.iterations else "") + (" --cameras sfm" if args.cameras == "sfm" else "")
    target = HERE / "results" / ("photos_tiny.md" if args.tiny else "photos.md")
    if args.cameras == "sfm":
        write_marked(target, "sfmarm", _sfm_section(rows, cmd), "## Photos in (issue 20)\n\n")
    else:
        write_marked(target, "fitting", _section(rows, cmd), "## Photos in (issue 20)\n\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
