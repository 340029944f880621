"""Ground-truth mesh renderer (render.mesh) speed: Warp BVH ray casting vs trimesh, 1 vs 2 threads.

    python benchmarks/mesh_render.py          # full size: ~300 k faces, 24 views of 512x512
    python benchmarks/mesh_render.py --tiny   # seconds (CI smoke test); prints, writes no results file

Peers run in the same process on the same rays: trimesh's ``intersects_first`` (rtree + numpy
Möller–Trumbore; Embree as well when ``embreex`` is installed). The full run writes its figures to
benchmarks/results/mesh_render.md.
"""

from __future__ import annotations

import argparse
import platform
import threading
import time
from pathlib import Path

import numpy as np
import trimesh

from splatbridge.artifacts import Mesh
from splatbridge.nodes.cameras.orbit import bounding_ball, orbit_cameras
from splatbridge.nodes.render.mesh_render import MeshRaycaster, default_threads, mesh_albedo


def scene(tiny: bool) -> Mesh:
    """A torus (part 0) threaded by a sphere (part 1): curved, self-occluding, two parts."""
    n = 24 if tiny else 512
    torus = trimesh.creation.torus(major_radius=1.0, minor_radius=0.35, major_sections=n, minor_sections=n // 2)
    ball = trimesh.creation.icosphere(subdivisions=2 if tiny else 5, radius=0.5)
    ball.apply_translation([1.0, 0.0, 0.0])
    v = np.concatenate([torus.vertices, ball.vertices])
    f = np.concatenate([torus.faces, ball.faces + len(torus.vertices)])
    part = np.r_[np.zeros(len(torus.faces)), np.ones(len(ball.faces))]
    return Mesh(v, f, face_part=part, part_names=["torus", "ball"], part_colors=[[0.8, 0.3, 0.2], [0.2, 0.5, 0.8]])


def best_of(fn, repeat: int):
    """(best wall s, process CPU s of that run, last output)."""
    runs, out = [], None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        runs.append((time.perf_counter() - t0, time.process_time() - c0))
    wall, cpu = min(runs)
    return wall, cpu, out


def gil_probe(render_once) -> tuple[float, float]:
    """(CPU s the main thread's pure-Python loop got, CPU s of the rest) while a render ran in a thread.

    If Warp's CPU launch held the GIL the loop would be frozen for the kernel's duration (≈ 0 s);
    comparable numbers prove the launch runs concurrently with Python, hence with other launches.
    """
    done = threading.Event()

    def bg():
        render_once()
        done.set()

    th = threading.Thread(target=bg)
    t0, p0 = time.thread_time(), time.process_time()
    th.start()
    n = 0
    while not done.is_set():
        n += 1
    main = time.thread_time() - t0
    th.join()
    return main, time.process_time() - p0 - main


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--out", default=None, help="results markdown (default benchmarks/results/mesh_render.md; "
                                                "not written with --tiny unless given)")
    args = ap.parse_args(argv)
    tiny = args.tiny
    views, size, repeat = (2, 64, 1) if tiny else (24, 512, 2)
    peer_rays = 400 if tiny else 4000
    peer_chunk = 200  # trimesh lists every (ray, bbox-overlapping triangle) candidate: chunk to bound memory

    mesh = scene(tiny)
    c, r = bounding_ball(mesh)
    cams = orbit_cameras(c, r, n_views=views, width=size, height=size, fov_deg=45.0)
    fc, vc = mesh_albedo(mesh)
    t0 = time.perf_counter()
    caster = MeshRaycaster(mesh.vertices, mesh.faces, face_colors=fc, vertex_colors=vc, face_part=mesh.face_part)
    t_build = time.perf_counter() - t0
    render = lambda threads, ss=1: caster.render(cams.w2c, cams.fx, cams.fy, cams.cx, cams.cy, size, size,  # noqa: E731
                                                 supersample=ss, threads=threads)
    render(1)  # warm-up (kernel load)
    n_cores = default_threads()
    results = {}
    for ss in (1, 2):
        t1, c1, out1 = best_of(lambda ss=ss: render(1, ss), repeat)
        t2, c2, out2 = best_of(lambda ss=ss: render(2, ss), repeat)
        assert all(np.array_equal(out1[k], out2[k]) for k in out1), "thread count changed the result"
        rays = views * size * size * (1 + (ss * ss if ss > 1 else 0))
        results[ss] = {"t1": t1, "t2": t2, "c1": c1, "c2": c2, "rays": rays, "hit": float(out1["alpha"].mean())}
        print(f"supersample={ss}: 1 thread {t1:.3f} s (cpu {c1:.3f}), 2 threads {t2:.3f} s (cpu {c2:.3f})", flush=True)
        del out1, out2

    gil_main, gil_render = gil_probe(lambda: render(1))
    # work balance of the 2-thread split, from per-launch CPU time (unaffected by waiting for a core):
    # the wall-time speedup on two idle cores cannot exceed total CPU / busiest worker's CPU
    st: dict = {}
    caster.render(cams.w2c, cams.fx, cams.fy, cams.cx, cams.cy, size, size, threads=2, stats=st)
    per_worker: dict = {}
    for name, cpu in st["tasks"]:
        per_worker[name] = per_worker.get(name, 0.0) + cpu
    balance_bound = sum(per_worker.values()) / max(per_worker.values())
    load = open("/proc/loadavg").read().split()[0] if Path("/proc/loadavg").exists() else "?"
    # peer: trimesh on a random subset of the same pixel-centre rays of view 0
    out = render(2)
    rng = np.random.default_rng(0)
    H = W = size
    pix = rng.choice(H * W, min(peer_rays, H * W), replace=False)
    yy, xx = np.unravel_index(pix, (H, W))
    dc = np.stack([(xx + 0.5 - cams.cx[0]) / cams.fx[0], (yy + 0.5 - cams.cy[0]) / cams.fy[0], np.ones(len(pix))], 1)
    R, t = cams.w2c[0, :3, :3], cams.w2c[0, :3, 3]
    eye = -R.T @ t
    dirs = dc @ R
    tm = mesh.to_trimesh()
    peers = {}
    intersectors = [("trimesh (rtree + numpy)", trimesh.ray.ray_triangle.RayMeshIntersector(tm))]
    try:
        from trimesh.ray import ray_pyembree

        intersectors.append(("trimesh + Embree", ray_pyembree.RayMeshIntersector(tm)))
    except Exception:  # embreex not installed: only the default peer
        pass
    for name, isect in intersectors:
        unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        t0 = time.perf_counter()
        tri = np.concatenate([isect.intersects_first(np.repeat(eye[None], len(d), 0), d)
                              for d in np.array_split(unit, max(1, len(unit) // peer_chunk))])
        dt = time.perf_counter() - t0
        print(f"{name}: {len(dirs) / dt:.0f} rays/s", flush=True)
        agree = float(np.mean((tri >= 0) == (out["face_id"][0][yy, xx] >= 0)))
        peers[name] = {"rays_per_s": len(dirs) / dt, "agree": agree}
    # ours on exactly those rays, for an apples-to-apples rate (single launch, one thread)
    t_cast, _, (tt, ff, _) = best_of(lambda: caster.cast(np.repeat(eye[None], len(dirs), 0), dirs), max(repeat, 3))
    ours_rays = len(dirs) / t_cast

    lines = [
        "## Ground-truth mesh renderer (render.mesh)",
        "",
        f"Scene: torus + sphere, {len(mesh.faces):,} faces; {views} orbit views of {size}x{size}; "
        f"BVH build {t_build * 1e3:.0f} ms. Machine: {platform.machine()}, {n_cores} usable cores"
        + (" (shared with other engineers' jobs: measured under load)" if not tiny else "") + ". Best of "
        f"{repeat}.",
        "",
        f"Load average at the end: {load}.",
        "",
        "| rays per pixel | 1 thread wall | 2 threads wall | speedup 2 vs 1 | CPU s 1 / 2 threads | rays per CPU-s "
        "| rays/s (2 threads, wall) | covered |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for ss, v in results.items():
        label = "1 (pixel centre)" if ss == 1 else f"1 + {ss}x{ss} (supersample={ss})"
        lines.append(f"| {label} | {v['t1'] * 1e3:.0f} ms | {v['t2'] * 1e3:.0f} ms | {v['t1'] / v['t2']:.2f}x | "
                     f"{v['c1']:.2f} / {v['c2']:.2f} | {v['rays'] / v['c1'] / 1e6:.2f} M | "
                     f"{v['rays'] / v['t2'] / 1e6:.2f} M | {v['hit'] * 100:.0f} % |")
    if load != "?" and float(load) > n_cores:
        lines += ["", f"Note: load average {load} on {n_cores} cores, and Linux autogroup scheduling gives each "
                  "session one share however many threads it runs, so the wall-clock 2-vs-1 thread ratios above "
                  "are noise. Use the CPU-time columns, the work-split bound and the GIL probe; rerun on an idle "
                  "machine for the wall-clock speedup."]
    lines += ["", f"Work split (2 threads, {len(st['tasks'])} launches): workers' CPU "
              + " / ".join(f"{v:.2f}" for v in sorted(per_worker.values())) + f" s, so the split allows up to "
              f"{balance_bound:.2f}x on two idle cores (CPU-time bound, not a wall-clock measurement)."]
    lines += ["", f"GIL probe: while one render ran in a worker thread, a pure-Python loop in the main thread got "
              f"{gil_main:.2f} CPU-s and the render {gil_render:.2f} CPU-s (a GIL-holding launch would leave the "
              f"loop ~0 s): " + ("launches run concurrently with Python and with each other."
                                 if gil_main > 0.3 * gil_render else "the launch appears to HOLD the GIL.")]
    lines += ["", f"Same {len(dirs):,} rays of view 0 (first hit, one thread):", "",
              "| implementation | rays/s | ratio (ours / peer) | hit/miss agreement with ours |", "|---|---|---|---|",
              f"| Warp wp.Mesh BVH (ours, `MeshRaycaster.cast`) | {ours_rays / 1e6:.2f} M | 1.0 | — |"]
    for name, v in peers.items():
        lines.append(f"| {name} | {v['rays_per_s'] / 1e3:.1f} k | {ours_rays / v['rays_per_s']:.0f}x | "
                     f"{v['agree'] * 100:.2f} % |")
    text = "\n".join(lines) + "\n"
    print(text)
    out_path = args.out or (None if tiny else str(Path(__file__).parent / "results" / "mesh_render.md"))
    if out_path:
        Path(out_path).parent.mkdir(parents=True, exist_ok=True)
        Path(out_path).write_text(text)
        print(f"wrote {out_path}")
    return {"results": results, "peers": peers, "ours_rays_per_s": ours_rays}


if __name__ == "__main__":
    main()
