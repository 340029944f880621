"""splatbridge view's scene (no browser): which layers a run dir and single files give, and what they draw."""

import numpy as np
import pytest
from tiny_run import OFFSET_MM, write_run

from splatbridge import InputError
from splatbridge.nodes.report import colouring
from splatbridge.nodes.view.sources import open_path


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return write_run(tmp_path_factory.mktemp("run"))


def _layer(scene, name):
    return next(L for L in scene.layers if L.name == name)


def test_run_dir_every_node_is_a_layer(run_dir):
    s = open_path(run_dir)
    names = [L.name for L in s.layers]
    assert names == ["mesh", "cameras", "gt", "fitted", "repaired", "rsamples", "primitives", "brep", "images", "geometry"]
    kinds = {L.name: L.kind for L in s.layers}
    assert kinds["fitted"] == "gaussians" and kinds["repaired"] == "mesh_error" and kinds["mesh"] == "mesh"
    assert kinds["primitives"] == "primitives" and kinds["images"] == "metrics"
    # startup: the Gaussians and the cameras; the rest waits for its toggle
    assert sorted(L.name for L in s.layers if L.visible) == ["cameras", "fitted"]
    assert all(L._items is None for L in s.layers if not L.visible)
    assert s.frame == "z_up" and 50 < s.diagonal < 120


def test_splats_carry_covariances_colours_and_parts(run_dir):
    it = _layer(open_path(run_dir), "fitted").items()[0]
    d = it.data
    assert it.kind == "splats" and d["centers"].shape == (1500, 3) and d["covariances"].shape == (1500, 3, 3)
    np.testing.assert_allclose(d["covariances"][0], np.eye(3) * 2.25, rtol=1e-5)  # scale 1.5, identity rotation
    np.testing.assert_allclose(d["opacities"], 1 / (1 + np.exp(-3.0)), rtol=1e-5)
    block = d["part_id"] == 0
    np.testing.assert_allclose(d["rgbs"][block][0], [0.85, 0.3, 0.2], atol=1e-5)
    assert d["part_names"] == ["block", "post"] and set(np.unique(d["part_id"])) == {0, 1}


def test_extracted_mesh_error_colour_is_its_distance_to_gt(run_dir):
    L = _layer(open_path(run_dir), "repaired")
    it = L.items()[0]
    assert L.info["error_to"] == "mesh"
    v = it.data["vertices"]
    err_block = colouring.distance_to_surface(v[v[:, 0] < 0], _gt(run_dir))
    assert err_block.max() < 1e-4  # the block did not move
    assert abs(L.info["error_p98"] - OFFSET_MM) < 0.05  # the post moved by 0.5 mm
    rgb = it.data["vertex_rgb"]
    lo, hi = colouring.error_colours(np.array([0.0, OFFSET_MM]), L.info["error_p98"])[0]
    np.testing.assert_allclose(rgb[v[:, 0] < -5].mean(0), lo, atol=0.02)  # viridis 0 on the block
    assert np.linalg.norm(rgb[v[:, 0] > 5].mean(0) - hi) < 0.1  # top of the scale on the post


def _gt(run_dir):
    from splatbridge.artifacts import Mesh

    return Mesh.load(run_dir / "outputs" / "mesh")


def test_gt_by_part_primitives_and_brep_by_type(run_dir):
    s = open_path(run_dir)
    gt = _layer(s, "mesh").items()
    assert [i.legend[0][0] for i in gt] == ["block", "post"]
    assert tuple(gt[1].data["color"]) == (0.2, 0.5, 0.85)
    prim = _layer(s, "primitives").items()
    assert {i.name.split("/")[-1] for i in prim} == {"plane", "cylinder", "none"}
    for i in prim:
        assert tuple(i.data["color"]) == colouring.TYPE_COLOURS[i.name.split("/")[-1]]
    brep = _layer(s, "brep")
    types = {i.name.split("/")[-1]: len(i.data["faces"]) for i in brep.items()}
    assert set(types) == {"plane", "cylinder"} and all(n > 0 for n in types.values())


def test_frustums_mark_held_out_views_and_carry_images(run_dir):
    it = _layer(open_path(run_dir), "cameras").items()[0]
    views = it.data["views"]
    assert [v["held_out"] for v in views] == [True, False, True, False]  # from evaluate.images' views table
    assert all(v["image"].shape == (32, 32, 3) and v["image"].dtype == np.uint8 for v in views)
    c2w0 = np.eye(4)
    c2w0[:3, :3], c2w0[:3, 3] = views[0]["R"], views[0]["t"]
    target = c2w0 @ [0, 0, 90, 1]  # OpenCV +z forward, 90 mm to the look-at point
    np.testing.assert_allclose(target[:3], [0, 0, 12], atol=1e-6)


