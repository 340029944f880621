"""Op manifest: what `validate`, `nodes` and `describe` need to know about every op (names, params schema,
input/output kinds, source modules and files), stored so that they run without importing the methods
(torch, Warp, OCP).

The manifest is built by importing every plugin once (``registry.discover``): at install (``make`` runs
``splatbridge nodes --refresh``), else on first use after an install or a source change, and stored as
``<cache root>/manifests/<key>.json``. The key covers the entry points of the node and artifact groups
(``registry.GROUP`` / ``ARTIFACT_GROUP``) with their distributions and versions, the installed
distributions' metadata folders (name and version), the
``SPLATBRIDGE_PLUGINS`` / ``SPLATBRIDGE_DISABLE_PLUGINS`` settings, and the content of every source file
of the plugin packages and of the engine (read as files, not imported). A manifest with a plugin import
error is not stored (the error may be fixed by installing something the key cannot see).

Params models are rebuilt from the manifest (types as expressions over builtins / Literal / unions /
list / tuple / dict, constraints as pydantic ``Field`` arguments) and checked against the real model's
JSON schema when the manifest is built; an op whose model cannot be rebuilt exactly is marked, and its
module is imported when its params are validated. Anything else (``spec.fn``) imports the module too.

Each op also carries its code identity as the runner computes it (module hashes, dependency versions,
``__key_settings__`` values) with the stat of every file read, so ``explain`` computes a run's keys
without importing the methods; a changed file makes that op fall back to importing its module.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import os
import sys
import types
import typing
from importlib.metadata import entry_points
from pathlib import Path
from typing import Annotated, Any, Literal

import pydantic

from .node import InputSpec, _InputFileMarker
from .registry import ARTIFACT_GROUP, GROUP, PluginInfo, Registry

SCHEME = 2  # 2: per-op code identity (explain keys nodes without importing them)
KEEP = 8  # manifests kept per cache root (several installs may share one)
_SOURCE_SUFFIXES = (".py", ".yaml", ".yml", ".json")
# annotated_types constraint class -> pydantic Field argument
_CONSTRAINTS = {"Gt": "gt", "Ge": "ge", "Lt": "lt", "Le": "le", "MultipleOf": "multiple_of",
                "MinLen": "min_length", "MaxLen": "max_length"}


class _NotRebuildable(Exception):
    pass


# ---------------------------------------------------------------------------------------------- key
def _package_files(module: str) -> list[Path]:
    """Source files of a plugin module's top package, found without importing the module itself."""
    top = module.split(":")[0]
    try:
        spec = importlib.util.find_spec(top)  # imports the parent packages only (cheap by rule)
    except (ImportError, ValueError):
        return []
    if spec is None:
        return []
    if spec.submodule_search_locations:
        files = []
        for loc in spec.submodule_search_locations:
            files += [p for p in Path(loc).rglob("*") if p.suffix in _SOURCE_SUFFIXES and p.is_file()
                      and "__pycache__" not in p.parts]
        return sorted(files)
    return [Path(spec.origin)] if spec.origin and os.path.isfile(spec.origin) else []


def manifest_key(eps=None) -> str:
    """eps: ``importlib.metadata.entry_points()`` if the caller has it (one scan of the installed
    distributions serves the key and the artifact-type loading)."""
    eps = entry_points() if eps is None else eps
    h = hashlib.sha256(f"scheme {SCHEME} python {sys.version_info[:2]}\n".encode())
    h.update(f"disable={os.environ.get('SPLATBRIDGE_DISABLE_PLUGINS', '')}\n"
             f"plugins={os.environ.get('SPLATBRIDGE_PLUGINS', '')}\n".encode())
    modules = []
    for group in (GROUP, ARTIFACT_GROUP):
        for ep in sorted(eps.select(group=group), key=lambda e: (e.name, e.value)):
            dist = (ep.dist.name, ep.dist.version) if ep.dist else ("?", "?")
            h.update(f"{group} {ep.name} {ep.value} {dist}\n".encode())
            modules.append(ep.value)
    modules += [m.strip() for m in os.environ.get("SPLATBRIDGE_PLUGINS", "").split(",") if m.strip()]
    files = {p for m in modules for p in _package_files(m)}
    files |= {p for p in Path(__file__).parent.rglob("*.py") if "__pycache__" not in p.parts}
    for p in sorted(files):
        h.update(f"{p}\n".encode())
        h.update(hashlib.sha256(p.read_bytes()).digest())
    h.update("\n".join(_installed()).encode())
    return h.hexdigest()


