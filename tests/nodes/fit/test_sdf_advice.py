"""fit.sdf in the methods database and in `splatbridge recommend`, and its graphs' wiring."""

from pathlib import Path

import yaml

from splatbridge.nodes.advise.advice import recommend
from splatbridge.nodes.advise.methods import find_method, load_methods

GRAPHS = Path(__file__).resolve().parents[3] / "graphs"


def test_neus2_points_to_fit_sdf():
    assert find_method("NeuS2", load_methods()).implemented_by == "fit.sdf"


def test_recommend_proposes_fit_sdf_for_a_watertight_mesh_from_images():
    text = recommend("images", "mesh", "printing")
    assert "2. fit.sdf - " in text and "3. extract.marching_cubes - " in text
    assert "NeuS2 (ICCV 2023, implemented by fit.sdf)" in text and "graphs/sdf.yaml" in text
    # not when speed is the goal (minutes of CPU)
    assert ". fit.sdf - " not in recommend("images", "mesh", "speed")


def test_graphs_wire_fit_sdf_into_marching_cubes():
    for name, src in (("sdf", "gt"), ("sdf_images", "photos")):
        g = yaml.safe_load((GRAPHS / f"{name}.yaml").read_text())
        assert g["nodes"]["sdf"]["op"] == "fit.sdf" and g["nodes"]["sdf"]["inputs"]["target"] == src
        assert g["nodes"]["surface"] == {"op": "extract.marching_cubes", "inputs": {"volume": "sdf"},
                                         "params": {"keep_components": 1}}
