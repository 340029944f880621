"""report.html: one self-contained HTML page (figures embedded as base64 PNG, also kept as files) from the run's
renders, metrics and diagnostics; plus `run_section_html` / `inject_run_section` for the run record, which a
node cannot see (the CLI adds it after the run).
"""

from __future__ import annotations

import base64
import html
import math
from typing import Annotated

from pydantic import Field

from splatbridge import InputError, node
from splatbridge.artifacts import Metrics, RenderSet, Report

from . import figures

RUN_MARK = "<!-- splatbridge:run-section -->"
RUN_BEGIN, RUN_END = "<!-- splatbridge:run-section:begin -->", "<!-- splatbridge:run-section:end -->"

_CSS = """
body{font-family:system-ui,Segoe UI,Helvetica,Arial,sans-serif;margin:2em auto;max-width:1200px;color:#222}
h1{border-bottom:2px solid #4c78a8}h2{margin-top:1.6em;color:#2a4d73}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}th,td{border:1px solid #ccc;padding:3px 8px;text-align:left}
th{background:#eef3f8}td.num{text-align:right;font-variant-numeric:tabular-nums}
tr.fired td{background:#fde2e1}tr.hit td{background:#e3f4e3}tr.miss td{background:#fff1dc}
pre.diagnosis{background:#f7f7f7;border-left:4px solid #d62728;padding:.6em 1em;white-space:pre-wrap}
figure{margin:1em 0}figcaption{color:#555;font-size:.9em}img{max-width:100%}
"""


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.4g}"
    return html.escape(str(v))


def _img(name: str, png: bytes, caption: str) -> str:
    b64 = base64.b64encode(png).decode("ascii")
    return (f'<figure><img src="data:image/png;base64,{b64}" alt="{html.escape(caption)}" data-file="{html.escape(name)}">'
            f"<figcaption>{html.escape(caption)} ({html.escape(name)})</figcaption></figure>")


def _values_table(title: str, m: Metrics) -> str:
    rows = "".join(f'<tr><td>{html.escape(k)}</td><td class="num">{_fmt(v)}</td></tr>' for k, v in m.values.items())
    return (f'<table class="metrics" data-metrics="{html.escape(title)}"><caption>{html.escape(title)}</caption>'
            f"<tr><th>metric</th><th>value</th></tr>{rows}</table>")


def _rows_table(name: str, rows: list[dict]) -> str:
    if not rows:
        return ""
    cols = list(dict.fromkeys(k for r in rows for k in r))
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = ""
    for r in rows:
        cls = ' class="fired"' if r.get("fired") is True else ""
        body += f"<tr{cls}>" + "".join(
            f'<td{" class=num" if isinstance(r.get(c), (int, float)) and not isinstance(r.get(c), bool) else ""}>'
            f"{_fmt(r.get(c, ''))}</td>" for c in cols) + "</tr>"
    return f'<table class="rows" data-table="{html.escape(name)}"><tr>{head}</tr>{body}</table>'


def _diagnostics_plot(diag: Metrics) -> bytes | None:
    """Measured / threshold for the fraction-type checks (1.0 = the firing line)."""
    from splatbridge.nodes.diagnose import thresholds as T

    pairs = {"off_surface": ("fraction_off", T.OFF_SURFACE_MAX_FRACTION),
             "thickness": ("fraction_thick", T.THICK_MAX_FRACTION),
             "floaters": ("fraction_floaters", T.FLOATER_MAX_FRACTION),
             "sh_overfit": ("fraction_overfit", T.SH_MAX_FRACTION),
             "coverage": ("fraction_under_min_views", T.COVERAGE_MAX_GAP_FRACTION)}
    labels, vals, cols = [], [], []
    for check, (key, thr) in pairs.items():
        v = diag.values.get(f"{check}.{key}")
        if v is None:
            continue
        labels.append(check)
        vals.append(float(v) / thr)
        cols.append("#d62728" if diag.values.get(f"{check}.fired") else "#4c78a8")
    if not labels:
        return None
    return figures.bar_plot(labels, vals, ylabel="measured / threshold", title="Diagnostics (fires above 1)",
                            ref_line=1.0, colors=cols)


def _check_rendersets(gt: RenderSet | None, pred: RenderSet | None) -> None:
    if gt is not None and pred is not None and gt.rgb.shape != pred.rgb.shape:
        raise InputError(f"report.html: gt and pred renders differ in shape: gt {gt.rgb.shape} vs pred {pred.rgb.shape} "
                         "(render both with the same cameras)")


