"""@node: turns a plain function into a typed graph operation (inputs, params model, output type).

The function's signature is its wiring: positional parameters annotated with Artifact types are the
inputs, keyword-only parameters are the params (validated by a pydantic model built from the
signature, ``extra="forbid"``), and the return annotation is the output type. An op with many params
may state them once in a pydantic config model instead (nerfstudio style): ``@node(..., params=FitConfig)``
on ``def f(a: A, **params)``; the model is then the params model as it is. The decorated function is
returned unchanged apart from a ``__splatbridge__`` attribute, so it stays callable without the engine.
"""

from __future__ import annotations

import contextvars
import inspect
import types
import typing
from dataclasses import dataclass, field
from typing import Annotated, Any, Callable

import pydantic

from .artifacts import Artifact
from .errors import PluginError


class _InputFileMarker:
    """Marks a str param as a path whose *content* enters the cache key (a file, or a folder's files)."""

    def __repr__(self):
        return "input file"


InputPath = Annotated[str, _InputFileMarker()]
"""Type for params naming an input file or folder: editing the file invalidates the node's cache entry."""


@dataclass(frozen=True)
class InputSpec:
    name: str
    type: type[Artifact]
    optional: bool = False


@dataclass
class NodeSpec:
    op: str
    version: str
    fn: Callable
    inputs: list[InputSpec]
    params_model: type[pydantic.BaseModel]
    output: type[Artifact]
    description: str
    requires: tuple[str, ...] = ()  # extra distributions whose versions enter the key (imports are found anyway)
    resources: dict[str, int] = field(default_factory=dict)  # runner-held units while the node runs
    thread_safe: bool = True  # False: never two calls of this op at once
    always_run: bool = False  # side effects outside the cache (exports to a user path): never a cache hit
    distribution: str | None = None  # filled by the registry
    module: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def file_params(self) -> list[str]:
        return [n for n, f in self.params_model.model_fields.items()
                if any(isinstance(m, _InputFileMarker) for m in f.metadata)]

    def needs(self) -> dict[str, int]:
        """Resources the runner reserves while this op runs (``op:<op>`` for thread_safe=False)."""
        need = dict(self.resources)
        if not self.thread_safe:
            need[f"op:{self.op}"] = 1
        return need

    @property
    def input_names(self) -> list[str]:
        return [i.name for i in self.inputs]

    def param_fields(self) -> dict[str, dict]:
        """name -> {type, default, description} for CLI help and `describe`."""
        out = {}
        for name, f in self.params_model.model_fields.items():
            out[name] = {
                "type": _type_name(f.annotation),
                "default": None if f.is_required() else f.default,
                "required": f.is_required(),
                "description": f.description or "",
                "constraints": [str(m) for m in f.metadata],
            }
        return out

    def validate_params(self, params: dict) -> pydantic.BaseModel:
        return self.params_model.model_validate(params)

    def call(self, inputs: dict[str, Artifact | None], params: dict) -> Artifact:
        args = [inputs.get(i.name) for i in self.inputs]
        return self.fn(*args, **params)


def _type_name(t) -> str:
    """Readable type for help text: drops Annotated metadata, `X | None` stays as written."""
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin is Annotated:
        return _type_name(args[0])
    if origin in (typing.Union, types.UnionType):
        return " | ".join("None" if a is type(None) else _type_name(a) for a in args)
    if origin is typing.Literal:
        return "Literal[" + ", ".join(repr(a) for a in args) + "]"
    if origin is not None:
        name = getattr(origin, "__name__", str(origin))
        return f"{name}[{', '.join('...' if a is Ellipsis else _type_name(a) for a in args)}]"
    if isinstance(t, type):
        return t.__name__
    return str(t).replace("typing.", "")


# nodes declared at import time, in order; the registry attributes them to distributions
DECLARED: list[NodeSpec] = []