def test_missing_nodes_say_why(run_dir, tmp_path):
    import json
    import shutil

    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    shutil.rmtree(d / "outputs" / "mesh")
    s = open_path(d, cache_dir=tmp_path / "nocache")
    L = _layer(s, "mesh")
    assert L.kind == "missing" and "not in outputs/ and not in the cache" in L.notes[0]
    assert _layer(s, "repaired").kind == "mesh"  # no GT left: plain colours, no error
    assert json.loads((d / "run.json").read_text())["nodes"]["mesh"]


def test_third_party_3dgs_ply(tmp_path):
    """A PLY as other tools write it: comments, no part_id, no normals, SH degree 3, other property order."""
    from plyfile import PlyData, PlyElement

    n = 50
    rng = np.random.default_rng(0)
    names = (["x", "y", "z"] + [f"f_dc_{i}" for i in range(3)] + [f"f_rest_{i}" for i in range(45)]
             + ["opacity"] + [f"scale_{i}" for i in range(3)] + [f"rot_{i}" for i in range(4)])
    v = np.zeros(n, [(k, "f4") for k in names])
    for k in names:
        v[k] = rng.normal(size=n) * (0.1 if k.startswith("f_rest") else 1)
    v["rot_0"] += 3
    PlyData([PlyElement.describe(v, "vertex")], comments=["generated by another tool"]).write(str(tmp_path / "point_cloud.ply"))
    s = open_path(tmp_path / "point_cloud.ply")
    assert [L.kind for L in s.layers] == ["gaussians"] and s.layers[0].visible
    d = s.layers[0].items()[0].data
    assert d["centers"].shape == (n, 3) and np.all(np.isfinite(d["covariances"]))
    assert np.all(np.linalg.eigvalsh(d["covariances"].astype(np.float64)) > 0)


def test_single_files_mesh_glb_step_transforms(run_dir, tmp_path):
    import trimesh

    from splatbridge.artifacts.cameras import write_transforms_json

    gt = _gt(run_dir)
    t = trimesh.Trimesh(gt.vertices, gt.faces)
    t.export(tmp_path / "other.ply")
    t.export(tmp_path / "other.glb")
    assert open_path(tmp_path / "other.ply").layers[0].kind == "mesh"
    g = open_path(tmp_path / "other.glb")
    assert g.layers[0].kind == "glb" and g.frame == "y_up" and g.layers[0].items()[0].data["glb"][:4] == b"glTF"
    st = open_path(run_dir / "outputs" / "brep" / "brep.step")
    assert {i.name.split("/")[-1] for i in st.layers[0].items()} == {"plane", "cylinder"}
    from splatbridge.artifacts import Cameras

    cams = Cameras.load(run_dir / "outputs" / "cameras")
    write_transforms_json(cams, tmp_path / "transforms.json")
    tj = open_path(tmp_path / "transforms.json")
    assert tj.layers[0].kind == "cameras" and len(tj.layers[0].items()[0].data["views"]) == 4
    with pytest.raises(InputError, match="cannot show '.txt'"):
        (tmp_path / "x.txt").write_text("hi")
        open_path(tmp_path / "x.txt")
    with pytest.raises(InputError, match="no such file"):
        open_path(tmp_path / "absent.ply")


def test_server_draws_startup_layers_and_filters_parts(run_dir):
    """The viser side without a browser: startup layers drawn, the part filter redraws only the checked parts."""
    import socket

    from splatbridge.nodes.view.server import SceneServer

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    srv = SceneServer(open_path(run_dir), port=port)
    try:
        drawn = []
        orig = srv.server.scene.add_gaussian_splats
        srv.server.scene.add_gaussian_splats = lambda name, **kw: drawn.append(len(kw["centers"])) or orig(name, **kw)
        srv.show_startup_layers()
        assert sorted(srv.handles) == ["cameras", "fitted"] and len(srv.handles["cameras"]) == 4  # one frustum a view
        boxes, _ = srv.part_filters["fitted"]
        assert [b.label.split(" ")[0] for _, b in boxes] == ["block", "post"]
        boxes[1][1].value = False  # untick "post": its on_update redraws
        n_block = int(np.sum(_layer(srv.scene, "fitted").items()[0].data["part_id"] == 0))
        assert drawn == [1500, n_block] and len([h for h in srv.handles["fitted"]]) == 1
    finally:
        srv.stop()
