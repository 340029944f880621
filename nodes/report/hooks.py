"""Post-run hook (entry point group splatbridge.hooks): put the run section (timing, cache hits, the graph)
into every Report output of a finished run."""

from __future__ import annotations

from pathlib import Path

from splatbridge import atomic
from splatbridge.artifacts import Report


def add_run_section(*, result, run_dir: Path, **future) -> None:
    """For each graph output of kind Report: inject ``run_section_html(result.record())`` into its
    ``outputs/<name>/report.html`` in the run dir."""
    from .html import inject_run_section, run_section_html

    for name in result.graph.outputs:
        m = result.manifests.get(name)
        if m is None or m.kind != Report.kind:
            continue
        html_path = Path(run_dir) / "outputs" / name / "report.html"
        if html_path.exists():
            atomic.write_text(html_path, inject_run_section(html_path.read_text(), run_section_html(result.record())),
                              fsync=False)
