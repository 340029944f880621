"""TSDF fusion + marching cubes: splatbridge's sparse Warp TSDF vs Open3D's VoxelBlockGrid, same depth maps.

Ground truth: the CAD flanged shaft (cad.template + cad.tessellate), depth maps ray-cast by render.mesh
from orbit cameras. Each (method, resolution) runs in a fresh process so its peak RSS is its own.
Chamfer-L1 (DTU, ½(acc + comp)) against the tessellated CAD from evaluate.mesh's sampler; the "floor" row
is two independent samplings of the ground truth itself.

    python benchmarks/extract.py            # 48 views of 256², 256³ and 512³
    python benchmarks/extract.py --tiny     # seconds: 8 views of 96², 64³ and 96³
Needs open3d (pip install open3d-cpu; Debian: apt-get install libusb-1.0-0) for the peer rows; without it
the peer rows say so and the rest runs.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "extract.md"


def _peak_rss_mb() -> float:
    """Peak resident set of this process (VmHWM; ru_maxrss would carry the parent's over fork+exec)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _chamfer(V, F, ref_npz, n_samples):
    from splatbridge.nodes.evaluate.mesh_metrics import compare

    r = np.load(ref_npz)
    if len(F) == 0:
        return {"chamfer_l1": float("nan"), "fscore_1pct": float("nan")}
    return compare(V, F, r["V"], r["F"], n_samples=n_samples, seed=0, tau_fractions=[0.01])


def _run_ours(data, res, ref_npz, n_samples, q):
    from splatbridge.nodes.extract import fusion

    d = np.load(data)
    rss0 = _peak_rss_mb()
    t0 = time.perf_counter()
    vol = fusion.integrate(d["depth"], d["w2c"], d["K"], bbox_min=d["lo"], bbox_max=d["hi"],
                           voxel_size=float((d["hi"] - d["lo"]).max() / res))
    t1 = time.perf_counter()
    V, F = fusion.extract_surface(vol)
    t2 = time.perf_counter()
    m = _chamfer(V, F, ref_npz, n_samples)
    q.put({"integrate_s": t1 - t0, "extract_s": t2 - t1, "rss_mb": _peak_rss_mb(), "rss0_mb": rss0,
           "volume_mb": vol.nbytes / 2**20, "dense_mb": float(np.prod(vol.dims)) * 8 / 2**20, "bricks": vol.n_bricks, "faces": len(F),
           "chamfer": m["chamfer_l1"], "fscore": m["fscore_1pct"]})


def _run_open3d(data, res, ref_npz, n_samples, q, block_count):
    try:
        import open3d as o3d
        import open3d.core as o3c
    except ImportError as exc:
        q.put({"error": f"open3d not installed ({exc}); pip install open3d-cpu"})
        return
    d = np.load(data)
    voxel = float((d["hi"] - d["lo"]).max() / res)
    dev = o3c.Device("CPU:0")
    rss0 = _peak_rss_mb()
    t0 = time.perf_counter()
    vbg = o3d.t.geometry.VoxelBlockGrid(attr_names=("tsdf", "weight"), attr_dtypes=(o3c.float32, o3c.float32),
                                        attr_channels=((1), (1)), voxel_size=voxel, block_resolution=8,
                                        block_count=block_count, device=dev)
    for c in range(len(d["depth"])):
        fx, fy, cx, cy = d["K"][c]
        # Open3D puts pixel centres at integer coordinates; ours are at +0.5
        K = o3c.Tensor(np.array([[fx, 0, cx - 0.5], [0, fy, cy - 0.5], [0, 0, 1]]), o3c.float64)
        E = o3c.Tensor(np.ascontiguousarray(d["w2c"][c]), o3c.float64)
        depth = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(d["depth"][c]))).to(dev)
        blocks = vbg.compute_unique_block_coordinates(depth, K, E, depth_scale=1.0, depth_max=1e6,
                                                      trunc_voxel_multiplier=5.0)
        vbg.integrate(blocks, depth, K, E, depth_scale=1.0, depth_max=1e6, trunc_voxel_multiplier=5.0)
    t1 = time.perf_counter()
    mesh = vbg.extract_triangle_mesh(weight_threshold=1.0).to_legacy()
    t2 = time.perf_counter()
    V, F = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.triangles, np.int64)
    m = _chamfer(V, F, ref_npz, n_samples)
    q.put({"integrate_s": t1 - t0, "extract_s": t2 - t1, "rss_mb": _peak_rss_mb(), "rss0_mb": rss0,
           "faces": len(F), "chamfer": m["chamfer_l1"], "fscore": m["fscore_1pct"]})


