"""report.html: the page parses, embeds the PNGs it also stores, and holds the tables it claims; run section."""

import base64
import io
from html.parser import HTMLParser

import numpy as np
import pytest
from PIL import Image

from splatbridge import InputError
from splatbridge.artifacts import Metrics, RenderSet, Report
from splatbridge.nodes.report import inject_run_section, run_section_html
from splatbridge.nodes.report.html import RUN_BEGIN, html_report, seed_diagnosis


class _Page(HTMLParser):
    """Collects images, tables (as lists of row cell texts), pre blocks and SVG elements."""

    def __init__(self):
        super().__init__()
        self.imgs, self.tables, self.pres, self.svg_nodes, self.svg_edges, self.title = [], [], [], [], [], ""
        self._table = self._row = self._cell = self._pre = None
        self._in_title = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a)
        elif tag == "table":
            self._table = {"attrs": a, "rows": []}
        elif tag == "tr" and self._table is not None:
            self._row = {"class": a.get("class"), "cells": []}
        elif tag in ("td", "th") and self._row is not None:
            self._cell = ""
        elif tag == "pre":
            self._pre = {"class": a.get("class"), "text": ""}
        elif tag == "g" and a.get("class") == "node":
            self.svg_nodes.append(a["data-node"])
        elif tag == "path" and a.get("class") == "edge":
            self.svg_edges.append((a["data-from"], a["data-to"]))
        elif tag == "title" and not self.title:
            self._in_title = True

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row["cells"].append(self._cell.strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self._table["rows"].append(self._row)
            self._row = None
        elif tag == "table" and self._table is not None:
            self.tables.append(self._table)
            self._table = None
        elif tag == "pre" and self._pre is not None:
            self.pres.append(self._pre)
            self._pre = None
        elif tag == "title":
            self._in_title = False

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data
        if self._pre is not None:
            self._pre["text"] += data
        if self._in_title:
            self.title += data


def _parse(text: str) -> _Page:
    p = _Page()
    p.feed(text)
    p.close()
    return p


@pytest.fixture(scope="module")
def inputs():
    rng = np.random.default_rng(0)
    C, H, W = 5, 24, 32
    rgb = rng.uniform(0, 1, (C, H, W, 3)).astype(np.float32)
    pid = np.full((C, H, W), -1, np.int32)
    pid[:, 4:16, 4:14] = 0
    pid[:, 8:22, 16:30] = 1
    gt = RenderSet(rgb, np.ones((C, H, W)), part_id=pid, part_names=["gear", "shaft"])
    pred = RenderSet(np.clip(rgb + rng.normal(0, 0.05, rgb.shape), 0, 1), np.ones((C, H, W)), part_id=pid)
    img = Metrics({"psnr": 26.5, "ssim": 0.91, "lpips_available": False},
                  tables={"per_part": [{"part": "gear", "psnr": 25.0}, {"part": "shaft", "psnr": 28.0}]})
    mesh = Metrics({"chamfer_l1": 0.158, "fscore@1%": 0.97})
    diag = Metrics({"off_surface.fired": True, "off_surface.fraction_off": 1.0, "floaters.fired": False,
                    "floaters.fraction_floaters": 0.0, "n_symptoms": 1}, notes=["## Diagnosis: Gaussians off the surface\nMeasured: 100.0% ..."],
                   tables={"checks": [{"check": "off_surface", "symptom": "Gaussians off the surface", "fired": True},
                                      {"check": "floaters", "symptom": "Floaters", "fired": False}]})
    return gt, pred, img, mesh, diag


@pytest.fixture(scope="module")
def report(inputs):
    gt, pred, img, mesh, diag = inputs
    return html_report(gt, pred, img, mesh, None, diag, title="demo <run>", max_views=3)


def test_op_is_registered():
    spec = html_report.__splatbridge__
    assert spec.op == "report.html" and spec.output is Report
    assert [i.name for i in spec.inputs] == ["gt", "pred", "image_metrics", "mesh_metrics", "primitive_metrics", "diagnostics",
                                             "reference", "extracted", "samples", "primitives", "brep"]
    assert all(i.optional for i in spec.inputs)


def test_images_are_embedded_and_stored(report, inputs):
    page = _parse(report.files["report.html"].decode())
    assert page.title == "demo <run>"  # escaped in the source, text after parsing
    names = [i["data-file"] for i in page.imgs]
    assert names == ["figures/renders.png", "figures/psnr_per_view.png", "figures/diagnostics.png"]
    for i in page.imgs:
        head, b64 = i["src"].split(",", 1)
        assert head == "data:image/png;base64"
        data = base64.b64decode(b64)
        assert data == report.files[i["data-file"]]  # the embedded PNG is the stored file
        assert Image.open(io.BytesIO(data)).format == "PNG"
    grid = Image.open(io.BytesIO(report.files["figures/renders.png"]))
    assert grid.width > grid.height * 0.9  # 4 columns x 3 views
    alt = page.imgs[0]["alt"]
    assert "ground truth | prediction | |error| heatmap | parts" in alt


def test_tables_hold_the_metrics(report, inputs):
    gt, pred, img, mesh, diag = inputs
    page = _parse(report.files["report.html"].decode())
    by = {t["attrs"].get("data-metrics") or t["attrs"].get("data-table"): t for t in page.tables}
    rows = {r["cells"][0]: r["cells"][1] for r in by["Image metrics"]["rows"][1:]}
    assert rows == {"psnr": "26.5", "ssim": "0.91", "lpips_available": "no"}
    rows = {r["cells"][0]: r["cells"][1] for r in by["Mesh metrics"]["rows"][1:]}
    assert rows == {"chamfer_l1": "0.158", "fscore@1%": "0.97"}
    assert [r["cells"] for r in by["per_part"]["rows"]] == [["part", "psnr"], ["gear", "25"], ["shaft", "28"]]
    checks = by["checks"]["rows"]
    assert checks[1]["class"] == "fired" and checks[1]["cells"][0] == "off_surface" and checks[2]["class"] is None
    # per-view PSNR table equals an independent computation
    psnr = [float(r["cells"][1]) for r in by["per_view"]["rows"][1:]]
    mse = ((gt.rgb.astype(np.float64) - pred.rgb) ** 2).mean(axis=(1, 2, 3))
    assert psnr == pytest.approx(10 * np.log10(1 / mse), rel=1e-3)
    assert "Primitive metrics" not in by
    diag_pres = [p for p in page.pres if p["class"] == "diagnosis"]
    assert [p["text"] for p in diag_pres] == [seed_diagnosis(n) for n in diag.notes]  # the seed's template


def test_empty_report_and_partial_inputs(inputs):
    gt = inputs[0]
    empty = html_report()
    assert "No inputs were connected" in empty.files["report.html"].decode() and list(empty.files) == ["report.html"]
    only_gt = html_report(gt)
    page = _parse(only_gt.files["report.html"].decode())
    assert [i["data-file"] for i in page.imgs] == ["figures/renders.png"]
    assert "ground truth | parts" in page.imgs[0]["alt"]


def test_mismatched_renders_are_an_input_error(inputs):
    gt = inputs[0]
    small = RenderSet(gt.rgb[:, :10], gt.alpha[:, :10])
    with pytest.raises(InputError, match="differ in shape"):
        html_report(gt, small)


def test_report_saves_its_files(report, tmp_path):
    files = report.save(tmp_path)
    assert sorted(files) == sorted(report.files)
    assert (tmp_path / "figures" / "renders.png").read_bytes() == report.files["figures/renders.png"]


RECORD = {"graph": "mesh_to_gaussians", "run_dir": "/tmp/run1", "nodes": {
    "cad": {"op": "cad.template", "key": "a" * 64, "hit": True, "seconds": 0.01, "peak_rss_mb": 210.0, "inputs": {},
            "output_type": "CadModel"},
    "mesh": {"op": "cad.tessellate", "key": "b" * 64, "hit": True, "seconds": 0.02, "peak_rss_mb": 230.0,
             "inputs": {"cad": "cad"}, "output_type": "Mesh"},
    "samples": {"op": "sample.poisson_disk", "key": "c" * 64, "hit": False, "seconds": 1.5, "peak_rss_mb": 300.0,
                "inputs": {"mesh": "mesh"}, "output_type": "SurfaceSamples"},
    "cameras": {"op": "cameras.orbit", "key": "d" * 64, "hit": False, "seconds": 0.1, "peak_rss_mb": 240.0,
                "inputs": {"target": "mesh"}, "output_type": "Cameras"},
    "gt": {"op": "render.mesh", "key": "e" * 64, "hit": False, "seconds": 2.0, "peak_rss_mb": 400.0,
           "inputs": {"mesh": "mesh", "cameras": "cameras"}, "output_type": "RenderSet"},
}}


def test_run_section(report):
    sec = run_section_html(RECORD)
    page = _parse(sec)
    assert sorted(page.svg_nodes) == sorted(RECORD["nodes"])
    edges = sorted((up, n) for n, i in RECORD["nodes"].items() for up in i["inputs"].values())
    assert sorted(page.svg_edges) == edges
    run = [t for t in page.tables if t["attrs"].get("data-table") == "run"][0]["rows"]
    assert [r["cells"][0] for r in run[1:]] == list(RECORD["nodes"])
    assert [r["class"] for r in run[1:]] == ["hit", "hit", "miss", "miss", "miss"]
    assert run[3]["cells"][3] == "1.500" and run[3]["cells"][4] == "300"
    assert "5 node(s), 2 cache hit(s), 3 miss(es), 3.63 s" in sec

    html1 = inject_run_section(report.files["report.html"].decode(), sec)
    assert html1.count(RUN_BEGIN) == 1 and "<svg" in html1
    html2 = inject_run_section(html1, run_section_html({**RECORD, "graph": "again"}))
    assert html2.count(RUN_BEGIN) == 1 and "Run: again" in html2 and "Run: mesh_to_gaussians" not in html2
    assert inject_run_section("<html><body><p>x</p></body></html>", sec).index(RUN_BEGIN) < \
        inject_run_section("<html><body><p>x</p></body></html>", sec).index("</body>")
    _parse(html2)  # still parses


def test_bad_run_record():
    with pytest.raises(InputError, match="'nodes' mapping"):
        run_section_html({"graph": "x"})
    with pytest.raises(InputError, match="node 'a': missing 'hit'"):
        run_section_html({"nodes": {"a": {"op": "x.y", "seconds": 1}}})


def test_report_bytes_are_deterministic(inputs):
    """Equal inputs give equal bytes (PNG without timestamps), so the cache's early cutoff works."""
    gt, pred, img, mesh, diag = inputs
    a = html_report(gt, pred, img, None, None, diag, max_views=2)
    b = html_report(gt, pred, img, None, None, diag, max_views=2)
    assert a.files == b.files
