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