def _installed() -> list[str]:
    """Names of the installed distributions' metadata folders (``name-version.dist-info``) on sys.path:
    any install, upgrade or removal changes them, so the stored dependency versions stay true."""
    out = []
    for entry in dict.fromkeys(sys.path):
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        out += [f"{entry}/{n}" for n in names if n.endswith((".dist-info", ".egg-info"))]
    return sorted(out)


def _settings_env() -> dict:
    """What the stored ``__key_settings__`` values were read under: a module's settings (the rasteriser's
    thread count) follow the CPU count and ``SPLATBRIDGE_*`` variables at import."""
    return {"cpu_count": os.cpu_count(),
            "env": {k: v for k, v in sorted(os.environ.items()) if k.startswith("SPLATBRIDGE_")
                    and k not in ("SPLATBRIDGE_CACHE", "SPLATBRIDGE_DEBUG")}}


def _root() -> Path:
    env = os.environ.get("SPLATBRIDGE_CACHE")
    return (Path(env).expanduser() if env else Path.home() / ".cache" / "splatbridge") / "manifests"


# ---------------------------------------------------------------------------------------------- build
def _type_expr(t) -> str:
    """A Python expression for a params annotation (Annotated metadata stripped), or _NotRebuildable."""
    origin, args = typing.get_origin(t), typing.get_args(t)
    if t is type(None) or t is None:
        return "None"
    if t in (int, float, str, bool, bytes):
        return t.__name__
    if t is Any:
        return "Any"
    if origin is Annotated:  # nested (list[Annotated[float, Field(ge=0)]]): known constraints only
        kw = {}
        for m in args[1:]:
            for c in (m.metadata if isinstance(m, pydantic.fields.FieldInfo) else [m]):
                if type(c).__name__ not in _CONSTRAINTS:
                    raise _NotRebuildable(f"constraint {c!r} in {t!r}")
                kw[_CONSTRAINTS[type(c).__name__]] = getattr(c, _CONSTRAINTS[type(c).__name__])
        inner = _type_expr(args[0])
        return f"Annotated[{inner}, Field({', '.join(f'{k}={v!r}' for k, v in kw.items())})]" if kw else inner
    if origin in (typing.Union, types.UnionType):
        return " | ".join(_type_expr(a) for a in args)
    if origin is Literal:
        if not all(isinstance(a, (str, int, bool)) for a in args):
            raise _NotRebuildable(f"Literal of {args!r}")
        return "Literal[" + ", ".join(repr(a) for a in args) + "]"
    if origin in (list, tuple, dict, set, frozenset):
        inner = ", ".join("..." if a is Ellipsis else _type_expr(a) for a in args)
        return f"{origin.__name__}[{inner}]" if args else origin.__name__
    raise _NotRebuildable(f"type {t!r}")


def _field_entry(f) -> dict:
    constraints, file_param = {}, False
    for m in f.metadata:
        if isinstance(m, _InputFileMarker):
            file_param = True
            continue
        name = type(m).__name__
        if name not in _CONSTRAINTS:
            raise _NotRebuildable(f"constraint {m!r}")
        constraints[_CONSTRAINTS[name]] = getattr(m, _CONSTRAINTS[name])
    entry = {"type": _type_expr(f.annotation), "required": f.is_required(), "description": f.description,
             "constraints": constraints, "file": file_param}
    if not f.is_required():
        entry["default"] = f.default
    json.dumps(entry, allow_nan=False)  # defaults must be plain data
    return entry


def _as_type(ann, value):
    """A default read back from JSON in its declared type (a tuple default comes back as a list)."""
    try:
        return pydantic.TypeAdapter(ann).validate_python(value)
    except (pydantic.ValidationError, TypeError, pydantic.PydanticSchemaGenerationError):
        return value


