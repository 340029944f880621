"""How much of a part's surface any cameras.orbit rig can see: ray-cast depth of the CAD mesh itself (render.mesh),
back-projected, against 50 k area samples (seed 0); a sample is seen when a depth point lies within 0.5 % / 1 %
of the bbox diagonal. Bounds what any depth-fusion extractor can recover from orbit views (issue 18).

    python benchmarks/extract_coverage.py pipe_elbow block_with_hole     # 24 / 96 / 384 views of 256²
    python benchmarks/extract_coverage.py --tiny                          # CI: one part, 8 views of 64²
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def coverage(name: str, n_views: int, size: int, n_ref: int = 50_000) -> tuple[float, float]:
    import trimesh
    from scipy.spatial import cKDTree

    from extract_defaults import part_mesh
    from splatbridge.nodes.cameras.orbit import orbit
    from splatbridge.nodes.extract.fusion import backproject
    from splatbridge.nodes.extract.views import intrinsics_of
    from splatbridge.nodes.render.mesh_render import render_mesh

    m = part_mesh(name)
    pts, _ = trimesh.sample.sample_surface(trimesh.Trimesh(m.vertices, m.faces, process=False), n_ref, seed=0)
    diag = float(np.linalg.norm(np.ptp(m.vertices, 0)))
    cams = orbit(m, n_views=n_views, width=size, height=size)
    rs = render_mesh(m, cams, light="none")
    K = intrinsics_of(cams)
    P = np.concatenate([backproject(rs.depth[c], cams.w2c[c], K[c], rs.alpha[c] > 0.5) for c in range(n_views)])
    d, _ = cKDTree(P).query(pts, workers=2)
    return float((d < 0.005 * diag).mean()), float((d < 0.01 * diag).mean())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", default=["pipe_elbow", "block_with_hole"])
    ap.add_argument("--tiny", action="store_true")
    a = ap.parse_args(argv)
    runs = [("torus_ring", 8, 64)] if a.tiny else [(p, v, 256) for p in a.parts for v in (24, 96, 384)]
    print("| part | views | seen @0.5 % diag | seen @1 % diag |\n|---|---|---|---|")
    for part, views, size in runs:
        s05, s1 = coverage(part, views, size, 5000 if a.tiny else 50_000)
        print(f"| {part} | {views} × {size}² | {s05:.4f} | {s1:.4f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
