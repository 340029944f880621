"""Every extractor returns a non-empty mesh on the test part and its metrics are computed; an extraction
that produces nothing is an error naming the cause."""

import numpy as np
import pytest

import extract_testkit as K
from splatbridge import InputError, NodeError
from splatbridge.artifacts import Gaussians
from splatbridge.nodes.evaluate.mesh_metrics import evaluate_mesh
from splatbridge.nodes.extract.delaunay import delaunay
from splatbridge.nodes.extract.dmtet import dmtet
from splatbridge.nodes.extract.levelset import opacity_levelset
from splatbridge.nodes.extract.pivoting import ball_pivoting
from splatbridge.nodes.extract.poisson import poisson
from splatbridge.nodes.extract.surfels import surfels
from splatbridge.nodes.extract.tsdf import tsdf


@pytest.fixture(scope="module")
def scene():
    tm = K.flanged_shaft()
    g = K.disc_gaussians(tm, 5000, seed=0)
    g.part_names = ["shaft", "other"]
    g.part_id = (g.means[:, 2] > 10).astype(np.int32)  # a second "part" to check id transfer
    diag = float(np.linalg.norm(tm.bounds[1] - tm.bounds[0]))
    cams = K.orbit_cameras(tm.bounds.mean(0), 1.1 * diag, n_views=6, size=96)
    return tm, g, cams, K.to_mesh(tm), diag


EXTRACTORS = {
    "tsdf": lambda g, c: tsdf(g, c, resolution=96),
    "poisson_depth": lambda g, c: poisson(g, c, depth=7, max_points=8000),
    "poisson_centers": lambda g, c: poisson(g, c, source="centers", depth=7),
    "surfels": lambda g, c: surfels(g, c, samples_per_disk=2, depth=7, max_points=8000),
    "opacity_levelset": lambda g, c: opacity_levelset(g, resolution=64),
    "ball_pivoting": lambda g, c: ball_pivoting(g),
    "delaunay": lambda g, c: delaunay(g, c, n_bisect=4),
    "dmtet": lambda g, c: dmtet(g, c, resolution=40, iterations=10, n_samples=5000),
}
# loose sanity bounds (fractions of the diagonal) for these small settings: 5000 Gaussians have a tangent
# σ of ~1.4 mm = 1.3 % of the diagonal, and 3DGS depth is biased by about one σ on tilted surfaces.
# Accuracy is asserted at full size in test_extract_tsdf_cad.py.
CHAMFER_REL_MAX = {"tsdf": 0.025, "poisson_depth": 0.025, "poisson_centers": 0.025, "surfels": 0.025,
                   "opacity_levelset": 0.04, "ball_pivoting": 0.025, "delaunay": 0.025, "dmtet": 0.03}
# dmtet: its SDF sign comes from the view opacity field, and with 6 views the visual hull keeps excess volume
# in concavities that 10 steps do not remove (accuracy mean 4.6 mm vs median 0.8 mm here)


@pytest.mark.parametrize("name", list(EXTRACTORS))
def test_extractor_returns_mesh_with_metrics(scene, name):
    tm, g, cams, ref, diag = scene
    mesh = EXTRACTORS[name](g, cams)
    assert len(mesh.faces) > 500 and mesh.units == "mm" and mesh.part_names == ["shaft", "other"]
    # part ids come from the nearest Gaussian: faces high on the shaft are part 1
    c = mesh.vertices[mesh.faces].mean(1)
    assert (mesh.face_part[c[:, 2] > 14] == 1).mean() > 0.95 and (mesh.face_part[c[:, 2] < 6] == 0).mean() > 0.95
    m = evaluate_mesh(mesh, ref, n_samples=10000, seed=0, quality=True)
    for k in ("chamfer_l1", "chamfer_sq_sum", "fscore_1pct", "fscore_0p5pct", "normal_consistency", "genus",
              "edge_ratio_mean", "aspect_ratio_mean", "watertight"):
        assert k in m.values
    assert m["chamfer_l1_rel"] < CHAMFER_REL_MAX[name], m.values
    assert m["normal_consistency"] > 0.8


def test_nothing_to_extract_is_an_error(scene):
    tm, g, cams, ref, diag = scene
    clear = Gaussians(g.means, g.log_scales, g.quats, np.full(len(g), -20.0), g.sh)
    with pytest.raises(NodeError, match="opacity"):
        tsdf(clear, cams, resolution=32)
    with pytest.raises(NodeError, match="opacity"):
        delaunay(clear, cams)
    with pytest.raises(NodeError, match="opacity"):
        dmtet(clear, cams, resolution=16, iterations=1)
    away = cams.subset([0])
    away.w2c[0, :3, 3] += [0, 0, -1e4]  # every Gaussian behind the camera
    with pytest.raises(NodeError, match="render no depth"):
        tsdf(g, away, resolution=32)
    with pytest.raises(NodeError, match="never reaches level"):
        opacity_levelset(g, resolution=32, level=1e6)
    with pytest.raises(InputError, match="voxel_size or resolution"):
        tsdf(g, cams, resolution=32, voxel_size=1.0)
    round_ = Gaussians(g.means, np.zeros_like(g.log_scales), g.quats, g.logit_opacities, g.sh)
    with pytest.raises(InputError, match="not surfels"):
        surfels(round_)