def _rebuild(name: str, fields: dict) -> type[pydantic.BaseModel]:
    ns = {"Literal": Literal, "None": None, "Any": Any, "Annotated": Annotated, "Field": pydantic.Field}
    defs = {}
    for fname, e in fields.items():
        ann = eval(e["type"], {"__builtins__": {"int": int, "float": float, "str": str, "bool": bool, "bytes": bytes,
                                                 "list": list, "tuple": tuple, "dict": dict, "set": set,
                                                 "frozenset": frozenset}}, ns)  # cache-key: manifest-only
        if e["file"]:
            ann = Annotated[ann, _InputFileMarker()]
        default = ... if e["required"] else _as_type(ann, e["default"])
        defs[fname] = (ann, pydantic.Field(default, description=e["description"], **e["constraints"]))
    return pydantic.create_model(name, __config__=pydantic.ConfigDict(extra="forbid", arbitrary_types_allowed=True),
                                 **defs)


def _op_entry(spec) -> dict:
    import inspect

    fn = inspect.unwrap(spec.fn)
    try:
        file, line = inspect.getsourcefile(fn), inspect.getsourcelines(fn)[1]
    except (OSError, TypeError):
        file, line = None, None
    model = spec.params_model
    entry = {"op": spec.op, "version": spec.version, "module": spec.module, "qualname": fn.__qualname__,
             "file": str(Path(file).resolve()) if file else None, "line": line, "distribution": spec.distribution,
             "description": spec.description, "requires": list(spec.requires), "resources": dict(spec.resources),
             "thread_safe": spec.thread_safe, "always_run": spec.always_run,
             "inputs": [[i.name, i.type.kind, i.optional] for i in spec.inputs], "output": spec.output.kind,
             "model_name": model.__name__, "param_fields": spec.param_fields(), "fields": None}
    try:
        fields = {n: _field_entry(f) for n, f in model.model_fields.items()}
        want = {k: v for k, v in model.model_json_schema().items() if k != "description"}  # the docstring
        if _rebuild(model.__name__, fields).model_json_schema() == want:
            entry["fields"] = fields
    except (_NotRebuildable, TypeError, ValueError, NameError, SyntaxError, pydantic.PydanticSchemaGenerationError):
        pass
    entry["param_fields"] = json.loads(json.dumps(entry["param_fields"], default=repr))
    entry["code"] = _code_entry(spec)
    return entry


def _code_entry(spec) -> dict | None:
    """The op's code identity as the runner computes it (every plugin is imported here), with the stat of
    every file it read and the ``__key_settings__`` of its modules: ``explain`` keys nodes from it without
    importing the methods. None when the identity cannot be computed (the run reports why)."""
    from .errors import CacheError
    from .runner import code_identity_of, module_settings

    try:
        ident = code_identity_of(spec)
    except CacheError:
        return None
    settings = module_settings(ident)
    return {"hash": ident.hash, "modules": ident.modules, "dependencies": ident.dependencies,
            "third_party": list(ident.third_party), "files": [[p, list(sig)] for p, sig in ident.files],
            "settings": settings, "settings_env": _settings_env() if settings else None}


def build() -> dict:
    """Import every plugin (registry discovery) and describe each op."""
    from .registry import discover

    reg = discover()
    return {"scheme": SCHEME, "ops": {op: _op_entry(s) for op, s in sorted(reg.ops.items())},
            "plugins": [vars(p) for p in reg.plugins]}


def load(refresh: bool = False, eps=None) -> dict:
    """The manifest for the installed plugins and sources: read when stored, else built (and stored)."""
    path = _root() / f"{manifest_key(eps)}.json"
    if not refresh and path.is_file():
        try:
            data = json.loads(path.read_text())
            if data.get("scheme") == SCHEME:
                return data
        except (OSError, ValueError):
            pass  # unreadable: rebuild
    data = build()
    if not any(p.get("error") for p in data["plugins"]):
        from . import atomic

        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic.write_text(path, json.dumps(data, indent=1, default=repr), fsync=False)
            for old in sorted(path.parent.glob("*.json"), key=lambda q: q.stat().st_mtime)[:-KEEP]:
                old.unlink(missing_ok=True)  # manifests of earlier installs / sources
        except OSError:
            pass  # a read-only cache: the manifest is rebuilt next time
    return data


