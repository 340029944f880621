"""Methods database: every seed method present and validated; references resolve; bad entries are named."""

import pytest

from splatbridge import InputError
from splatbridge.nodes.advise.methods import (KINDS, NOT_IMPLEMENTED, REQUIRED_METHODS, check_references,
                                              find_method, load_methods)

# the ops and graphs the other engineers are building (issue 10 brief); the lead wires the registry later
KNOWN_OPS = {  # a fixed list for the negative test below; the positive test uses the live registry
    "render.hybrid",
    "cad.template", "cad.tessellate", "cad.load_step", "cad.save_step", "mesh.load", "mesh.export_glb",
    *(f"sample.{n}" for n in ("vertex", "face", "area_weighted", "curvature", "poisson_disk", "edge_aware")),
    *(f"gaussians.{n}" for n in ("from_samples", "from_mesh_faces", "from_vertices", "save_ply", "load_ply",
                                 "bind_to_mesh", "follow_mesh")),
    "cameras.orbit", "cameras.load", "cameras.save", "render.gaussians", "render.mesh", "render.save_images",
    "fit.gaussians", "fit.sdf", *(f"extract.{n}" for n in ("tsdf", "poisson", "surfels", "opacity_levelset", "ball_pivoting", "marching_cubes")),
    *(f"reverse.{n}" for n in ("primitives", "prefilter", "nurbs", "brep")),
    *(f"evaluate.{n}" for n in ("images", "mesh", "primitives")),
    *(f"repair.{n}" for n in ("close_holes", "remove_non_manifold", "remove_small_components", "watertight")),
    "reverse.mesh_samples",
}
KNOWN_GRAPHS = {"bridge", "mesh_to_gaussians", "cad_to_gaussians_parts", "gaussians_to_mesh", "cad_reverse",
                "robot_arm_deform", "sdf"}

SEED_LIST = ("3DGS, 2DGS, 2D-SuGaR, SuGaR, MaGS, UniMGS, Vol3DGS, MeshGS, NeuS2, Marching Gaussians, TSDF-3DGS, "
             "Poisson-3DGS, BrepGaussian, CSGNet, BrepNet, DeepCAD, RANSAC, Marching Cubes, Poisson, Ball-Pivoting, "
             "Delaunay, DMTet, Semantic Foam, DiffSoup, FTSplat, IRIS, RESPIRE, RGS, GS-DOT, BiSplat-WRF, D-Rex, "
             "Fake3DGS, Mesh2Splat-style conversion")


def test_every_seed_method_is_in_the_database():
    db = load_methods()
    names = [s.strip() for s in SEED_LIST.split(",")]
    assert len(names) == 33 and len(REQUIRED_METHODS) == 33
    for n in names:
        m = find_method(n, db)  # by name or alias
        assert m.venue and m.input and m.output and m.speed_class and m.quality_class and m.implemented_by
        assert m.strengths and m.weaknesses and m.best_for
        assert set(m.input) <= set(KINDS) and set(m.output) <= set(KINDS)


def test_every_implemented_by_resolves_to_a_registered_op_or_shipped_graph():
    from splatbridge.graph import shipped_graphs
    from splatbridge.registry import get_registry

    assert check_references(set(get_registry().ops), set(shipped_graphs())) == []
    implemented = [m for m in load_methods().values() if m.implemented_by != NOT_IMPLEMENTED]
    assert len(implemented) >= 12  # the bridge covers the core of the seed's tables


def test_check_references_reports_missing_ones():
    bad = check_references(KNOWN_OPS - {"extract.tsdf"}, KNOWN_GRAPHS - {"gaussians_to_mesh"})
    assert "TSDF-3DGS -> extract.tsdf" in bad and "Marching Cubes -> extract.tsdf" in bad
    assert "Poisson-3DGS -> graph:gaussians_to_mesh" in bad
    assert len(bad) == 3


@pytest.mark.parametrize("name, venue, year", [
    ("3DGS", "SIGGRAPH", 2023), ("2DGS", "SIGGRAPH", 2024), ("SuGaR", "CVPR", 2024), ("MaGS", "ICCV", 2025),
    ("Vol3DGS", "CVPR", 2025), ("MeshGS", "ACCV", 2024), ("NeuS2", "ICCV", 2023), ("CSGNet", "CVPR", 2018),
    ("BrepGaussian", "CVPR", 2026), ("Marching Cubes", "SIGGRAPH", 1987), ("Ball-Pivoting", "IEEE TVCG", 1999),
])
def test_checked_venues(name, venue, year):
    m = find_method(name)
    assert m.venue.startswith(venue) and m.year == year and m.venue_checked


def test_unverified_venues_say_so():
    m = find_method("UniMGS")
    assert not m.venue_checked and "unverified" in m.venue_text
    assert find_method("Marching Gaussians").year == "unknown"


def test_bad_entries_are_named_with_their_field(tmp_path):
    p = tmp_path / "methods.yaml"
    p.write_text("methods:\n"
                 "- name: Foo\n  category: surface_extraction\n  venue: X\n  year: 2020\n  venue_checked: true\n"
                 "  reference: r\n  summary: s\n  input: [points]\n  output: [mesh]\n  speed_class: warp-speed\n"
                 "  quality_class: high\n  best_for: b\n  strengths: [a]\n  weaknesses: [b]\n  implemented_by: nothing here\n")
    with pytest.raises(InputError) as e:
        load_methods(p)
    msg = str(e.value)
    assert "method 'Foo': field 'speed_class'" in msg
    assert "method 'Foo': field 'implemented_by'" in msg
    assert "required methods missing" in msg and "3DGS" in msg


def test_unknown_method_suggests_close_names():
    with pytest.raises(InputError, match="Did you mean 2DGS"):
        find_method("2dg")


def test_not_yaml_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_methods(tmp_path / "nope.yaml")
    (tmp_path / "bad.yaml").write_text("methods: [\n")
    with pytest.raises(InputError, match="not valid YAML"):
        load_methods(tmp_path / "bad.yaml")

