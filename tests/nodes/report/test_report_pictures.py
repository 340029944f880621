"""The back half of the report: pictures rendered with render.mesh (mesh error + colour bar, primitives and
B-rep by type, type confusion), held-out views marked, long tables summarised, diagnostics in the seed's
template with a pasteable graph override; then the page in headless Chromium (screenshot kept)."""

import base64
import io
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

sys.path.insert(0, str(Path(__file__).parents[1] / "view"))  # the shared tiny run and the Chromium driver
import chromium  # noqa: E402
import tiny_run  # noqa: E402

from splatbridge.artifacts import Metrics, RenderSet  # noqa: E402
from splatbridge.nodes.report import colouring, inject_run_section, run_section_html  # noqa: E402
from splatbridge.nodes.report.html import LONG_TABLE_ROWS, code_change, html_report, seed_diagnosis  # noqa: E402

NOTE = ("## Diagnosis: Floaters / isolated fragments\nMeasured: 3.8% of the Gaussians sit in fragments\n### Root cause\n"
        "Densification cloned them off the surface.\n### Fix\n1. Immediate: Delete the fragments.\n2. Proper: Raise the "
        "opacity prune.\n### Node-param to change\nfit.gaussians: prune_opacity 0.005 -> 0.05, opacity_reset_every 0 -> "
        "3000; extract.poisson: min_opacity -> 0.5")


@pytest.fixture(scope="module")
def inputs():
    gt_mesh = tiny_run.gt_mesh()
    ext = tiny_run.extracted_mesh(gt_mesh)
    prims, smp = tiny_run.primitives_and_samples(ext)
    cams = tiny_run.cameras(n=6, size=24)
    gt = tiny_run.renders(cams)
    pred = RenderSet(np.clip(gt.rgb + np.linspace(0.02, 0.2, 6)[:, None, None, None], 0, 1), gt.alpha, cameras=cams)
    img = tiny_run.image_metrics(6, test_every=3)
    faces = [{"face": i, "type": t, "area": a, "pred": p}
             for i, (t, a, p) in enumerate([("plane", 400.0, "plane")] * 30 + [("cylinder", 1200.0, "cylinder"),
                                                                                ("plane", 100.0, "cylinder"),
                                                                                ("cylinder", 50.0, None)])]
    prim_m = Metrics({"type_accuracy_area": 0.92}, tables={"faces": faces})
    diag = Metrics({"n_symptoms": 1, "floaters.fired": True, "floaters.fraction_floaters": 0.038}, notes=[NOTE])
    return dict(gt=gt, pred=pred, image_metrics=img, mesh_metrics=Metrics({"chamfer_l1": 0.25}),
                primitive_metrics=prim_m, diagnostics=diag, reference=gt_mesh, extracted=ext, samples=smp,
                primitives=prims, brep=tiny_run.brep())


@pytest.fixture(scope="module")
def report(inputs):
    return html_report(**inputs, title="tiny bridge")


def _png(report, name):
    return np.asarray(Image.open(io.BytesIO(report.files[name])).convert("RGB"))


def test_a_picture_for_every_stage(report):
    page = report.files["report.html"].decode()
    for f in ("renders", "psnr_per_view", "mesh_error", "primitive_types", "type_confusion", "brep_types", "diagnostics"):
        name = f"figures/{f}.png"
        assert name in report.files, f"no {name}"
        b64 = base64.b64encode(report.files[name]).decode()
        assert b64 in page, f"{name} is not embedded"  # the page is self-contained


def test_mesh_error_picture_shows_the_error_colours(report):
    img = _png(report, "figures/mesh_error.png").astype(float) / 255
    # the moved post is at the top of the scale (viridis yellow), the unmoved block at its bottom (dark purple)
    top, bottom = colouring.error_colours(np.array([1.0, 0.0]), 1.0)[0]
    d_top = np.linalg.norm(img - top * 0.9, axis=-1)  # lit: Lambert + ambient darken the albedo
    assert (np.linalg.norm(img - img.mean((0, 1)), axis=-1) > 0.1).mean() > 0.05
    yellowish = (img[..., 0] > 0.6) & (img[..., 1] > 0.6) & (img[..., 2] < 0.35)
    assert yellowish.mean() > 0.003, "no top-of-scale (moved post) pixels"
    assert d_top.min() < 0.35 and np.isfinite(bottom).all()


def test_type_pictures_use_the_type_colours(report):
    for name, types in (("figures/primitive_types.png", ("plane", "cylinder")), ("figures/brep_types.png", ("plane", "cylinder"))):
        img = _png(report, name).astype(float) / 255
        for t in types:
            c = np.asarray(colouring.TYPE_COLOURS[t])
            # some pixel's hue matches the type colour (shading scales it): compare normalised colours
            n = img / np.maximum(img.sum(-1, keepdims=True), 1e-6)
            cn = c / c.sum()
            close = (np.linalg.norm(n - cn, axis=-1) < 0.03) & (img.sum(-1) > 0.3) & (img.max(-1) - img.min(-1) > 0.15)
            assert close.mean() > 0.002, f"{name}: no {t} coloured pixels"


def test_confusion_matrix_counts_and_area(inputs):
    true, pred, m = colouring.confusion(inputs["primitive_metrics"].tables["faces"])
    assert true == ["plane", "cylinder"] and pred == ["plane", "cylinder", "none"]
    np.testing.assert_allclose(m, [[12000.0, 100.0, 0.0], [0.0, 1200.0, 50.0]])


