"""Every shipped graph validates, and runs end to end at a tiny size (each graph's own params shrunk), twice,
in two fresh processes with two fresh caches: every node must give the same digest both times."""

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from splatbridge.graph import load_graph, shipped_graphs
from splatbridge.registry import get_registry

# per-graph params small enough for CI; every shipped graph must appear here (the test below checks)
TINY = {
    "quickstart": {"params": {"n": 2000, "views": 4, "size": 48}, "nodes": {"surface": {"params": {"resolution": 48}},
                                                                           "geometry": {"params": {"n_samples": 5000}}}},
    "bridge": {"params": {"n": 3000, "views": 6, "size": 48, "iterations": 20, "test_every": 3, "resolution": 64, "rn": 4000},
               "nodes": {"primitives": {"params": {"min_points": 0.02}}, "geometry": {"params": {"n_samples": 20000}},
                         "surface": {"params": {"unseen_views": 2}}}},  # fewer, larger faces: the fuse stays far inside its CPU budget; 6 views: disks only where <= 2 see (the graph's 12 of 24 would make every Gaussian a disk)
    "cad_gearbox": {},
    "cad_reverse": {"params": {"n": 4000}},
    "cad_to_gaussians_parts": {"params": {"n": 2000, "views": 6, "size": 48, "iterations": 20, "test_every": 3}},
    "mesh_to_gaussians": {"params": {"n": 2000, "views": 6, "size": 48, "iterations": 20, "test_every": 3}},
    "gaussians_to_mesh": {"params": {"n": 3000, "views": 6, "size": 48, "iterations": 20, "resolution": 64,
                                     "metric_samples": 5000},
                          "nodes": {"poisson": {"params": {"depth": 6}}, "centers": {"params": {"depth": 6}},
                                    "surfels": {"params": {"depth": 6}}, "levelset": {"params": {"resolution": 48}}}},
    "2dgs": {"params": {"n": 3000, "views": 6, "size": 48, "iterations": 20, "test_every": 3, "resolution": 64},
             "nodes": {"fitted": {"params": {"distortion_from": 5, "depth_normal_from": 10}},
                       "score_tsdf": {"params": {"n_samples": 20000}}, "score_surfels": {"params": {"n_samples": 20000}}}},
    "robot_arm_deform": {"params": {"n": 2000, "views": 4, "size": 48}},
    "textured_asset": {"params": {"asset": str(Path(__file__).parents[1] / "graphs/assets/textured_crate.glb"), "n": 1500,
                                  "views": 4, "size": 48, "iterations": 20, "test_every": 2}},
    "photos_to_cad": {"params": {"path": str(Path(__file__).parent / "data/captures/bracket64/nerf"), "iterations": 30,
                                 "hull": 24, "resolution": 48, "rn": 3000},
                      "nodes": {"primitives": {"params": {"min_points": 0.02}}}},
    "sweeps/photos_cameras": {"params": {"path": str(Path(__file__).parent / "data/captures/bracket64/nerf"),
                                         "iterations": 30, "hull": 24, "resolution": 48}},
    "sdf": {"params": {"views": 6, "size": 32, "steps": 30, "resolution": 32},
            "nodes": {"sdf": {"params": {"rays": 128, "hull_steps": 10, "log2_table": 12, "occupancy_resolution": 16}},
                      "score": {"params": {"n_samples": 5000, "quality": False}}}},
    "sdf_images": {"params": {"path": str(Path(__file__).parent / "data/captures/bracket64/nerf"), "steps": 30, "resolution": 32},
                   "nodes": {"sdf": {"params": {"rays": 128, "hull_steps": 10, "log2_table": 12, "occupancy_resolution": 16}}}},
    "sweeps/sampler_x_count": {"params": {"n": 1000}},
    "sweeps/ransac_epsilon": {"params": {"n": 4000}},
    "sweeps/extractor_x_views": {"params": {"n": 3000, "views": 4, "size": 48},
                                 "nodes": {"geometry": {"params": {"n_samples": 10000}}}},
    "sweeps/tsdf_voxel": {"params": {"n": 3000, "views": 4, "size": 48}, "nodes": {"geometry": {"params": {"n_samples": 10000}}}},
    "sweeps/extract_table": {"params": {"n": 2000, "views": 4, "size": 48, "iterations": 10, "metric_samples": 5000},
                             "nodes": {"dmtet": {"params": {"resolution": 24, "iterations": 5}},
                                       "levelset": {"params": {"resolution": 48}},
                                       "poisson": {"params": {"depth": 6}}, "surfels": {"params": {"depth": 6}}}},
}
GRAPHS = shipped_graphs()
MANIFEST_ROOT = Path(tempfile.gettempdir()) / f"splatbridge-test-manifests-{os.getuid()}"  # keyed by sources


def test_every_shipped_graph_has_a_tiny_config():
    assert set(GRAPHS) <= set(TINY), f"add tiny params for {sorted(set(GRAPHS) - set(TINY))}"


@pytest.mark.parametrize("name", sorted(GRAPHS))
def test_graph_validates(name):
    g = load_graph(GRAPHS[name], registry=get_registry())
    assert g.order and g.outputs and g.description


# one run in a fresh interpreter: {node: [key, digest, status]} as JSON on the last line of stdout
_RUN_ONE = """
import json, sys
sys.path.insert(0, sys.argv[4])
from test_graphs import TINY, GRAPHS
from splatbridge.cache import Cache
from splatbridge.graph import load_graph
from splatbridge.manifest import registry
from splatbridge.runner import run_graph
name = sys.argv[1]
g = load_graph(GRAPHS[name], overrides=TINY.get(name), registry=registry())  # imports only the graph's ops
res = run_graph(g, cache=Cache(sys.argv[2]), run_dir=sys.argv[3], keep_going=True)
print(json.dumps({n: [r.key, r.digest, r.status, r.hit, r.error] for n, r in res.records.items()}))
"""


def _run_fresh(name: str, root: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONHASHSEED"}  # each process its own hash seed
    # the node cache is fresh (argv); the op manifest is shared, so each process imports only its graph's ops
    env["SPLATBRIDGE_CACHE"] = str(MANIFEST_ROOT)
    proc = subprocess.run([sys.executable, "-c", _RUN_ONE, name, str(root / "cache"), str(root / "run"),
                           str(Path(__file__).parent)], capture_output=True, text=True, env=env, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])
