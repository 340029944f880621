"""Marked sections of a results file: a benchmark rewrites its own block and leaves the rest alone."""

from __future__ import annotations

from pathlib import Path


def write_section(path: Path, mark: str, text: str) -> None:
    """Replace the part of ``path`` from ``mark`` to the next ``mark`` (or append it)."""
    old = path.read_text() if path.exists() else ""
    block = f"{mark}\n{text}\n{mark}\n"
    if old.count(mark) >= 2:
        a = old.index(mark)
        b = old.index(mark, a + len(mark)) + len(mark)
        new = old[:a] + block.rstrip("\n") + old[b:]
    else:
        new = old.rstrip("\n") + "\n\n" + block
    path.write_text(new)


def write_marked(path: Path, name: str, section: str, header: str = "") -> None:
    """Replace the block from ``<!-- name:begin -->`` to ``<!-- name:end -->`` (``section`` carries both
    markers) or append it; a new file starts with ``header``."""
    import re

    text = path.read_text() if path.exists() else header
    pat = re.compile(rf"<!-- {re.escape(name)}:begin -->.*?<!-- {re.escape(name)}:end -->\n?", re.S)
    text = pat.sub(lambda _: section, text) if pat.search(text) else text.rstrip("\n") + "\n\n" + section
    path.write_text(text)