def test_held_out_views_are_marked(report, inputs):
    page = report.files["report.html"].decode()
    table = re.search(r'<table class="rows" data-table="per_view">(.*?)</table>', page, re.S).group(1)
    classes = re.findall(r"<tr( class=\"held\")?><td", table)
    assert [bool(c) for c in classes] == [True, False, False, True, False, False]  # views 0 and 3 of test_every 3
    assert "held-out views in red" in page
    bars = _png(report, "figures/psnr_per_view.png").astype(int)
    red = (bars[..., 0] > 190) & (bars[..., 1] < 80) & (bars[..., 2] < 80)
    assert red.sum() > 50, "no red (held-out) bars in the PSNR chart"


def test_long_tables_are_summarised_with_collapsed_details(report):
    page = report.files["report.html"].decode()
    assert LONG_TABLE_ROWS < 33
    m = re.search(r'<table class="summary" data-table="faces-summary">(.*?)</table><details data-details="faces">'
                  r"<summary>all 33 rows of faces</summary>", page, re.S)
    assert m, "faces table is not summary + <details>"
    assert "plane: 31" in m.group(1) and "cylinder: 2" in m.group(1)
    assert "<details open" not in page  # collapsed
    assert '<details data-details="per_view">' not in page  # short tables stay plain


def test_diagnosis_in_the_seed_template_with_a_pasteable_override(report):
    text = seed_diagnosis(NOTE)
    heads = [ln for ln in text.splitlines() if ln.startswith("#")]
    assert heads[:4] == ["## Diagnosis", "### Root Cause", "### Fix", "### Code Change"]
    page = report.files["report.html"].decode()
    rec = {"graph": "bridge", "nodes": {"fitted": {"op": "fit.gaussians", "hit": False, "seconds": 1.0, "inputs": {}},
                                        "surface": {"op": "extract.tsdf", "hit": True, "seconds": 0.5,
                                                    "inputs": {"gaussians": "fitted"}}}}
    out = inject_run_section(page, run_section_html(rec))
    block = re.search(r'<pre class="diagnosis">.*?### Code Change\n(.*?)</pre>', out, re.S).group(1)
    assert block.splitlines()[0] == ("splatbridge run bridge nodes.fitted.params.prune_opacity=0.05 \\")
    assert "nodes.fitted.params.opacity_reset_every=3000" in block
    assert "# not in this graph (no node runs extract.poisson): min_opacity=0.5" in block
    assert "\u27e8" not in out  # every placeholder resolved
    assert code_change("cad.tessellate: tolerance 0.02 -> smaller") == "# by hand: cad.tessellate: tolerance -> smaller"


def test_report_page_in_chromium(report, tmp_path):
    """The page as a person sees it: loads without console errors, images decoded, not blank; screenshot kept."""
    d = tmp_path / "report"
    report.save(d)
    page = chromium.Page(1200, 900)
    try:
        page.goto((d / "report.html").as_uri())
        n = page.wait_for("Array.from(document.images).length > 0 && Array.from(document.images).every(i => i.complete) "
                          "? document.images.length : 0", timeout=60)
        assert n >= 7
        broken = page.evaluate("Array.from(document.images).filter(i => i.naturalWidth === 0).length")
        assert broken == 0
        height = page.evaluate("document.body.scrollHeight")
        page.call("Emulation.setDeviceMetricsOverride", width=1200, height=min(int(height), 12000), deviceScaleFactor=1,
                  mobile=False)
        page.pump(0.5)
        img = page.screenshot()
        path = chromium.save_artefact(img, "report.png")
        stats = chromium.region_stats(img)
        assert stats["variance"] > 300 and stats["coloured_fraction"] > 0.01, f"page looks blank: {stats} ({path})"
        # the collapsed details really are collapsed in the browser
        assert page.evaluate("document.querySelector('details[data-details=faces]').open") is False
        assert not page.errors(), page.errors()
    finally:
        page.close()


# rules whose proposed change the graph rejects today (reported to the diagnose owner); listed exactly, so a new
# breakage fails and so does the fix (then drop the entry)
KNOWN_BAD = {"nodes.surface.params.sdf_trunc_voxels=8": "extract.tsdf requires sdf_trunc_voxels < 8 (rule 'holes' says 5 -> 8)"}


def test_every_rule_code_change_validates_against_the_bridge_graph():
    """The Code Change of every diagnose rule, resolved for graphs/bridge.yaml, is a set of overrides the graph
    accepts (known node, known param, valid value): a user can paste it."""
    from omegaconf import OmegaConf

    from splatbridge.errors import GraphError
    from splatbridge.graph import find_graph, load_graph
    from splatbridge.nodes.diagnose.rules import RULES
    from splatbridge.nodes.report.html import resolve_code_changes
    from splatbridge.registry import get_registry

    path = find_graph("bridge")
    g = load_graph(path, registry=get_registry())
    ops: dict = {}
    for n, bound in g.nodes.items():
        ops.setdefault(bound.spec.op, []).append(n)
    good, bad = [], {}
    for rule in RULES.values():
        page = f"### Code Change\n{code_change(rule.node_param)}</pre>"
        text = resolve_code_changes(page, "bridge", ops).removesuffix("</pre>")
        for ov in re.findall(r"(nodes\.[a-z_]+\.params\.[a-z_0-9]+=\S+)", text):
            try:
                load_graph(path, OmegaConf.to_container(OmegaConf.from_dotlist([ov])), registry=get_registry())
                good.append(ov)
            except GraphError as exc:
                bad[ov] = str(exc)
    assert len(good) >= 8
    assert set(bad) == set(KNOWN_BAD), bad


def test_long_view_tables_summarise_held_out_and_training_apart():
    from splatbridge.nodes.report.html import _rows_table

    rows = [{"view": i, "psnr": 20.0 if i % 4 == 0 else 30.0, "held_out": i % 4 == 0} for i in range(24)]
    out = _rows_table("views", rows)
    assert "held-out mean 20, training mean 30" in out and "<details" in out
    assert out.count('class="held"') == 6
