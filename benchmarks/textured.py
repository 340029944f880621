"""Textured assets benchmark (issue 23): colour from textures through sampling, Gaussian init and fitting.

    python benchmarks/textured.py            # 3 textured assets, graphs/mesh_to_gaussians.yaml settings
    python benchmarks/textured.py --tiny     # seconds (CI smoke test), writes fit_tiny.md
    python benchmarks/textured.py --no-fit   # initial-Gaussian numbers only
    python benchmarks/textured.py --assets truck duck   # a subset (rows of other assets are kept, see ROWS)

Assets (no downloads): pymeshlab's public textured bunny (OBJ + MTL + 512² PNG, shipped in its wheel), a
globe (UV sphere, 1000×500 procedural texture, written as GLB by trimesh, an independent writer), a crate
(box with per-face UVs and threejs-materials' 1024² oak colour map, also via trimesh GLB) and a can
(cylinder, OBJ + MTL written here, threejs-materials' ash colour map with a red label band). Each is loaded
through ``mesh.load`` and run through the ops of graphs/textured_asset.yaml: poisson_disk -> from_samples
(SH 0) -> render.gaussians, scored against ``render.mesh`` unlit (light none: the albedo the colours should
reproduce, masked to the object) before any fitting; then fit.gaussians on lit renders (light fixed) with
the standard settings (1500 steps, 24 train + 8 held-out views at 128²), scored on the held-out views.
For reference, the same initial Gaussians with the colour dropped (what the pipeline did before: grey).
No parameter was tuned on these assets (all defaults are those of graphs/mesh_to_gaussians.yaml, set on
the gearbox); the seed is fixed (SEED). Section "Textured assets" of benchmarks/results/fit.md.
Two public glTF sample models join them (tests/data/assets, attribution in LICENSE.md there): the Cesium
Milk Truck (2048² JPEG atlas, 3624 triangles, 4 parts) and the Khronos Duck (512² PNG, 4212 triangles).
Each run stores its rows in ROWS (keyed by settings), so assets can be run one at a time (--assets) and
the table lists every asset measured with the same settings; each row reports wall and CPU seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent / "support"))
from sections import write_section  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

from splatbridge.nodes.cameras.orbit import orbit  # noqa: E402
from splatbridge.nodes.evaluate.image_metrics import images  # noqa: E402
from splatbridge.nodes.fit import FitConfig, fit_gaussians  # noqa: E402
from splatbridge.nodes.gaussians.initialize import from_samples  # noqa: E402
from splatbridge.nodes.mesh.io import MeshReadWarning, load  # noqa: E402
from splatbridge.nodes.render.mesh_render import render_mesh  # noqa: E402
from splatbridge.nodes.render.nodes import render_gaussians  # noqa: E402
from splatbridge.nodes.sample.poisson import poisson_disk  # noqa: E402

SEED = 0
FULL = dict(n=20000, views=32, size=128, iterations=1500, test_every=4, densify_every=200, densify_from=200)
TINY = dict(n=1500, views=8, size=48, iterations=40, test_every=4, densify_every=20, densify_from=20)
SITE = Path(np.__file__).resolve().parents[1]
BUNNY = SITE / "pymeshlab/tests/sample_meshes/bunny10k_textured.obj"
OAK = SITE / "threejs_materials/pbr_properties/_assets/oak/color.png"
ASH = SITE / "threejs_materials/pbr_properties/_assets/ash/color.png"
MARK = "<!-- textured.py -->"
ASSETS = ROOT / "tests/data/assets"
ROWS = ROOT / "benchmarks/results/textured_rows.json"


def _globe_texture(H=500, W=1000) -> np.ndarray:
    """Smooth 'continents' (a sum of seeded sinusoids thresholded softly) with latitude bands."""
    rng = np.random.default_rng(SEED)
    jj, ii = np.mgrid[0:H, 0:W]
    lon, lat = 2 * np.pi * (ii + 0.5) / W, np.pi * ((jj + 0.5) / H - 0.5)
    h = sum(rng.normal() * np.sin(k * lon + rng.uniform(0, 6.3)) * np.cos(k2 * lat + rng.uniform(0, 6.3))
            for k, k2 in zip(rng.integers(1, 6, 8), rng.integers(1, 6, 8)))
    land = 1 / (1 + np.exp(-4 * h))
    rgb = land[..., None] * np.array([0.35, 0.6, 0.2]) + (1 - land[..., None]) * np.array([0.1, 0.25, 0.65])
    rgb[np.abs(lat) > 1.3] = 0.92  # ice caps
    return np.round(rgb * 255).astype(np.uint8)


def _write_globe(d: Path) -> Path:
    import trimesh
    from PIL import Image

    n_lon, n_lat, r = 64, 32, 50.0
    lon = np.linspace(0, 2 * np.pi, n_lon + 1)
    lat = np.linspace(-np.pi / 2, np.pi / 2, n_lat + 1)
    LO, LA = np.meshgrid(lon, lat)
    V = r * np.stack([np.cos(LA) * np.cos(LO), np.cos(LA) * np.sin(LO), np.sin(LA)], -1).reshape(-1, 3)
    uv = np.stack([LO / (2 * np.pi), LA / np.pi + 0.5], -1).reshape(-1, 2)
    F = []
    for j in range(n_lat):
        for i in range(n_lon):
            a, b = j * (n_lon + 1) + i, j * (n_lon + 1) + i + 1
            c, e = a + n_lon + 1, b + n_lon + 1
            if j > 0:
                F.append([a, b, e])
            if j < n_lat - 1:
                F.append([a, e, c])
    mat = trimesh.visual.material.PBRMaterial(baseColorTexture=Image.fromarray(_globe_texture()))
    m = trimesh.Trimesh(V / 1000.0, np.array(F), visual=trimesh.visual.TextureVisuals(uv=uv, material=mat), process=False)
    m.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))  # z-up -> glTF y-up
    path = d / "globe.glb"
    m.export(path)
    return path


def _write_crate(d: Path) -> Path:
    """A 60×40×30 mm box, each face mapped to the whole oak texture (24 vertices, per-face UVs)."""
    import trimesh
    from PIL import Image

    size = np.array([60.0, 40.0, 30.0]) / 2
    V, F, UV = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u_ax, v_ax = [a for a in range(3) if a != axis]
            quad = []
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis], p[u_ax], p[v_ax] = sign, du, dv
                quad.append(p * size)
                UV.append([(du + 1) / 2, (dv + 1) / 2])
            k = len(V)
            V += quad
            tri = [[k, k + 1, k + 2], [k, k + 2, k + 3]]
            n = np.cross(quad[1] - quad[0], quad[2] - quad[0])
            F += tri if n[axis] * sign > 0 else [t[::-1] for t in tri]
    with Image.open(OAK) as im:
        img = im.convert("RGB").resize((512, 512), Image.BOX)  # 1024² -> 512² keeps the benchmark light
    mat = trimesh.visual.material.PBRMaterial(baseColorTexture=img)
    m = trimesh.Trimesh(np.array(V) / 1000.0, np.array(F), visual=trimesh.visual.TextureVisuals(uv=np.array(UV), material=mat),
                        process=False)
    m.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    path = d / "crate.glb"
    m.export(path)
    return path


def _write_can(d: Path) -> Path:
    """A closed cylinder (r 20 mm, h 50 mm) with threejs-materials' ash colour map around its side and
    a procedural label band; the caps use the image's centre (written as OBJ + MTL + PNG by hand)."""
    from PIL import Image

    with Image.open(ASH) as im:
        img = np.asarray(im.convert("RGB").resize((512, 256), Image.BOX)).copy()
    img[96:160] = (0.35 * img[96:160] + 0.65 * np.array([200, 30, 40])).astype(np.uint8)  # a red label band
    Image.fromarray(img).save(d / "can.png")
    n, r, h = 48, 20.0, 50.0
    lines = ["mtllib can.mtl", "usemtl can"]
    a = np.linspace(0, 2 * np.pi, n + 1)
    for z in (0.0, h):
        lines += [f"v {r * np.cos(t):.6f} {r * np.sin(t):.6f} {z}" for t in a]
    lines += [f"v 0 0 0", f"v 0 0 {h}"]
    lines += [f"vt {i / n:.6f} {j}" for j in (0, 1) for i in range(n + 1)] + ["vt 0.5 0.5"]
    tc = 2 * (n + 1) + 1
    for i in range(n):
        b0, b1, t0, t1 = i + 1, i + 2, n + 1 + i + 1, n + 1 + i + 2
        lines += [f"f {b0}/{b0} {b1}/{b1} {t1}/{t1}", f"f {b0}/{b0} {t1}/{t1} {t0}/{t0}"]
        lines += [f"f {2 * n + 3}/{tc} {b1}/{tc} {b0}/{tc}", f"f {2 * n + 4}/{tc} {t0}/{tc} {t1}/{tc}"]
    (d / "can.obj").write_text("\n".join(lines) + "\n")
    (d / "can.mtl").write_text("newmtl can\nKd 1 1 1\nmap_Kd can.png\n")
    return d / "can.obj"