def _artifact_type(annotation, where: str) -> tuple[type[Artifact], bool]:
    """(type, optional) for an input annotation `T` or `T | None`."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(annotation)) == 2:
            t, _ = _artifact_type(args[0], where)
            return t, True
    if isinstance(annotation, type) and issubclass(annotation, Artifact):
        return annotation, False
    raise PluginError(f"{where}: positional parameter must be annotated with an Artifact type, got {annotation!r}")


def node(op: str, *, version: str = "1", requires: tuple[str, ...] | list[str] = (), description: str | None = None,
         always_run: bool = False, resources: dict[str, int] | None = None, thread_safe: bool = True,
         params: type[pydantic.BaseModel] | None = None):
    """Declare a graph operation named ``op`` (namespaced: ``sample.poisson_disk``, ``myorg.sampler``).

    version: bump by hand when behaviour changes (the node's source hash is in the cache key too).
    requires: optional; distributions whose version should enter the cache key beyond those found
        automatically (the distributions of every third-party module the node's code imports, and what
        they require). For a library loaded without an import statement (a plugin found at run time).
    resources: units of named resources the node holds while it runs, e.g. ``{"pymeshlab": 1}`` for a
        library that is not thread-safe; the runner never runs nodes whose needs exceed a resource's
        capacity (1 unless ``run_graph(resources=...)`` says otherwise) at the same time.
    thread_safe: False when two calls of this op must never overlap (its own resource ``op:<op>``).
    always_run: for ops whose point is a side effect (writing a file the user named): run every time,
        so a deleted export is rewritten; the result is still stored, so downstream nodes can hit.
    params: a pydantic model (``extra="forbid"``) holding the op's params, each field with its type,
        default, constraints and description; the function then takes them as ``**params`` (called with
        the validated values, field by field) and declares no keyword-only params of its own.
    """
    if not isinstance(op, str) or "." not in op or op.startswith(".") or op.endswith("."):
        raise PluginError(f"op name must be namespaced like 'sample.poisson_disk', got {op!r}")

    def deco(fn: Callable) -> Callable:
        where = f"{fn.__module__}.{fn.__qualname__} (op '{op}')"
        hints = typing.get_type_hints(fn, include_extras=True)
        sig = inspect.signature(fn)
        inputs: list[InputSpec] = []
        fields: dict[str, Any] = {}
        for p in sig.parameters.values():
            ann = hints.get(p.name, p.annotation)
            if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD):
                t, optional = _artifact_type(ann, where)
                if p.default is not inspect.Parameter.empty and p.default is not None:
                    raise PluginError(f"{where}: input '{p.name}' may only default to None")
                inputs.append(InputSpec(p.name, t, optional or p.default is None))
            elif p.kind == p.KEYWORD_ONLY and params is not None:
                raise PluginError(f"{where}: param '{p.name}' is declared in the signature and params= "
                                  f"{params.__name__} is given; state the params once, in the model")
            elif p.kind == p.VAR_KEYWORD and params is not None:
                continue
            elif p.kind == p.KEYWORD_ONLY:
                if ann is inspect.Parameter.empty:
                    raise PluginError(f"{where}: param '{p.name}' needs a type annotation")
                default = ... if p.default is inspect.Parameter.empty else p.default
                fields[p.name] = (ann, default)
            else:
                raise PluginError(f"{where}: *args/**kwargs are not allowed in a node signature")
        out = hints.get("return")
        if not (isinstance(out, type) and issubclass(out, Artifact)):
            raise PluginError(f"{where}: return annotation must be an Artifact type, got {out!r}")
        if params is None:
            model = pydantic.create_model(
                f"{fn.__name__}_params", __config__=pydantic.ConfigDict(extra="forbid", arbitrary_types_allowed=True),
                **fields)
        elif isinstance(params, type) and issubclass(params, pydantic.BaseModel) and \
                params.model_config.get("extra") == "forbid":
            model = params
        else:
            raise PluginError(f"{where}: params must be a pydantic model with extra='forbid', got {params!r}")
        doc = description or (inspect.getdoc(fn) or "").split("\n\n")[0].replace("\n", " ")
        res = dict(resources or {})
        bad = [k for k, v in res.items() if not isinstance(k, str) or not isinstance(v, int) or v < 1]
        if bad:
            raise PluginError(f"{where}: resources must map names to positive integer units, got {resources!r}")
        spec = NodeSpec(op, str(version), fn, inputs, model, out, doc, tuple(requires), always_run=always_run,
                        module=fn.__module__, resources=res, thread_safe=bool(thread_safe))
        fn.__splatbridge__ = spec
        DECLARED.append(spec)
        return fn

    return deco


# ----------------------------------------------------------------------------------------------
# progress: nodes report long work through the runner's event hook, thread-safely via a contextvar

_progress_sink: contextvars.ContextVar[Callable | None] = contextvars.ContextVar("splatbridge_progress", default=None)


def progress(done: float, total: float | None = None, message: str = "", **future) -> None:
    """Report progress of the running node (no-op outside the engine)."""
    sink = _progress_sink.get()
    if sink is not None:
        sink(done=done, total=total, message=message)


def _set_progress_sink(sink: Callable | None):
    return _progress_sink.set(sink)


def _reset_progress_sink(token) -> None:
    _progress_sink.reset(token)