def _in_child(fn, *args, **kw):
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=fn, args=(*args, q), kwargs=kw)
    p.start()
    out = q.get()
    p.join()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tiny", action="store_true", help="seconds-long smoke run (CI)")
    ap.add_argument("--no-write", action="store_true", help="do not write benchmarks/results/extract.md")
    a = ap.parse_args(argv)
    n_views, size, resolutions, n_samples = (8, 96, (64, 96), 20_000) if a.tiny else (48, 256, (256, 512), 200_000)

    from splatbridge.nodes.cad import build_template
    from splatbridge.nodes.cad.tessellate import tessellate
    from splatbridge.nodes.evaluate.mesh_metrics import compare
    from splatbridge.nodes.cameras.orbit import orbit_cameras
    from splatbridge.nodes.render.mesh_render import render_mesh

    ref = tessellate(build_template("flanged_shaft"), tolerance=0.01)
    lo, hi = ref.vertices.min(0), ref.vertices.max(0)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    cams = orbit_cameras((lo + hi) / 2, radius, n_views=n_views, width=size, height=size)
    t = time.perf_counter()
    depth = render_mesh(ref, cams, light="none").depth.astype(np.float32)
    t_render = time.perf_counter() - t
    K = np.stack([cams.fx, cams.fy, cams.cx, cams.cy], 1)
    floor = compare(ref.vertices, ref.faces, ref.vertices, ref.faces, n_samples=n_samples, seed=1,
                    tau_fractions=[0.01])["chamfer_l1"]
    rows = []
    with tempfile.TemporaryDirectory(prefix="sb-bench-extract-") as tmp:
        data, ref_npz = os.path.join(tmp, "views.npz"), os.path.join(tmp, "ref.npz")
        np.savez(data, depth=depth, w2c=cams.w2c, K=K, lo=lo, hi=hi)
        np.savez(ref_npz, V=ref.vertices, F=ref.faces)
        for res in resolutions:
            for name, fn, kw in (("splatbridge (Warp bricks)", _run_ours, {}),
                                 ("Open3D VoxelBlockGrid", _run_open3d, {"block_count": 5000 if a.tiny else 60000})):
                r = _in_child(fn, data, res, ref_npz, n_samples, **kw)
                r.update(method=name, res=res)
                rows.append(r)
                print(json.dumps(r), flush=True)
    load = os.getloadavg()[0]
    lines = [f"## Extraction: TSDF fusion + marching cubes ({'tiny' if a.tiny else 'full'} run)", "",
             f"Flanged shaft (CAD, bbox diagonal {2 * radius:.1f} mm), {n_views} depth maps of {size}² ray-cast by "
             f"render.mesh ({t_render:.2f} s); Chamfer-L1 (DTU ½(acc+comp), {n_samples} samples a side) vs the "
             f"tessellated CAD; the ground truth against itself gives {floor:.4f} mm (sampling floor). "
             f"Each row in its own process; peak RSS includes the interpreter and imports. "
             f"Measured with load average {load:.1f} on {os.cpu_count()} cores"
             + (" (shared machine: times are inflated, ratios in the same run are what counts)." if load > 1.5 else "."),
             "", "| grid | method | integrate s | extract s | total s | peak RSS MB | faces | Chamfer-L1 mm | F@1% |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['res']}³ | {r['method']} | {r['error']} | | | | | | |")
            continue
        lines.append(f"| {r['res']}³ | {r['method']} | {r['integrate_s']:.2f} | {r['extract_s']:.2f} | "
                     f"{r['integrate_s'] + r['extract_s']:.2f} | {r['rss_mb']:.0f} | {r['faces']} | "
                     f"{r['chamfer']:.4f} | {r['fscore']:.4f} |")
    for res in resolutions:
        ours = next(r for r in rows if r["res"] == res and r["method"].startswith("splatbridge"))
        peer = next(r for r in rows if r["res"] == res and r["method"].startswith("Open3D"))
        if "error" not in peer:
            lines.append("")
            lines.append(f"- {res}³: time ratio ours/Open3D = "
                         f"{(ours['integrate_s'] + ours['extract_s']) / (peer['integrate_s'] + peer['extract_s']):.2f} "
                         f"(target ≤ 2), Chamfer ratio = {ours['chamfer'] / peer['chamfer']:.3f} (target ≤ 1); "
                         f"our sparse volume holds {ours['bricks']} bricks = {ours['volume_mb']:.0f} MB "
                         f"(a dense tsdf+weight grid over the same box: {ours['dense_mb']:.0f} MB)")
    text = "\n".join(lines) + "\n"
    print(text)
    if not a.no_write and not a.tiny:
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
