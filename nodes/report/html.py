"""report.html: one self-contained HTML page (figures embedded as base64 PNG, also kept as files) from the run's
renders, metrics and diagnostics; plus `run_section_html` / `inject_run_section` for the run record, which a
node cannot see (the CLI adds it after the run).
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from typing import Annotated

import numpy as np
from pydantic import Field

from splatbridge import InputError, node
from splatbridge.artifacts import BRep, Mesh, Metrics, Primitives, RenderSet, Report, SurfaceSamples

from . import figures

LONG_TABLE_ROWS = 20  # longer tables show a summary; the rows sit in a collapsed <details>
GRAPH_TOKEN = "\u27e8graph\u27e9"  # placeholders the run section resolves: the graph name, the node running an op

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
tr.held td{background:#fbe3e3}tr.held td:first-child{border-left:4px solid #d62728}
details{margin:.4em 0 1em}summary{cursor:pointer;color:#2a4d73}p.summary{margin:.3em 0;color:#444}
pre.diagnosis code.override{background:#eef3f8}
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
    """All rows as a table; past LONG_TABLE_ROWS a summary first and the table inside a collapsed <details>.
    Rows with fired=True get class "fired", rows with held_out=True class "held"."""
    if not rows:
        return ""
    table = _plain_rows_table(name, rows)
    if len(rows) <= LONG_TABLE_ROWS:
        return table
    return (_table_summary(name, rows) + f'<details data-details="{html.escape(name)}"><summary>all {len(rows)} rows of '
            f"{html.escape(name)}</summary>{table}</details>")


def _face_type_summary(rows: list[dict]) -> str:
    """Per CAD face type (evaluate.primitives' faces table: type, pred, area): faces, CAD area, and the area
    found with the right type, found with another type, and missed (no primitive)."""
    per: dict = {}
    for r in rows:
        t = str(r.get("type"))
        e = per.setdefault(t, [0, 0.0, 0.0, 0.0, 0.0])
        a = float(r.get("area") or 0.0)
        e[0] += 1
        e[1] += a
        pred = r.get("pred")
        e[2 if pred == r.get("type") else (4 if pred in (None, "", "none") else 3)] += a
    body = "".join(f"<tr><td>{html.escape(t)}</td><td>{n}</td><td>{_fmt(a)}</td><td>{_fmt(ok)} ({100 * ok / max(a, 1e-300):.0f} %)"
                   f"</td><td>{_fmt(wrong)}</td><td>{_fmt(miss)}</td></tr>"
                   for t, (n, a, ok, wrong, miss) in sorted(per.items(), key=lambda kv: -kv[1][1]))
    return ('<table class="summary" data-table="faces_by_type"><tr><th>CAD type</th><th>faces</th><th>area</th>'
            "<th>found, right type</th><th>found as another type</th><th>missed</th></tr>" + body + "</table>")


def _table_summary(name: str, rows: list[dict]) -> str:
    """Per column: counts of each value (text / bool columns with few values) or mean / min / max (numbers)."""
    cols = list(dict.fromkeys(k for r in rows for k in r))
    lines = []
    for c in cols:
        vals = [r.get(c) for r in rows if r.get(c) is not None]
        nums = [float(v) for v in vals if isinstance(v, (int, float)) and not isinstance(v, bool)]
        if nums and len(nums) == len(vals):
            a = np.asarray(nums)
            a = a[np.isfinite(a)]
            if a.size and c not in ("face", "view", "primitive", "index"):
                split = ""
                held = [bool(r.get("held_out")) for r in rows if r.get(c) is not None]
                if any(held) and not all(held):  # held-out and training views apart: the held-out are the test
                    v = np.asarray(nums)
                    h = np.asarray(held)
                    split = (f"; held-out mean {_fmt(float(np.nanmean(v[h])))}, "
                             f"training mean {_fmt(float(np.nanmean(v[~h])))}")
                lines.append(f"<tr><td>{html.escape(c)}</td><td>mean {_fmt(float(a.mean()))}, min {_fmt(float(a.min()))}, "
                             f"max {_fmt(float(a.max()))} ({a.size} values){split}</td></tr>")
            continue
        distinct = {}
        for v in vals:
            distinct[_fmt(v)] = distinct.get(_fmt(v), 0) + 1
        if 0 < len(distinct) <= 12:
            lines.append(f"<tr><td>{html.escape(c)}</td><td>" + ", ".join(
                f"{k}: {n}" for k, n in sorted(distinct.items(), key=lambda kv: -kv[1])) + "</td></tr>")
    return (f'<p class="summary">{len(rows)} rows; summary below, every row in the collapsed list.</p>'
            f'<table class="summary" data-table="{html.escape(name)}-summary"><tr><th>column</th><th>summary</th></tr>'
            + "".join(lines) + "</table>")


def _plain_rows_table(name: str, rows: list[dict]) -> str:
    cols = list(dict.fromkeys(k for r in rows for k in r))
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = ""
    for r in rows:
        cls = ' class="fired"' if r.get("fired") is True else (' class="held"' if r.get("held_out") is True else "")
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


_LITERAL = re.compile(r"^(-?\d+(\.\d+)?(e-?\d+)?|true|false)$", re.I)
_OP = r"[a-z_]+\.[a-z_]+"


def op_token(op: str) -> str:
    """Placeholder for 'the node that runs ``op``' in a graph override; the run section resolves it."""
    return f"\u27e8{op}\u27e9"


def code_change(node_param: str) -> str:
    """The seed's "Code Change": a `splatbridge run` line of graph overrides a user pastes, from a rule's
    "op: param old -> new, ...; op: ..." text. Node names and the graph are placeholders until the run section
    (which knows the graph) resolves them; changes that are not a literal value become comments."""
    overrides, by_hand = [], []
    for chunk in node_param.split(";"):
        m = re.match(rf"^\s*({_OP}(?:\s*/\s*{_OP})*)\s*:\s*(.*)$", chunk.strip(), re.S)
        if not m:
            if chunk.strip():
                by_hand.append(chunk.strip())
            continue
        ops = [o.strip() for o in m.group(1).split("/")]
        for item in re.split(r",|\band\b", m.group(2)):
            im = re.match(r"^\s*([a-z_][a-z_0-9]*)\s+(?:(\S+)\s+)?->\s*(\S+)(.*)$", item.strip(), re.S)
            if not im:
                if item.strip():
                    by_hand.append(f"{'/'.join(ops)}: {item.strip()}")
                continue
            param, new, rest = im.group(1), im.group(3), im.group(4).strip()
            if not _LITERAL.match(new):
                by_hand.append(f"{'/'.join(ops)}: {param} -> {new} {rest}".strip())
                continue
            for op in ops:
                overrides.append(f"nodes.{op_token(op)}.params.{param}={new.lower() if new.lower() in ('true', 'false') else new}")
            if rest:
                by_hand.append(f"{param}: {new} {rest} (the override sets {new})")
    lines = []
    if overrides:
        lines.append(f"splatbridge run {GRAPH_TOKEN} " + " \\\n    ".join(overrides))
    lines += [f"# by hand: {b}" for b in by_hand]
    return "\n".join(lines) or f"# {node_param}"


def seed_diagnosis(note: str) -> str:
    """A diagnose.* note in the seed's template: ``## Diagnosis`` / ``### Root Cause`` / ``### Fix`` /
    ``### Code Change`` (the graph override to paste). Notes already in that form pass through."""
    if "### Code Change" in note:
        return note
    sections, key = {"head": []}, "head"
    for line in note.splitlines():
        h = re.match(r"^###\s+(.*)$", line)
        if h:
            key = h.group(1).strip().lower()
            sections[key] = []
        else:
            sections[key].append(line)
    head = sections.get("head", [])
    title = head[0].removeprefix("## Diagnosis").lstrip(": ").strip() if head else ""
    node_param = " ".join(x.strip() for x in sections.get("node-param to change", []) if x.strip())
    out = ["## Diagnosis", f"**{title}**" if title else None, *[x for x in head[1:] if x.strip()],
           "### Root Cause", *sections.get("root cause", []),
           "### Fix", *sections.get("fix", []),
           "### Code Change", code_change(node_param) if node_param else "# (no parameter change known)"]
    return "\n".join(x for x in out if x is not None)


def _held_out(image_metrics: Metrics | None, n: int) -> np.ndarray | None:
    """(n,) bool held-out flags from evaluate.images' views table, or None."""
    rows = (image_metrics.tables.get("views") if image_metrics is not None else None) or []
    if len(rows) != n or not all("held_out" in r for r in rows):
        return None
    return np.array([bool(r["held_out"]) for r in rows])


def _primitive_pictures(files: dict, reference: Mesh | None, extracted: Mesh | None, samples: SurfaceSamples | None,
                        primitives: Primitives | None, metrics: Metrics | None) -> list[str]:
    from . import pictures

    out = []
    if primitives is not None and samples is not None and extracted is not None \
            and (not primitives.n_points or primitives.n_points == len(samples.points)):
        png = pictures.primitives_picture(reference, extracted, samples, primitives)
        files["figures/primitive_types.png"] = png
        out.append(_img("figures/primitive_types.png", png, f"{len(primitives.items)} fitted primitives coloured by "
                        "type on the extracted mesh (each face takes the type of its nearest sample's primitive; none: "
                        "no primitive) beside the CAD faces by type"))
    rows = metrics.tables.get("faces") if metrics is not None else None
    if rows:
        res = pictures.confusion_picture(rows)
        if res is not None:
            files["figures/type_confusion.png"] = res[0]
            out.append(_img("figures/type_confusion.png", res[0], "Type confusion: CAD face type against the type of the "
                            f"primitive that took it, area-weighted per row (area accuracy {res[1]['area_accuracy']:.2f})"))
    return out


def _check_rendersets(gt: RenderSet | None, pred: RenderSet | None) -> None:
    if gt is not None and pred is not None and gt.rgb.shape != pred.rgb.shape:
        raise InputError(f"report.html: gt and pred renders differ in shape: gt {gt.rgb.shape} vs pred {pred.rgb.shape} "
                         "(render both with the same cameras)")


@node("report.html", version="2", requires=("matplotlib",))
def html_report(gt: RenderSet | None = None, pred: RenderSet | None = None, image_metrics: Metrics | None = None,
                mesh_metrics: Metrics | None = None, primitive_metrics: Metrics | None = None,
                diagnostics: Metrics | None = None, reference: Mesh | None = None, extracted: Mesh | None = None,
                samples: SurfaceSamples | None = None, primitives: Primitives | None = None, brep: BRep | None = None,
                *,
                title: Annotated[str, Field(min_length=1, max_length=200, description="page title")] = "splatbridge report",
                max_views: Annotated[int, Field(gt=0, le=64, description="views shown in the render grid")] = 6) -> Report:
    """A single self-contained HTML page with a picture for every stage: render grid (GT | prediction | error
    heatmap | parts) and per-view PSNR with held-out views marked; the extracted mesh beside the GT with its
    distance colour and colour bar (``reference`` + ``extracted``); the primitives by type (``extracted`` +
    ``samples`` + ``primitives``) and the type confusion matrix (``primitive_metrics``); the B-rep by face type
    (``brep``); metric tables (long ones summarised, rows in a collapsed details element); diagnostics in the
    seed's Diagnosis / Root Cause / Fix / Code Change form. Pictures of meshes are rendered with render.mesh.
    Every input is optional; figures are embedded as base64 PNG and also stored under figures/."""
    from . import pictures

    _check_rendersets(gt, pred)
    files: dict[str, bytes] = {}
    body = [f"<h1>{html.escape(title)}</h1>"]
    contents = []
    if gt is not None or pred is not None:
        n_views = len(gt if gt is not None else pred)
        held = _held_out(image_metrics, n_views)
        png, cols, err_max = figures.render_grid(gt, pred, max_views=max_views, held_out=held)
        files["figures/renders.png"] = png
        cap = "Render grid: " + " | ".join(cols) + (f" (error colour scale 0 to {err_max:.3g})" if err_max else "")
        if held is not None:
            cap += "; held-out views labelled in red"
        sec = ['<h2 id="renders">Renders</h2>', _img("figures/renders.png", png, cap)]
        if gt is not None and pred is not None:
            psnr = figures.psnr_per_view(gt, pred)
            finite = psnr[np.isfinite(psnr)]
            colours = None if held is None else [figures.HELD_OUT_COLOUR if h else figures.TRAIN_COLOUR for h in held]
            labels = [f"{i}*" if held is not None and held[i] else str(i) for i in range(len(psnr))]
            extra = ""
            if held is not None and held.any() and (~held).any():
                extra = (f"; held-out {np.mean(psnr[held & np.isfinite(psnr)]):.2f} dB, "
                         f"training {np.mean(psnr[~held & np.isfinite(psnr)]):.2f} dB")
            png2 = figures.bar_plot(labels, np.where(np.isfinite(psnr), psnr, np.nan).tolist(), ylabel="PSNR (dB)",
                                    title=f"Per-view PSNR (mean {finite.mean() if finite.size else float('inf'):.2f} dB{extra})",
                                    colors=colours, legend=None if held is None else
                                    {"held-out view (*)": figures.HELD_OUT_COLOUR, "training view": figures.TRAIN_COLOUR})
            files["figures/psnr_per_view.png"] = png2
            sec.append(_img("figures/psnr_per_view.png", png2, "Per-view PSNR of prediction vs ground truth"
                            + ("; held-out views in red, marked *" if held is not None else "")))
            rows = [{"view": i, "psnr_db": float(p), **({"held_out": bool(held[i])} if held is not None else {})}
                    for i, p in enumerate(psnr)]
            sec.append(_rows_table("per_view", rows))
        body += sec
        contents.append(("renders", "Renders"))
    if reference is not None and extracted is not None:
        png, st = pictures.mesh_error_picture(reference, extracted)
        files["figures/mesh_error.png"] = png
        body += ['<h2 id="mesh">Extracted mesh vs ground truth</h2>',
                 _img("figures/mesh_error.png", png, f"Extracted mesh ({len(extracted.faces)} faces) beside the GT "
                      f"({len(reference.faces)} faces), coloured by distance to the GT surface: mean {st['mean']:.3g}, "
                      f"98th percentile {st['p98']:.3g}, max {st['max']:.3g} {st['units']} (rendered with render.mesh)")]
        contents.append(("mesh", "Extracted mesh"))
    blocks = [("image_metrics", "Image metrics", image_metrics), ("mesh_metrics", "Mesh metrics", mesh_metrics),
              ("primitive_metrics", "Primitive metrics", primitive_metrics)]
    for key, label, m in blocks:
        if m is None:
            continue
        body.append(f'<h2 id="{key}">{label}</h2>')
        if key == "primitive_metrics":
            body += _primitive_pictures(files, reference, extracted, samples, primitives, m)
        body.append(_values_table(label, m))
        for tname, rows in m.tables.items():
            if key == "primitive_metrics" and tname == "faces":
                body.append("<h3>faces by type</h3>" + _face_type_summary(rows))
            body.append(f"<h3>{html.escape(tname)}</h3>" + _rows_table(tname, rows))
        body += [f'<pre class="note">{html.escape(n)}</pre>' for n in m.notes]
        contents.append((key, label))
    if primitive_metrics is None and primitives is not None:
        pics = _primitive_pictures(files, reference, extracted, samples, primitives, None)
        if pics:
            body += ['<h2 id="primitives">Primitives</h2>', *pics]
            contents.append(("primitives", "Primitives"))
    if brep is not None:
        body.append('<h2 id="brep">B-rep</h2>')
        try:
            png, counts = pictures.brep_picture(reference, brep.shape)
            files["figures/brep_types.png"] = png
            body.append(_img("figures/brep_types.png", png, "Reverse-engineered B-rep, tessellated, coloured by face "
                             "type (" + ", ".join(f"{k}: {v}" for k, v in counts.items()) + ") beside the CAD faces by type"))
        except InputError as exc:
            body.append(f'<p class="note">No picture of the B-rep: {html.escape(str(exc))}</p>')
        info = {k: v for k, v in brep.info.items() if isinstance(v, (int, float, bool, str))}
        if info:
            body.append(_values_table("B-rep", Metrics(info)) if all(isinstance(v, (int, float, bool)) for v in info.values())
                        else _rows_table("brep_info", [{"property": k, "value": v} for k, v in info.items()]))
        contents.append(("brep", "B-rep"))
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
        body += [f'<pre class="diagnosis">{html.escape(seed_diagnosis(n), quote=False)}</pre>' for n in diagnostics.notes]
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
    ops: dict[str, list[str]] = {}
    for n, i in nodes.items():
        ops.setdefault(str(i.get("op")), []).append(n)
    data = html.escape(json.dumps({"graph": str(run_record.get("graph", "")), "ops": ops}, sort_keys=True), quote=True)
    return (f"{RUN_BEGIN}<section class=\"run\" data-run=\"{data}\">{head}{graph_svg(nodes)}{table}</section>"
            f"{RUN_END}")


_OVERRIDE = re.compile(r"nodes\.\u27e8([a-z_.]+)\u27e9\.params\.([A-Za-z_0-9]+)=(\S+)")


def resolve_code_changes(html_text: str, graph: str, ops: dict[str, list[str]]) -> str:
    """Fill the Code Change placeholders: the graph name, and each op's node name(s) in this graph; an override
    for an op the graph does not run becomes a comment."""
    def block(m: re.Match) -> str:
        text = html.unescape(m.group(2))
        found = _OVERRIDE.findall(text)
        comments = [ln for ln in text.splitlines() if ln.lstrip().startswith("#")]
        if not found:
            return m.group(1) + html.escape(text.replace(GRAPH_TOKEN, graph or "GRAPH"), quote=False) + m.group(3)
        resolved, absent = [], []
        for op, param, value in found:
            names = ops.get(op, [])
            resolved += [f"nodes.{n}.params.{param}={value}" for n in names]
            if not names:
                absent.append(f"# not in this graph (no node runs {op}): {param}={value}")
        lines = ([f"splatbridge run {graph or 'GRAPH'} " + " \\\n    ".join(resolved)] if resolved else []) + absent + comments
        return m.group(1) + html.escape("\n".join(lines), quote=False) + m.group(3)

    return re.sub(r"(### Code Change\n)(.*?)(</pre>)", block, html_text, flags=re.S)


def inject_run_section(html_text: str, section: str) -> str:
    """Put ``section`` into a report page: replaces an earlier run section, else the placeholder, else before </body>."""
    m = re.search(r'<section class="run" data-run="([^"]*)"', section)
    if m:
        info = json.loads(html.unescape(m.group(1)))
        html_text = resolve_code_changes(html_text, info.get("graph", ""), info.get("ops", {}))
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