NAMES = ["bunny (pymeshlab OBJ+MTL)", "globe (GLB, procedural 1000x500)", "crate (GLB, threejs-materials oak)",
         "can (OBJ+MTL, threejs-materials ash)", "truck (Cesium Milk Truck GLB)", "duck (Khronos Duck GLB)"]


def assets(d: Path, only: list[str] | None = None) -> dict[str, Path]:
    """Name -> path (procedural assets written into ``d``); ``only``: the names whose first word is listed."""
    makers = [lambda: BUNNY, lambda: _write_globe(d), lambda: _write_crate(d), lambda: _write_can(d),
              lambda: ASSETS / "CesiumMilkTruck.glb", lambda: ASSETS / "Duck.glb"]
    return {k: f() for k, f in zip(NAMES, makers) if not only or k.split()[0] in only}


def run_asset(path: Path, P: dict, fit: bool, antialiased: bool = False) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshReadWarning)
        mesh = load(path=str(path))
    cams = orbit(mesh, n_views=P["views"], width=P["size"], height=P["size"])
    samples = poisson_disk(mesh, n=P["n"], seed=SEED)
    init = from_samples(samples, sh_degree=0)
    unlit = render_mesh(mesh, cams, light="none", supersample=2)
    lit = render_mesh(mesh, cams, light="fixed", supersample=2)
    aa = dict(antialiased=True) if antialiased else {}
    pred0 = render_gaussians(init, cams, **aa)
    s0 = images(pred0, unlit, mask=True).values
    grey = from_samples(type(samples)(samples.points, samples.normals, samples.part_id, samples.face_id, samples.spacing,
                                      None, samples.part_names, samples.units, samples.frame), sh_degree=0)
    sg = images(render_gaussians(grey, cams, **aa), unlit, mask=True).values
    out = {"faces": len(mesh.faces), "texture": "x".join(map(str, mesh.textures[0].shape[1::-1])) if mesh.textured else "-",
           "init_masked": s0["psnr_masked"], "init_psnr": s0["psnr"], "grey_masked": sg["psnr_masked"]}
    if fit:
        cfg = FitConfig(iterations=P["iterations"], test_every=P["test_every"], sh_degree=0,
                        densify_from=P["densify_from"], densify_every=P["densify_every"], seed=SEED, **aa)
        res = fit_gaussians(init, cams, lit, mesh, cfg)
        s1 = images(render_gaussians(res.gaussians, cams, **aa), lit, mask=True, test_every=P["test_every"]).values
        out.update(fit_psnr=s1["psnr"], fit_masked=s1["psnr_masked"], fit_ssim=s1["ssim"], fit_train=s1["psnr_train"],
                   n_fitted=len(res.gaussians))
    out["seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.process_time() - c0
    return out


def _table(rows: dict, P: dict, fit: bool, tiny: bool, cmd: str = "", antialiased: bool = False) -> str:
    lines = ["## Textured assets (benchmarks/textured.py)", "",
             f"`python benchmarks/textured.py{' --tiny' if tiny else ''}{cmd}`: mesh.load -> sample.poisson_disk (n={P['n']}, "
             f"seed {SEED}) -> gaussians.from_samples (SH 0) -> render.gaussians{' (antialiased)' if antialiased else ''}, "
             f"{P['views']} orbit views at "
             f"{P['size']}², targets from render.mesh with 2×2 supersampling. *Init* = the initial Gaussians against "
             "unlit (albedo) renders, masked PSNR (target alpha ≥ 0.5), every view; *grey* = the same Gaussians "
             "without colour (the pipeline before issue 23). *Fit* = fit.gaussians with "
             + ("the standard settings " if P["iterations"] == FULL["iterations"] and P["n"] == FULL["n"] else "REDUCED settings ")
             + f"({P['iterations']} steps, every {P['test_every']}th view held out, SH 0) on lit renders (fixed "
             "light), scored on the held-out views. No parameter was tuned on these assets. Measured on 2 shared cores.",
             "",
             "| asset | faces | texture | init masked PSNR (dB) | grey masked PSNR (dB) |"
             + (" fit held-out PSNR (dB) | fit held-out masked PSNR (dB) | SSIM | train PSNR (dB) | Gaussians |" if fit else "")
             + " wall s | CPU s |",
             "|---|---|---|---|---|" + ("---|---|---|---|---|" if fit else "") + "---|---|"]
    for name, r in rows.items():
        line = f"| {name} | {r['faces']} | {r['texture']} | {r['init_masked']:.2f} | {r['grey_masked']:.2f} |"
        if fit:
            line += f" {r['fit_psnr']:.2f} | {r['fit_masked']:.2f} | {r['fit_ssim']:.4f} | {r['fit_train']:.2f} | {r['n_fitted']} |"
        cpu = f"{r['cpu_seconds']:.0f}" if "cpu_seconds" in r else "-"
        lines.append(line + f" {r['seconds']:.0f} | {cpu} |")
    ok0 = all(r["init_masked"] >= 24 for r in rows.values())
    lines += ["", f"Targets: init masked PSNR ≥ 24 dB on every asset -> {'met' if ok0 else 'NOT met'}"
              f" (min {min(r['init_masked'] for r in rows.values()):.2f})"
              + (f"; held-out PSNR after the fit ≥ 30 dB -> {'met' if all(r['fit_psnr'] >= 30 for r in rows.values()) else 'NOT met'}"
                 f" (min {min(r['fit_psnr'] for r in rows.values()):.2f})" if fit else "") + "."]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--no-fit", action="store_true")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--iterations", type=int, default=None, help="fit steps instead of the standard 1500 "
                    "(densification every iterations/7.5 steps, as 200 of 1500)")
    ap.add_argument("--n", type=int, default=None, help="samples instead of 20000")
    ap.add_argument("--size", type=int, default=None, help="image size instead of 128")
    ap.add_argument("--antialiased", action="store_true", help="render.gaussians / fit.gaussians antialiased=true "
                    "(opacity compensation of the 0.3 px² low-pass, as graphs/textured_asset.yaml)")
    ap.add_argument("--assets", nargs="+", default=None, help="first words of the asset names to run (bunny globe "
                    "crate can truck duck); default all")
    a = ap.parse_args(argv)
    P = dict(TINY if a.tiny else FULL)
    P.update({k: getattr(a, k) for k in ("n", "size") if getattr(a, k)})
    if a.iterations:
        P.update(iterations=a.iterations, densify_from=max(a.iterations * 2 // 15, 1),
                 densify_every=max(a.iterations * 2 // 15, 1))
    out = a.out or ROOT / "benchmarks/results" / ("fit_tiny.md" if a.tiny else "fit.md")
    cmd = "".join(f" --{k} {getattr(a, k)}" for k in ("iterations", "n", "size") if getattr(a, k)) + (" --no-fit" if a.no_fit else "")
    cmd += " --antialiased" if a.antialiased else ""
    # rows without antialiasing keep their old keys
    key = json.dumps({**P, "fit": not a.no_fit, **({"antialiased": True} if a.antialiased else {})}, sort_keys=True)
    store = json.loads(ROWS.read_text()) if ROWS.exists() and not a.tiny else {}
    kept = store.get(key, {})
    with tempfile.TemporaryDirectory(prefix="sb-textured-") as tmp:
        only = a.assets or (["bunny", "globe", "crate", "can"] if a.tiny else None)  # --tiny: suite time as before
        for name, path in assets(Path(tmp), only).items():
            kept[name] = run_asset(path, P, fit=not a.no_fit, antialiased=a.antialiased)
            print(name, {k: (round(v, 3) if isinstance(v, float) else v) for k, v in kept[name].items()}, flush=True)
            if not a.tiny:  # re-read: another run may have stored rows meanwhile
                store = json.loads(ROWS.read_text()) if ROWS.exists() else {}
                store.setdefault(key, {})[name] = kept[name]
                kept = {**store[key]}
                ROWS.write_text(json.dumps(store, indent=1, sort_keys=True) + "\n")
    rows = {k: kept[k] for k in NAMES if k in kept}
    if a.assets:
        cmd += " --assets <one at a time>"
    text = _table(rows, P, not a.no_fit, a.tiny, cmd, a.antialiased)
    write_section(out, MARK, text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
