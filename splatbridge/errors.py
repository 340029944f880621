"""The error types users see: one clear message saying where, what was expected and what came."""

from __future__ import annotations


class SplatbridgeError(Exception):
    """Base of every error splatbridge raises on purpose (the CLI prints these without a traceback)."""


class InputError(SplatbridgeError, ValueError):
    """An outside file or value is not what a reader expected (names the file and the problem)."""


class GraphError(SplatbridgeError):
    """A graph YAML is invalid; carries every problem found, not just the first."""

    def __init__(self, problems: list[str] | str, source: str | None = None):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        self.source = source
        head = f"{source}: " if source else ""
        if len(self.problems) == 1:
            msg = head + self.problems[0]
        else:
            msg = f"{head}{len(self.problems)} errors encountered:\n" + "\n".join(
                f"  - {p}" for p in self.problems
            )
        super().__init__(msg)


class NodeError(SplatbridgeError):
    """A node failed while running; names the graph node, its op and function."""

    def __init__(self, message: str, *, node: str | None = None, op: str | None = None):
        self.node = node
        self.op = op
        super().__init__(message)


class PluginError(SplatbridgeError):
    """Registration failed: two distributions claim one op, or a plugin is malformed."""


class CacheError(SplatbridgeError):
    """The cache cannot store or read an entry (full disk, unserialisable artifact...)."""


class MissingDependencyError(SplatbridgeError, ImportError):
    """An optional dependency is missing where it is used; says how to install it."""

    def __init__(self, package: str, feature: str, extra: str | None = None):
        how = f"pip install 'splatbridge[{extra}]'" if extra else f"pip install {package}"
        super().__init__(f"{feature} needs the optional package '{package}': {how}")


def require(module: str, feature: str, extra: str | None = None):
    """Import an optional dependency or raise MissingDependencyError naming the install command."""
    import importlib

    try:
        return importlib.import_module(module)  # cache-key: dynamic import; callers' literal names are followed
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingDependencyError(module.split(".")[0], feature, extra) from exc