@node("report.html", version="1", requires=("matplotlib",))
def html_report(gt: RenderSet | None = None, pred: RenderSet | None = None, image_metrics: Metrics | None = None,
                mesh_metrics: Metrics | None = None, primitive_metrics: Metrics | None = None,
                diagnostics: Metrics | None = None, *,
                title: Annotated[str, Field(min_length=1, max_length=200, description="page title")] = "splatbridge report",
                max_views: Annotated[int, Field(gt=0, le=64, description="views shown in the render grid")] = 6) -> Report:
    """A single self-contained HTML page: render grid (GT | prediction | error heatmap | parts), per-view PSNR plot,
    metric tables, diagnostics (plot, table, Diagnosis blocks). Every input is optional; figures are embedded
    as base64 PNG and also stored as files under figures/."""
    _check_rendersets(gt, pred)
    files: dict[str, bytes] = {}
    body = [f"<h1>{html.escape(title)}</h1>"]
    contents = []
    if gt is not None or pred is not None:
        png, cols, err_max = figures.render_grid(gt, pred, max_views=max_views)
        files["figures/renders.png"] = png
        cap = "Render grid: " + " | ".join(cols) + (f" (error colour scale 0 to {err_max:.3g})" if err_max else "")
        sec = ['<h2 id="renders">Renders</h2>', _img("figures/renders.png", png, cap)]
        if gt is not None and pred is not None:
            psnr = figures.psnr_per_view(gt, pred)
            png2 = figures.bar_plot([str(i) for i in range(len(psnr))], psnr.tolist(), ylabel="PSNR (dB)",
                                    title=f"Per-view PSNR (mean {psnr.mean():.2f} dB)")
            files["figures/psnr_per_view.png"] = png2
            sec.append(_img("figures/psnr_per_view.png", png2, "Per-view PSNR of prediction vs ground truth"))
            sec.append(_rows_table("per_view", [{"view": i, "psnr_db": float(p)} for i, p in enumerate(psnr)]))
        body += sec
        contents.append(("renders", "Renders"))
    blocks = [("image_metrics", "Image metrics", image_metrics), ("mesh_metrics", "Mesh metrics", mesh_metrics),
              ("primitive_metrics", "Primitive metrics", primitive_metrics)]
    for key, label, m in blocks:
        if m is None:
            continue
        body.append(f'<h2 id="{key}">{label}</h2>')
        body.append(_values_table(label, m))
        for tname, rows in m.tables.items():
            body.append(f"<h3>{html.escape(tname)}</h3>" + _rows_table(tname, rows))
        body += [f'<pre class="note">{html.escape(n)}</pre>' for n in m.notes]
        contents.append((key, label))
    if diagnostics is not None:
        body.append('<h2 id="diagnostics">Diagnostics</h2>')
        n_sym = int(diagnostics.values.get("n_symptoms", len(diagnostics.notes)))
        body.append(f"<p>{n_sym} symptom(s) found.</p>")
        png = _diagnostics_plot(diagnostics)
        if png is not None:
            files["figures/diagnostics.png"] = png
            body.append(_img("figures/diagnostics.png", png, "Diagnostics: measured value over its threshold"))
        if "checks" in diagnostics.tables:
            body.append(_rows_table("checks", diagnostics.tables["checks"]))
        body += [f'<pre class="diagnosis">{html.escape(n)}</pre>' for n in diagnostics.notes]
        body.append(_values_table("Diagnostics values", diagnostics))
        contents.append(("diagnostics", "Diagnostics"))
    if not contents:
        body.append("<p>No inputs were connected to this report.</p>")
    toc = "<nav><ul>" + "".join(f'<li><a href="#{k}">{html.escape(v)}</a></li>' for k, v in contents) + "</ul></nav>"
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
            + body[0] + toc + "\n".join(body[1:]) + f"\n{RUN_MARK}\n</body></html>\n")
    files["report.html"] = page.encode("utf-8")
    return Report(files)


# --------------------------------------------------------------------------------------------------------------
# run record section (added by the CLI after a run)

def _depths(nodes: dict) -> dict[str, int]:
    depth: dict[str, int] = {}
    visiting: set[str] = set()

    def d(n: str) -> int:
        if n in depth:
            return depth[n]
        if n in visiting:  # a cycle cannot come from a validated graph; draw it flat rather than recurse forever
            return 0
        visiting.add(n)
        ups = [u for u in (nodes[n].get("inputs") or {}).values() if u in nodes]
        depth[n] = 1 + max((d(u) for u in ups), default=-1)
        visiting.discard(n)
        return depth[n]

    for n in nodes:
        d(n)
    return depth