# ---------------------------------------------------------------------------------------------- use
class ManifestSpec:
    """A NodeSpec stand-in read from the manifest; the real spec (imported) backs whatever it lacks."""

    def __init__(self, e: dict):
        self._e = e
        self.op, self.version, self.module = e["op"], e["version"], e["module"]
        self.distribution, self.description = e["distribution"], e["description"]
        self.requires, self.resources = tuple(e["requires"]), dict(e["resources"])
        self.thread_safe, self.always_run = e["thread_safe"], e["always_run"]
        self.source = f"{e['file']}:{e['line']}" if e["file"] else None
        self._model = None
        self._real = None

    def real(self):
        if self._real is None:
            importlib.import_module(self.module)  # cache-key: dynamic import; the plugin loader, not node code
            from .node import DECLARED

            self._real = next(s for s in reversed(DECLARED) if s.op == self.op and s.module == self.module)
            self._real.distribution = self.distribution
        return self._real

    def _kind(self, kind: str):
        from .artifacts import ARTIFACT_TYPES

        t = ARTIFACT_TYPES.get(kind)
        if t is None:
            raise LookupError(kind)
        return t

    @property
    def inputs(self) -> list[InputSpec]:
        try:
            return [InputSpec(n, self._kind(k), opt) for n, k, opt in self._e["inputs"]]
        except LookupError:  # a plugin's artifact type: import the op
            return self.real().inputs

    @property
    def input_names(self) -> list[str]:
        return [n for n, _, _ in self._e["inputs"]]

    @property
    def output(self):
        try:
            return self._kind(self._e["output"])
        except LookupError:
            return self.real().output

    @property
    def params_model(self) -> type[pydantic.BaseModel]:
        if self._model is None:
            self._model = (_rebuild(self._e["model_name"], self._e["fields"]) if self._e["fields"] is not None
                           else self.real().params_model)
        return self._model

    @property
    def file_params(self) -> list[str]:
        if self._e["fields"] is None:
            return self.real().file_params
        return [n for n, f in self._e["fields"].items() if f["file"]]

    def param_fields(self) -> dict[str, dict]:
        """As NodeSpec.param_fields; defaults in their declared type (a tuple stays a tuple)."""
        fields = self.params_model.model_fields
        return {n: {**f, "default": None if f["required"] else fields[n].default} if n in fields else f
                for n, f in self._e["param_fields"].items()}

    def stored_identity(self):
        """(CodeIdentity, {module: settings}) from the manifest when every file it read is unchanged (and
        the settings were read under the same CPU count and variables), else None: then the caller
        computes it from the imported module, as a run does."""
        from .cache import CodeIdentity, _stat_sig

        c = self._e.get("code")
        if not c or any(_stat_sig(p) != tuple(sig) for p, sig in c["files"]):
            return None
        if c["settings"] and c["settings_env"] != _settings_env():
            return None
        ident = CodeIdentity(c["hash"], dict(c["modules"]), dict(c["dependencies"]), tuple(c["third_party"]),
                             tuple((p, tuple(sig)) for p, sig in c["files"]))
        return ident, dict(c["settings"])

    def validate_params(self, params: dict) -> pydantic.BaseModel:
        return self.params_model.model_validate(params)

    def needs(self) -> dict[str, int]:
        need = dict(self.resources)
        if not self.thread_safe:
            need[f"op:{self.op}"] = 1
        return need

    def __getattr__(self, name: str) -> Any:  # fn, call, extra, ...: the imported spec
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.real(), name)


def registry(refresh: bool = False) -> Registry:
    """A Registry of ManifestSpecs (no method imported) for validate / nodes / describe."""
    eps = entry_points()
    data = load(refresh, eps)
    from . import registry as _registry

    reg = Registry()
    reg.ops = {op: ManifestSpec(e) for op, e in data["ops"].items()}
    reg.plugins = [PluginInfo(**p) for p in data["plugins"]]
    for p in reg.errors:  # as get_registry() warns
        key = f"{p.distribution}:{p.name}"
        if key not in _registry._reported:
            _registry._reported.add(key)
            sys.stderr.write(f"warning: splatbridge plugin '{p.name}' from '{p.distribution}' failed to "
                             f"load ({p.error}); `splatbridge nodes --verbose` lists plugins\n")
    for ep in eps.select(group=ARTIFACT_GROUP):  # plugin artifact types, as discover() loads them
        try:
            ep.load()
        except Exception:  # reported by the manifest's plugin list when it was built
            pass
    return reg

