"""Peak memory of extract.delaunay at 100 k and 1 M Gaussians (issue 18: bounded memory, documented).

Synthetic scene: N flat Gaussians on a sphere of radius 50 mm (tangent σ from the spacing, σ_n = 0.1 σ_t),
orbit cameras (cameras.orbit defaults but 12 views). Each N runs in a fresh process (its own VmHWM);
the table says the peak RSS of the whole process, the Python + torch + Warp baseline before the call,
the tet point count after thinning (max_points) and the time.

    python benchmarks/extract_delaunay_memory.py              # 100 k and 1 M
    python benchmarks/extract_delaunay_memory.py --n 20000    # quick
    python benchmarks/extract_delaunay_memory.py --points-only --n 1000000 --no-write
        # only the O(N) stage (tet points + box filter + voxel thinning), fresh process, same code as the node
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "extract.md"
MARKER = "## extract.delaunay peak memory (issue 18)"


def _vmhwm_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return float(line.split()[1]) / 1024.0
    return float("nan")


def sphere_gaussians(n: int, radius: float = 50.0, seed: int = 0):
    from splatbridge.artifacts import Gaussians
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    nrm = p / np.linalg.norm(p, axis=1, keepdims=True)
    a = np.where(np.abs(nrm[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    t1 = np.cross(nrm, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    R = np.stack([t1, np.cross(nrm, t1), nrm], 2)
    q = Rotation.from_matrix(R).as_quat()
    s = 1.2 * np.sqrt(4 * np.pi * radius**2 / n)
    ls = np.log(np.array([[s, s, 0.1 * s]])).repeat(n, 0)
    return Gaussians(radius * nrm, ls, np.concatenate([q[:, 3:], q[:, :3]], 1), np.full(n, 3.0), np.zeros((n, 1, 3)),
                     units="mm")


def _child(n: int) -> dict:
    from splatbridge.artifacts import Mesh
    from splatbridge.nodes.extract import delaunay as D
    from splatbridge.nodes.cameras.orbit import orbit

    g = sphere_gaussians(n)
    box = Mesh(np.array([[-50, -50, -50], [50, 50, 50], [50, -50, 0.0]]), np.array([[0, 1, 2]]), units="mm")
    cams = orbit(box, n_views=12)
    base = _vmhwm_mb()
    counts = {}
    orig = D.level_surface

    def spy(points, field, *, n_bisect, n_outside=0):
        counts["points"] = len(points)
        return orig(points, field, n_bisect=n_bisect, n_outside=n_outside)

    D.level_surface = spy
    t0 = time.perf_counter()
    m = D.delaunay(g, cams)
    return {"n": n, "seconds": time.perf_counter() - t0, "peak_mb": _vmhwm_mb(), "base_mb": base,
            "points": counts.get("points"), "faces": len(m.faces)}


def _child_points(n: int) -> dict:
    """Peak RSS of extract.delaunay's O(N) point stage alone (what grows with N besides the rasteriser)."""
    from splatbridge.nodes.cameras.orbit import orbit
    from splatbridge.nodes.extract import delaunay as D
    from splatbridge.nodes.extract.views import intrinsics_of, opacities, scene_box
    from splatbridge.artifacts import Mesh

    g = sphere_gaussians(n)
    box = Mesh(np.array([[-50, -50, -50], [50, 50, 50], [50, -50, 0.0]]), np.array([[0, 1, 2]]), units="mm")
    cams = orbit(box, n_views=12)
    keep = opacities(g) >= 0.1
    lo, hi = scene_box(g)
    dist = np.linalg.norm(cams.c2w[:, :3, 3] - 0.5 * (lo + hi), axis=1).mean()
    footprint = float(dist / (2.0 * intrinsics_of(cams)[:, 0].mean()))  # render_scale 2, as the node
    base = _vmhwm_mb()
    t0 = time.perf_counter()
    pad = 0.05 * np.linalg.norm(hi - lo)
    P = D.tet_points(g, keep, 3.0)
    P = P[np.all((P >= lo - pad) & (P <= hi + pad), axis=1)]
    sel = D.thin(P, 200_000 - 8, cell0=0.25 * footprint)
    return {"n": n, "seconds": time.perf_counter() - t0, "peak_mb": _vmhwm_mb(), "base_mb": base,
            "points": int(len(sel)), "faces": 0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="*", default=[100_000, 1_000_000])
    ap.add_argument("--child", type=int, default=None)
    ap.add_argument("--points-only", action="store_true", help="measure only the O(N) point stage")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--tiny", action="store_true", help="one small N, nothing written (CI smoke run)")
    a = ap.parse_args(argv)
    if a.tiny:
        a.n, a.no_write = [2000], True
    if a.child is not None:
        print(json.dumps(_child_points(a.child) if a.points_only else _child(a.child)))
        return 0
    rows = []
    for n in a.n:
        out = subprocess.run([sys.executable, __file__, "--child", str(n)] + (["--points-only"] if a.points_only else []),
                             capture_output=True, text=True)
        if out.returncode:
            print(out.stderr[-3000:])
            return 1
        r = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(f"| {r['n']} | {r['points']} | {r['peak_mb']:.0f} | {r['base_mb']:.0f} | "
                    f"{r['peak_mb'] - r['base_mb']:.0f} | {r['faces']} | {r['seconds']:.1f} |")
        print(rows[-1], flush=True)
    table = ("| Gaussians | tet points (after thinning) | peak RSS MB | RSS before the call MB | added by extract.delaunay MB "
             "| faces | s |\n|---|---|---|---|---|---|---|\n" + "\n".join(rows))
    print(table)
    if not a.no_write and not a.points_only:
        text = RESULTS.read_text() if RESULTS.exists() else ""
        head, _, rest = text.partition(MARKER)
        tail = rest.split("\n## ", 1)[1] if "\n## " in rest else ""
        body = (f"{MARKER}\n\n`python benchmarks/extract_delaunay_memory.py`: N flat Gaussians on a 50 mm sphere, 12 "
                "orbit views of 256², extract.delaunay defaults "
                "(max_points 200 k). Fresh process per N.\n\n" + table + "\n")
        RESULTS.write_text(head.rstrip() + "\n\n" + body + ("\n## " + tail if tail else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