def graph_svg(nodes: dict) -> str:
    """An inline SVG of the graph: columns by depth, boxes coloured by cache hit (green) / miss (orange)."""
    depth = _depths(nodes)
    cols: dict[int, list[str]] = {}
    for n in nodes:
        cols.setdefault(depth[n], []).append(n)
    bw, bh, gx, gy, pad = 170, 46, 60, 18, 10
    pos = {}
    for c, names in cols.items():
        for r, n in enumerate(names):
            pos[n] = (pad + c * (bw + gx), pad + r * (bh + gy))
    width = pad * 2 + (max(cols) + 1) * (bw + gx) - gx if cols else 100
    height = pad * 2 + max(len(v) for v in cols.values()) * (bh + gy) - gy if cols else 40
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" class="graph" width="{width}" height="{height}" '
             f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="11">',
             '<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" markerHeight="7" '
             'orient="auto-start-reverse"><path d="M 0 0 L 10 5 L 0 10 z" fill="#555"/></marker></defs>']
    for n, info in nodes.items():
        for inp, up in (info.get("inputs") or {}).items():
            if up not in pos:
                continue
            x0, y0 = pos[up][0] + bw, pos[up][1] + bh / 2
            x1, y1 = pos[n][0], pos[n][1] + bh / 2
            mx = (x0 + x1) / 2
            parts.append(f'<path class="edge" data-from="{html.escape(up)}" data-to="{html.escape(n)}" '
                         f'd="M {x0} {y0} C {mx} {y0}, {mx} {y1}, {x1} {y1}" fill="none" stroke="#555" '
                         f'marker-end="url(#arrow)"><title>{html.escape(up)} -> {html.escape(n)}.{html.escape(inp)}</title></path>')
    for n, (x, y) in pos.items():
        info = nodes[n]
        fill = "#cfe8cf" if info.get("hit") else "#ffd9a8"
        secs = info.get("seconds")
        label = f"{info.get('op', '?')}" + (f" · {float(secs):.2f}s" if isinstance(secs, (int, float)) else "")
        parts.append(f'<g class="node" data-node="{html.escape(n)}"><rect x="{x}" y="{y}" width="{bw}" height="{bh}" rx="6" '
                     f'fill="{fill}" stroke="#333"/><text x="{x + 8}" y="{y + 18}" font-weight="bold">{html.escape(n)}</text>'
                     f'<text x="{x + 8}" y="{y + 35}">{html.escape(label)}</text>'
                     f'<title>{html.escape(n)}: {html.escape(str(info.get("op")))} ({"hit" if info.get("hit") else "miss"})</title></g>')
    parts.append("</svg>")
    return "".join(parts)


def _validate_record(rec: dict) -> None:
    if not isinstance(rec, dict) or not isinstance(rec.get("nodes"), dict):
        raise InputError("run record: expected a dict with a 'nodes' mapping {node_name: {...}}")
    problems = []
    for n, info in rec["nodes"].items():
        if not isinstance(info, dict):
            problems.append(f"node '{n}': expected a mapping, got {type(info).__name__}")
            continue
        for k in ("op", "hit", "seconds"):
            if k not in info:
                problems.append(f"node '{n}': missing '{k}'")
        if not isinstance(info.get("inputs", {}), dict):
            problems.append(f"node '{n}': 'inputs' must map input names to upstream node names")
    if problems:
        raise InputError("run record: " + "; ".join(problems))


def run_section_html(run_record: dict) -> str:
    """HTML section for a run record: summary, per-node timing / cache table, and the graph as inline SVG."""
    _validate_record(run_record)
    nodes = run_record["nodes"]
    hits = sum(1 for i in nodes.values() if i.get("hit"))
    failed = [n for n, i in nodes.items() if i.get("status") == "failed"]
    total = sum(float(i.get("seconds") or 0.0) for i in nodes.values())
    rows = ""
    for n, i in nodes.items():
        status = i.get("status", "ok")
        cls = status if status in ("failed", "skipped") else ("hit" if i.get("hit") else "miss")
        rss = i.get("peak_rss_mb")
        cell = cls if cls not in ("failed", "skipped") else f"{cls}: {html.escape(str(i.get('error') or ''))}"
        rows += (f'<tr class="{cls}"><td>{html.escape(n)}</td><td>{html.escape(str(i.get("op")))}</td>'
                 f'<td>{cell}</td><td class="num">{float(i.get("seconds") or 0.0):.3f}</td>'
                 f'<td class="num">{"" if rss is None else f"{float(rss):.0f}"}</td>'
                 f'<td>{html.escape(str(i.get("output_type", "")))}</td><td><code>{html.escape(str(i.get("key", ""))[:12])}</code></td></tr>')
    table = ('<table class="run" data-table="run"><tr><th>node</th><th>op</th><th>cache</th><th>seconds</th>'
             f"<th>peak RSS (MB)</th><th>output</th><th>key</th></tr>{rows}</table>")
    head = (f'<h2 id="run">Run: {html.escape(str(run_record.get("graph", "?")))}</h2>'
            f'<p>{len(nodes)} node(s), {hits} cache hit(s), {len(nodes) - hits} miss(es), {total:.2f} s of node time. '
            + (f'<strong class="failed">{len(failed)} failed: {html.escape(", ".join(failed))}.</strong> ' if failed else "")
            + f'Run dir: <code>{html.escape(str(run_record.get("run_dir", "")))}</code></p>')
    return f"{RUN_BEGIN}<section class=\"run\">{head}{graph_svg(nodes)}{table}</section>{RUN_END}"


def inject_run_section(html_text: str, section: str) -> str:
    """Put ``section`` into a report page: replaces an earlier run section, else the placeholder, else before </body>."""
    if RUN_BEGIN in html_text and RUN_END in html_text:
        a = html_text.index(RUN_BEGIN)
        b = html_text.index(RUN_END) + len(RUN_END)
        return html_text[:a] + section + html_text[b:]
    if RUN_MARK in html_text:
        return html_text.replace(RUN_MARK, section, 1)
    low = html_text.lower().rfind("</body>")
    if low < 0:
        return html_text + section
    return html_text[:low] + section + html_text[low:]
