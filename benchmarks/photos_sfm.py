"""Photos benchmark, SfM section (issue 20 items 2 and 5): ``sfm.colmap`` on captures rendered by an
independent renderer (pyvista / VTK, tests/support/captures.py; a textured L bracket on a textured mat, two
orbit rings), loaded by ``images.load`` from the COLMAP layout. Cameras are compared with the true ones after
a Sim(3) (Umeyama) alignment of the camera centres: registered share, rotation error (deg), position error
(% of the scene diagonal, part + mat), focal length error, mean reprojection error, wall time.
Settings were chosen on the capture of seed TUNE_SEED; seed REPORT_SEED (other textures, other camera jitter)
is the held-out capture; both are printed. The fitting section of the same results file is benchmarks/photos.py.

    python benchmarks/photos_sfm.py          # 24 views of 320x240, both seeds; writes results/photos.md (sfm section)
    python benchmarks/photos_sfm.py --tiny   # 20 views of 256x192, seed 0; writes results/photos_tiny.md
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "support"))
sys.path.insert(0, str(Path(__file__).resolve().parent / "support"))
from sections import write_marked  # noqa: E402

TUNE_SEED, REPORT_SEED = 1, 0
FULL = dict(n_views=24, width=320, height=240)
TINY = dict(n_views=20, width=256, height=192)  # as tests/nodes/test_sfm.py; 12 views or 200x150 do not register
SFM = dict(camera_model="SIMPLE_RADIAL", max_features=4000, camera_distance=190.0)


def run(cfg: dict, seed: int, work: Path) -> dict:
    import captures

    from splatbridge import NodeError
    from splatbridge.nodes.images.load import load
    from splatbridge.nodes.sfm.colmap import colmap

    cap = captures.make_capture(work / f"cap_{seed}", seed=seed, **cfg)
    photos = load(path=str(cap.root / "colmap"), test_every=0)
    t0 = time.perf_counter()
    try:
        out = colmap(photos, **SFM)
    except NodeError as exc:
        return {"seed": seed, "views": len(cap.names), "registered": 0, "error": str(exc)[:80],
                "sfm_s": time.perf_counter() - t0, **cfg}
    t_sfm = time.perf_counter() - t0
    err = captures.camera_errors(cap, out.cameras.c2w, out.cameras.names)  # Sim(3), as tests/nodes/test_sfm.py
    rot, pos, s = err.rot_deg, err.pos_rel, err.s
    return {"seed": seed, "views": len(cap.names), "registered": out.info["registered"], **cfg,
            "reproj_px": out.info["mean_reprojection_error_px"], "points": out.info["points"],
            "rot_mean": rot.mean(), "rot_max": rot.max(), "pos_mean": 100 * pos.mean(), "pos_max": 100 * pos.max(),
            "focal_err": 100 * abs(out.info["camera_params"][0] / cap.fx - 1), "scale": s, "sfm_s": t_sfm}


def section(rows: list[dict], cmd: str) -> str:
    lines = ["<!-- sfm:begin -->", "### Structure from motion, `sfm.colmap` (issue 20 items 2, 5)", "",
             f"`{cmd}` — capture by pyvista (tests/support/captures.py), not by splatbridge, read by `images.load` "
             f"(COLMAP layout); `sfm.colmap` {SFM}, pycolmap 4.2.1 on the CPU (2 threads). Errors after a Sim(3) "
             "alignment of the camera centres to the true ones; position error as % of the scene diagonal "
             f"(part + mat). Seed {TUNE_SEED} chose the settings, seed {REPORT_SEED} is the held-out capture. "
             "Targets: ≥ 80 % registered, rotation ≤ 1°, position ≤ 1 %.", "",
             "| capture seed | role | views | size | registered | points | reproj. px | rot. mean / max ° | "
             "pos. mean / max % | focal err % | sfm s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        role = "tuning" if r["seed"] == TUNE_SEED else "held out"
        if "error" in r:
            lines.append(f"| {r['seed']} | {role} | {r['views']} | {r['width']}x{r['height']} | failed: {r['error']} "
                         f"| | | | | | {r['sfm_s']:.0f} |")
            continue
        lines.append(f"| {r['seed']} | {role} | {r['views']} | {r['width']}x{r['height']} | {r['registered']}/{r['views']} | "
                     f"{r['points']} | {r['reproj_px']:.3f} | {r['rot_mean']:.3f} / {r['rot_max']:.3f} | "
                     f"{r['pos_mean']:.3f} / {r['pos_max']:.3f} | {r['focal_err']:.3f} | {r['sfm_s']:.0f} |")
    lines += ["", "<!-- sfm:end -->"]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tiny", action="store_true", help="seconds-scale smoke run")
    args = ap.parse_args()
    cfg = TINY if args.tiny else FULL
    seeds = [REPORT_SEED] if args.tiny else [TUNE_SEED, REPORT_SEED]
    rows = []
    with tempfile.TemporaryDirectory(prefix="splat_sfm_") as tmp:
        for s in seeds:
            r = run(cfg, s, Path(tmp))
            print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}, flush=True)
            rows.append(r)
    cmd = "python benchmarks/photos_sfm.py" + (" --tiny" if args.tiny else "")
    write_marked(HERE / "results" / ("photos_tiny.md" if args.tiny else "photos.md"), "sfm", section(rows, cmd),
                 "## Photos in (issue 20)\n\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
