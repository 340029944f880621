"""The artifacts package's import rules (docs/architecture.md): the engine loads the base only, every
artifact name still imports from ``splatbridge.artifacts``, and no module of the package (or a format
module it uses) takes part in an import cycle, lazy imports included."""

import ast
import subprocess
import sys
from pathlib import Path

import splatbridge
import splatbridge.artifacts as artifacts

ROOT = Path(splatbridge.__file__).parent
ENGINE = ["splatbridge.cache", "splatbridge.runner", "splatbridge.node", "splatbridge.graph", "splatbridge.registry"]


def test_engine_imports_only_the_artifact_base():
    code = ("import sys\n" + "".join(f"import {m}\n" for m in ENGINE)
            + "print(sorted(m for m in sys.modules if m.startswith('splatbridge.artifacts')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['splatbridge.artifacts', 'splatbridge.artifacts.artifact']"


def test_every_public_name_resolves_and_every_kind_loads():
    for name in artifacts.__all__:
        assert getattr(artifacts, name) is not None, name
    for kind in artifacts._KINDS:
        cls = artifacts.ARTIFACT_TYPES.get(kind)
        assert cls is not None and cls.kind == kind, kind


def _imports(path: Path, module: str) -> set[str]:
    """Absolute names of the splatbridge modules a file imports, at any depth (lazy imports too)."""
    pkg = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for n in ast.walk(ast.parse(path.read_text())):
        if isinstance(n, ast.Import):
            out |= {a.name for a in n.names}
        elif isinstance(n, ast.ImportFrom):
            base = n.module or ""
            if n.level:
                parts = pkg.split(".")
                base = ".".join(parts[: len(parts) - n.level + 1] + ([base] if base else []))
            out.add(base)
            out |= {f"{base}.{a.name}" for a in n.names}
    return {m for m in out if m.startswith("splatbridge")}


def test_no_import_cycle_through_the_artifacts():
    files = {}
    for p in ROOT.rglob("*.py"):
        rel = p.relative_to(ROOT.parent).with_suffix("")
        name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        files[name] = p
    # an ancestor package is initialised before any of its modules anyway: `from .. import atomic` is an
    # edge to splatbridge.atomic, not to splatbridge/__init__
    graph = {m: {i for i in _imports(p, m) if i in files and i != m and not m.startswith(i + ".")}
             for m, p in files.items()}
    # the package imports its own submodules (the lazy re-exports); only edges back up are cycles
    start = [m for m in graph if m.startswith("splatbridge.artifacts") or m in ("splatbridge.cad_io", "splatbridge.atomic")]
    for s in start:
        seen, stack = set(), [(s, (s,))]
        while stack:
            m, path = stack.pop()
            for nxt in graph.get(m, ()):
                if nxt == s and not (s == "splatbridge.artifacts" and m.startswith("splatbridge.artifacts.")):
                    raise AssertionError("import cycle: " + " -> ".join(path + (s,)))
                if nxt not in seen and nxt != "splatbridge.artifacts":
                    seen.add(nxt)
                    stack.append((nxt, path + (nxt,)))
