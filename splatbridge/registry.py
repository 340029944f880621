"""Registry of ops: built-ins and third-party plugins, both discovered through entry points.

Entry-point group ``GROUP`` (the DESIGN contract name): each entry point names a module whose import registers ops
(``@node``). One broken plugin never breaks the others: its import error is recorded and reported once.
Two distributions claiming one op name is an error naming both. ``SPLATBRIDGE_DISABLE_PLUGINS=1``
turns off every third-party plugin, ``=name,name`` the named entry points / distributions.
``SPLATBRIDGE_PLUGINS=module,module`` registers uninstalled modules during development.
"""

from __future__ import annotations

import difflib
import importlib
import os
import sys
import threading
from dataclasses import dataclass, field
from importlib.metadata import entry_points

from .node import DECLARED, NodeSpec
from .errors import GraphError, PluginError

GROUP = "splatbridge.nodes"
ARTIFACT_GROUP = "splatbridge.artifacts"
BUILTIN_DIST = "splatbridge"


@dataclass
class PluginInfo:
    name: str  # entry point name
    target: str  # module path
    distribution: str
    version: str
    ops: list[str] = field(default_factory=list)
    error: str | None = None
    disabled: bool = False


class Registry:
    def __init__(self):
        self.ops: dict[str, NodeSpec] = {}
        self.plugins: list[PluginInfo] = []
        self.conflicts: list[str] = []

    # -- lookup
    def get(self, op: str) -> NodeSpec:
        try:
            return self.ops[op]
        except KeyError:
            raise GraphError(f"unknown op '{op}'{self.suggest(op)}") from None

    def suggest(self, op: str) -> str:
        close = difflib.get_close_matches(op, self.ops, n=3, cutoff=0.6)
        return f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""

    def __contains__(self, op: str) -> bool:
        return op in self.ops

    @property
    def errors(self) -> list[PluginInfo]:
        return [p for p in self.plugins if p.error]

    # -- registration
    def add(self, spec: NodeSpec, distribution: str) -> None:
        have = self.ops.get(spec.op)
        if have is not None and have.fn is not spec.fn:
            if have.distribution == distribution and have.module == spec.module and have.fn.__qualname__ == spec.fn.__qualname__:
                return  # the same function seen again (module re-import)
            raise PluginError(
                f"op '{spec.op}' is registered by two distributions: '{have.distribution}' "
                f"({have.module}.{have.fn.__qualname__}) and '{distribution}' ({spec.module}.{spec.fn.__qualname__}); "
                f"register one under its own namespace (e.g. 'myorg.{spec.op.split('.', 1)[1]}')"
            )
        spec.distribution = distribution
        self.ops[spec.op] = spec

    def load_module(self, module: str, distribution: str, version: str, name: str | None = None) -> PluginInfo:
        info = PluginInfo(name or module, module, distribution, version)
        self.plugins.append(info)
        start = len(DECLARED)
        try:
            mod = importlib.import_module(module)  # cache-key: dynamic import; the plugin loader, not node code
        except Exception as exc:  # one broken plugin must not break the others
            info.error = f"{type(exc).__name__}: {exc}"
            return info
        new = DECLARED[start:]
        if not new:  # module imported before (e.g. by another plugin): collect its specs by module prefix
            prefix = mod.__name__
            new = [s for s in DECLARED if s.module == prefix or s.module.startswith(prefix + ".")]
        for spec in new:
            try:
                self.add(spec, distribution)
                info.ops.append(spec.op)
            except PluginError as exc:
                self.conflicts.append(str(exc))
                info.error = str(exc)
        return info


def _disabled() -> tuple[bool, set[str]]:
    raw = os.environ.get("SPLATBRIDGE_DISABLE_PLUGINS", "").strip()
    if raw in ("", "0"):
        return False, set()
    if raw.lower() in ("1", "true", "all", "yes"):
        return True, set()
    return False, {x.strip() for x in raw.split(",") if x.strip()}


def discover() -> Registry:
    """Build a registry from entry points (built-ins first) and SPLATBRIDGE_PLUGINS modules."""
    reg = Registry()
    all_off, off = _disabled()
    eps = sorted(entry_points(group=GROUP), key=lambda e: (e.dist.name != BUILTIN_DIST if e.dist else True, e.name))
    for ep in eps:
        dist = ep.dist.name if ep.dist else "?"
        version = ep.dist.version if ep.dist else "?"
        if dist != BUILTIN_DIST and (all_off or ep.name in off or dist in off):
            reg.plugins.append(PluginInfo(ep.name, ep.value, dist, version, disabled=True))
            continue
        reg.load_module(ep.value, dist, version, ep.name)
    for module in filter(None, (m.strip() for m in os.environ.get("SPLATBRIDGE_PLUGINS", "").split(","))):
        reg.load_module(module, f"dev:{module}", "dev")
    for ep in entry_points(group=ARTIFACT_GROUP):
        try:
            ep.load()
        except Exception as exc:
            dist = ep.dist.name if ep.dist else "?"
            reg.plugins.append(PluginInfo(ep.name, ep.value, dist, "?", error=f"{type(exc).__name__}: {exc}"))
    if reg.conflicts:
        raise PluginError("\n".join(reg.conflicts))
    return reg


_lock = threading.Lock()
_default: Registry | None = None
_reported: set[str] = set()


def get_registry(refresh: bool = False) -> Registry:
    """The process-wide registry (discovered once). Plugin import errors are warned about once."""
    global _default
    with _lock:
        if _default is None or refresh:
            _default = discover()
            for p in _default.errors:
                key = f"{p.distribution}:{p.name}"
                if key not in _reported:
                    _reported.add(key)
                    sys.stderr.write(f"warning: splatbridge plugin '{p.name}' from '{p.distribution}' failed to "
                                     f"load ({p.error}); `splatbridge nodes --verbose` lists plugins\n")
        return _default


def dist_version(name: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        mod = sys.modules.get(name)
        return getattr(mod, "__version__", "unknown")
