"""Content-addressed cache: keys, manifests, blobs, per-key locks, verification and gc.

Layout under the root: ``keys/<key>.json`` (manifest: output kind, files and their sha256, output digest)
and ``blobs/<sha256>`` (file contents). Every write is atomic (temp file in the same directory, fsync,
``os.replace``) and guarded by a per-key file lock, so parallel workers — also on other machines sharing
the file system — never see a torn entry. Reads verify every blob; a corrupt entry is a miss (with a
warning). Nothing is pickled: artifacts are stored in their own file formats.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.metadata
import importlib.util
import json
import os
import re
import shutil
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from filelock import FileLock

from . import atomic
from .artifacts import ARTIFACT_TYPES, Artifact, digest_files
from .errors import CacheError

SCHEME = 2  # 2: dependency versions from the closure's imports ("dependencies"), not only `requires`


def default_root() -> Path:
    env = os.environ.get("SPLATBRIDGE_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "splatbridge"


# ----------------------------------------------------------------------------------------------
# keys


def canonical_json(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False).encode()


# ----------------------------------------------------------------------------------------------
# code identity: the project modules a node's module imports (transitively) and the versions of the
# third-party distributions they import


# a source line carrying this comment may import by a computed name (the engine's plugin loader,
# ``errors.require`` whose callers' literal names are followed instead)
DYNAMIC_IMPORT_OK = "# cache-key: dynamic import"


@dataclass(frozen=True)
class _Source:
    digest: str  # sha256 of the file's bytes
    imports: tuple[str, ...]  # absolute module names, lazy and literal dynamic imports included
    problems: tuple[str, ...]  # dynamic imports the hasher cannot follow
    dynamic: tuple[str, ...]  # "path:line:module" of each literal dynamic import (checked to resolve)


@dataclass(frozen=True)
class CodeIdentity:
    """What a node runs: ``hash`` over ``modules`` (project module -> sha256 of its source) and
    ``dependencies`` (distribution -> version, from the third-party imports of those modules and what
    those distributions require, transitively)."""

    hash: str
    modules: dict
    dependencies: dict
    third_party: tuple[str, ...]  # top-level import names outside the project (stdlib excluded)
    files: tuple = ()  # (path, (mtime_ns, size)) of every module file read: what a stored identity checks


_src_cache: dict[str, tuple[float, int, _Source]] = {}
_closure_cache: dict[tuple, tuple[tuple, CodeIdentity]] = {}


def _read_source(path: str) -> bytes:
    """The bytes of a module's file (one place, so tests can simulate an edit)."""
    return Path(path).read_bytes()


def _module_file(name: str) -> str | None:
    mod = sys.modules.get(name)
    f = getattr(mod, "__file__", None)
    if f is None:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError, AttributeError):
            return None
        f = spec.origin if spec and spec.has_location else None
    return f if f and f.endswith(".py") else None


def _resolve(name: str, level: int, pkg: str) -> str:
    if not level:
        return name
    parts = pkg.split(".")
    parent = ".".join(parts[: len(parts) - level + 1])
    return f"{parent}.{name}" if name else parent


def _call_name(func: ast.expr) -> str | None:
    if isinstance(func, ast.Name):
        return func.id
    if isinstance(func, ast.Attribute):
        return func.attr
    return None


def _literal(node: ast.expr | None) -> str | None:
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _dynamic_import(call: ast.Call, pkg: str, where: str, lines: list[str]) -> tuple[list[str], list[str]]:
    """(modules, problems) of an ``importlib.import_module`` / ``__import__`` / ``require`` call."""
    fn = _call_name(call.func)
    if fn not in ("import_module", "__import__", "require") or not call.args:
        return [], []
    if fn == "require" and not (isinstance(call.func, ast.Name) or
                                (isinstance(call.func, ast.Attribute) and _call_name(call.func.value) == "errors")):
        return [], []
    line = lines[call.lineno - 1] if call.lineno <= len(lines) else ""
    name = _literal(call.args[0])
    if name is None:
        if DYNAMIC_IMPORT_OK in line:
            return [], []
        return [], [f"{where}:{call.lineno}: {fn}({ast.unparse(call.args[0])}) imports a module by a computed name, "
                    f"which the cache key cannot follow; import it by name (or mark the line '{DYNAMIC_IMPORT_OK}: "
                    f"<why>' where its callers pass literal names)"]
    level = 0
    if fn == "__import__":
        lv = next((k.value for k in call.keywords if k.arg == "level"), call.args[4] if len(call.args) > 4 else None)
        level = lv.value if isinstance(lv, ast.Constant) and isinstance(lv.value, int) else 0
        fromlist = next((k.value for k in call.keywords if k.arg == "fromlist"),
                        call.args[3] if len(call.args) > 3 else None)
        extra = [e.value for e in getattr(fromlist, "elts", []) if isinstance(e, ast.Constant) and isinstance(e.value, str)]
    else:
        extra = []
        if name.startswith("."):
            level = len(name) - len(name.lstrip("."))
            name = name[level:]
            anchor = _literal(call.args[1]) if len(call.args) > 1 else _literal(
                next((k.value for k in call.keywords if k.arg == "package"), None))
            if anchor:
                pkg = anchor
    base = _resolve(name, level, pkg)
    return [base] + [f"{base}.{e}" for e in extra], []


def _imports_of(name: str, path: str) -> _Source:
    """A module's source digest, the absolute names of every module it imports (lazy imports and literal
    ``importlib.import_module`` / ``__import__`` names included) and the imports it cannot follow."""
    st = os.stat(path)
    hit = _src_cache.get(path)
    if hit and hit[0] == st.st_mtime_ns and hit[1] == st.st_size:
        return hit[2]
    src = _read_source(path)
    pkg = name if path.endswith("__init__.py") else name.rpartition(".")[0]
    out: list[str] = []
    problems: list[str] = []
    dynamic: list[str] = []
    lines = src.decode("utf-8", "replace").splitlines()
    for n in ast.walk(ast.parse(src)):
        if isinstance(n, ast.Import):
            out += [a.name for a in n.names]
        elif isinstance(n, ast.ImportFrom):
            base = _resolve(n.module or "", n.level, pkg)
            out.append(base)
            out += [f"{base}.{a.name}" for a in n.names]  # `from pkg import submodule`
        elif isinstance(n, ast.Call):
            mods, probs = _dynamic_import(n, pkg, path, lines)
            out += mods
            problems += probs
            if mods:
                dynamic.append(f"{path}:{n.lineno}:{mods[0]}")
    res = _Source(hashlib.sha256(src).hexdigest(), tuple(out), tuple(problems), tuple(dynamic))
    _src_cache[path] = (st.st_mtime_ns, st.st_size, res)
    return res


def _find(name: str):
    try:
        return importlib.util.find_spec(name)
    except (ImportError, ValueError, AttributeError):
        return None


def code_identity(module: str, local_roots: tuple[str, ...]) -> CodeIdentity:
    """The code a node in ``module`` runs: the module's source and every project-local module it imports,
    transitively (local_roots: top-level package names counted as project-local, ``splatbridge`` plus a
    plugin's own), and the versions of the third-party distributions those modules import.

    Raises CacheError when a module in the closure imports by a name the hasher cannot follow.
    Memoised per process; a changed file (mtime or size) is seen on the next call.
    """
    memo_key = (module, local_roots)
    hit = _closure_cache.get(memo_key)
    if hit is not None and all(_stat_sig(p) == sig for p, sig in hit[0]):
        return hit[1]
    seen: dict[str, str] = {}
    files: list[tuple[str, tuple]] = []
    third: set[str] = set()
    problems: list[str] = []
    todo = [module]
    while todo:
        name = todo.pop()
        top = name.split(".")[0]
        if name in seen:
            continue
        if top not in local_roots:
            if top and top != "__future__" and top not in sys.stdlib_module_names:
                third.add(top)
            continue
        path = _module_file(name)
        if path is None:
            continue
        src = _imports_of(name, path)
        seen[name] = src.digest
        files.append((path, _stat_sig(path)))
        problems += src.problems
        for d in src.dynamic:
            where, _, target = d.rpartition(":")
            if target.split(".")[0] in local_roots and _module_file(target) is None:
                problems.append(f"{where}: dynamic import of '{target}' does not resolve to a project module")
        todo.extend(i for i in src.imports if i not in seen)
    if problems:
        raise CacheError("the cache key cannot cover the code of module '" + module + "':\n  "
                         + "\n  ".join(dict.fromkeys(problems)))
    deps = dependency_versions(frozenset(third))
    h = hashlib.sha256()
    for name in sorted(seen):
        h.update(f"{name}={seen[name]}\n".encode())
    ident = CodeIdentity(h.hexdigest(), dict(sorted(seen.items())), deps, tuple(sorted(third)), tuple(files))
    _closure_cache[memo_key] = (tuple(files), ident)
    return ident


def _stat_sig(path: str) -> tuple:
    try:
        st = os.stat(path)
    except OSError:
        return (None,)
    return (st.st_mtime_ns, st.st_size)


def source_hash(module: str, local_roots: tuple[str, ...]) -> tuple[str, dict[str, str]]:
    """(hash, {module: sha256 of its source}) of ``code_identity`` (kept for callers of the old API)."""
    ident = code_identity(module, local_roots)
    return ident.hash, ident.modules


# -- third-party distributions

_dist_memo: dict[frozenset, dict[str, str]] = {}
_pkg_dists: dict[str, list[str]] | None = None


_version_memo: dict[str, str] = {}


def distribution_version(name: str) -> str:
    """A distribution's installed version ('absent' if it is not installed), read once per process."""
    d = _norm(name)
    if d not in _version_memo:
        try:
            _version_memo[d] = importlib.metadata.version(d)
        except importlib.metadata.PackageNotFoundError:
            _version_memo[d] = "absent"
    return _version_memo[d]


def reset_dependency_memo() -> None:
    """Forget the distribution versions read so far (after installing or upgrading in this process)."""
    global _pkg_dists
    _dist_memo.clear()
    _version_memo.clear()
    _info_memo.clear()
    _closure_cache.clear()
    _pkg_dists = None
    importlib.invalidate_caches()


def _norm(dist: str) -> str:
    return re.sub(r"[-_.]+", "-", dist).lower()


def dependency_versions(top_names: frozenset[str]) -> dict[str, str]:
    """{distribution: version} for the distributions providing ``top_names`` (import names) and every
    distribution they require (``Requires-Dist`` without extras, markers evaluated), transitively: so
    the native libraries a wrapper loads (OCP under build123d) are covered. An import name that no
    distribution provides is recorded as ``import:<name>`` = ``absent`` or ``no distribution``."""
    hit = _dist_memo.get(top_names)
    if hit is not None:
        return hit
    global _pkg_dists
    if _pkg_dists is None:
        _pkg_dists = importlib.metadata.packages_distributions()
    out: dict[str, str] = {}
    todo: list[str] = []
    for t in sorted(top_names):
        dists = _pkg_dists.get(t)
        if dists:
            todo += dists
        else:
            out[f"import:{t}"] = "no distribution" if _find(t) is not None else "absent"
    done: set[str] = set()
    while todo:
        d = _norm(todo.pop())
        if d in done:
            continue
        done.add(d)
        info = _dist_info(d)
        if info is None:
            continue  # an unmet optional requirement is not loaded
        out[d] = info[0]
        todo += info[1]
    res = dict(sorted(out.items()))
    _dist_memo[top_names] = res
    return res


_info_memo: dict[str, tuple[str, list[str]] | None] = {}


def _dist_info(d: str) -> tuple[str, list[str]] | None:
    """(version, required distribution names) of an installed distribution, read once per process."""
    if d not in _info_memo:
        try:
            dist = importlib.metadata.distribution(d)
        except importlib.metadata.PackageNotFoundError:
            _info_memo[d] = None
        else:
            _info_memo[d] = (dist.version, _requirements(dist))
    return _info_memo[d]


def _requirements(dist) -> list[str]:
    from packaging.requirements import InvalidRequirement, Requirement

    names = []
    for r in dist.requires or []:
        try:
            req = Requirement(r)
        except InvalidRequirement:
            continue
        if req.marker is not None:
            try:
                if not req.marker.evaluate({"extra": ""}):
                    continue
            except Exception:  # an unknown marker variable: keep the requirement (over-invalidate, never stale)
                pass
        names.append(req.name)
    return names


def file_digest(path: str | Path) -> str:
    """sha256 of a file's bytes, or of a folder's (relative name, bytes) pairs; 'missing' if absent."""
    p = Path(path).expanduser()
    if p.is_file():
        return _sha256_file(p)
    if p.is_dir():
        h = hashlib.sha256()
        for f in sorted(q for q in p.rglob("*") if q.is_file()):
            h.update(str(f.relative_to(p)).encode() + b"\0" + _sha256_file(f).encode())
        return h.hexdigest()
    return "missing"


def key_material(spec, params: dict, input_digests: dict[str, str | None], distribution_version: str,
                 code_hash: str, dependency_versions: dict[str, str]) -> dict:
    """Everything a cache key covers (docs/cache.md "What a key covers")."""
    files = {k: file_digest(params[k]) for k in spec.file_params if params.get(k)}
    return {
        "files": files,
        "scheme": SCHEME,
        "op": spec.op,
        "version": spec.version,
        "code": code_hash,
        "distribution": f"{spec.distribution}=={distribution_version}",
        "dependencies": dependency_versions,
        "params": params,
        "inputs": input_digests,
    }


def key_of(material: dict) -> str:
    try:
        return hashlib.sha256(canonical_json(material)).hexdigest()
    except (TypeError, ValueError) as exc:
        raise CacheError(f"op '{material.get('op')}': params are not plain JSON data ({exc})") from None


# ----------------------------------------------------------------------------------------------
# store


@dataclass
class Manifest:
    key: str
    kind: str
    files: dict[str, str]  # relative name -> sha256
    sizes: dict[str, int]
    digest: str  # artifact digest (feeds downstream keys)
    op: str
    material: dict
    created: float
    seconds: float
    warnings: list[str] = field(default_factory=list)  # what the node warned while computing it (replayed on hits)

    def to_json(self) -> dict:
        return self.__dict__.copy()

    @property
    def size(self) -> int:
        return sum(self.sizes.values())


_fsync_write = atomic.write_bytes  # module-level name: fault-injection tests replace it


class Cache:
    def __init__(self, root: str | Path | None = None):
        self.root = Path(root) if root else default_root()
        self.keys = self.root / "keys"
        self.blobs = self.root / "blobs"
        self.locks = self.root / "locks"
        self.tmp = self.root / "tmp"
        for d in (self.keys, self.blobs, self.locks, self.tmp):
            d.mkdir(parents=True, exist_ok=True)

    def lock(self, key: str) -> FileLock:
        return FileLock(str(self.locks / f"{key}.lock"))

    # -- read
    def lookup(self, key: str, verify: bool = True) -> Manifest | None:
        """The manifest for key if present and intact; a corrupt entry is reported and treated as a miss."""
        path = self.keys / f"{key}.json"
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            return None
        try:
            m = Manifest(**json.loads(raw))
        except (json.JSONDecodeError, TypeError, UnicodeDecodeError):
            warnings.warn(f"cache entry {key[:12]} has a damaged manifest; recomputing", stacklevel=2)
            self._drop(path)
            return None
        if verify:
            for name, sha in m.files.items():
                blob = self.blobs / sha
                try:
                    if blob.stat().st_size != m.sizes.get(name, -1) or _sha256_file(blob) != sha:
                        raise ValueError("content does not match its digest")
                except (FileNotFoundError, ValueError) as exc:
                    warnings.warn(f"cache entry {key[:12]} ({m.op}): blob for '{name}' is missing or corrupt "
                                  f"({exc}); recomputing", stacklevel=2)
                    self._drop(path)
                    return None
        try:
            os.utime(path)  # LRU for gc
        except OSError:
            pass
        return m

    def _drop(self, path: Path) -> None:
        try:
            path.unlink()
        except FileNotFoundError:
            pass

    def load(self, m: Manifest) -> Artifact:
        cls = ARTIFACT_TYPES.get(m.kind)
        if cls is None:
            raise CacheError(f"cache entry {m.key[:12]} holds an unknown artifact kind '{m.kind}' (plugin missing?)")
        with tempfile.TemporaryDirectory(dir=self.tmp) as tmp:
            self.materialize(m, Path(tmp), link=True)
            return cls.load(Path(tmp))

    def materialize(self, m: Manifest, dest: Path, link: bool = False) -> list[Path]:
        """Copy an entry's files into dest. link=True hard-links instead (only for read-only use: an
        edit through a link would change the blob)."""
        out = []
        for name, sha in m.files.items():
            target = dest / name
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                if not link:
                    raise OSError
                os.link(self.blobs / sha, target)
            except OSError:
                shutil.copyfile(self.blobs / sha, target)
            out.append(target)
        return out

    # -- write
    def store(self, key: str, artifact: Artifact, op: str, material: dict, seconds: float,
              warnings: list[str] | None = None) -> Manifest:
        """Save an artifact's files as blobs, then its manifest (last: the manifest is the commit)."""
        if type(artifact).kind not in ARTIFACT_TYPES or ARTIFACT_TYPES[type(artifact).kind] is not type(artifact):
            raise CacheError(f"op '{op}' returned {type(artifact).__name__}, which is not a registered artifact type")
        with tempfile.TemporaryDirectory(dir=self.tmp) as tmp:
            tmpdir = Path(tmp)
            try:
                files = artifact.save(tmpdir)
            except OSError as exc:
                raise CacheError(f"op '{op}': could not save its {type(artifact).__name__} ({exc})") from exc
            if not files:
                raise CacheError(f"op '{op}': {type(artifact).__name__}.save wrote no files")
            shas, sizes = {}, {}
            for name in files:
                data = (tmpdir / name).read_bytes()
                sha = hashlib.sha256(data).hexdigest()
                shas[name], sizes[name] = sha, len(data)
                blob = self.blobs / sha
                if not _intact(blob, sha, len(data)):  # absent, or a damaged copy under the right name
                    try:
                        _fsync_write(blob, data)
                    except OSError as exc:
                        raise CacheError(f"op '{op}': cannot write to the cache at {self.root} ({exc})") from exc
            digest = digest_files(type(artifact), tmpdir, files)
        m = Manifest(key, type(artifact).kind, shas, sizes, digest, op, material, time.time(), seconds,
                     list(warnings or []))
        try:
            _fsync_write(self.keys / f"{key}.json", json.dumps(m.to_json(), indent=1, sort_keys=True).encode())
        except OSError as exc:
            raise CacheError(f"op '{op}': cannot write to the cache at {self.root} ({exc})") from exc
        return m

    # -- the last run of each graph, for `splatbridge explain`
    def save_graph_run(self, graph_name: str, nodes: dict) -> None:
        d = self.root / "graphs"
        d.mkdir(exist_ok=True)
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in graph_name)
        try:
            _fsync_write(d / f"{safe}.json", json.dumps(nodes, indent=1, sort_keys=True, default=str).encode())
        except OSError:
            pass  # explain is a convenience; never fail a run for it

    def last_graph_run(self, graph_name: str) -> dict:
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in graph_name)
        try:
            return json.loads((self.root / "graphs" / f"{safe}.json").read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return {}

    # -- manage
    def entries(self) -> list[Manifest]:
        out = []
        for p in self.keys.glob("*.json"):
            try:
                m = Manifest(**json.loads(p.read_bytes()))
                m.created = p.stat().st_mtime  # last use
                out.append(m)
            except (json.JSONDecodeError, TypeError, OSError, UnicodeDecodeError):
                continue
        return sorted(out, key=lambda m: m.created)

    def verify(self, quarantine: bool = True) -> dict:
        """Re-hash every blob and check every manifest against its blobs.

        A blob whose content does not match its name, and every entry whose manifest is unreadable or
        references a missing or corrupt blob, is moved under ``<root>/quarantine/`` (kept for
        inspection, never served again). Returns {blobs, entries, corrupt_blobs: [sha], broken_entries:
        [{key, op, reason}], quarantine: path}.
        """
        qdir = self.root / "quarantine"
        bad_blobs: list[str] = []
        for p in sorted(self.blobs.iterdir()):
            if not p.is_file() or p.name.endswith(".tmp") or p.name.startswith("."):
                continue
            if _sha256_file(p) != p.name:
                bad_blobs.append(p.name)
        n_blobs = sum(1 for p in self.blobs.iterdir() if p.is_file())
        broken: list[dict] = []
        n_entries = 0
        bad = set(bad_blobs)
        for p in sorted(self.keys.glob("*.json")):
            n_entries += 1
            key = p.stem
            try:
                m = Manifest(**json.loads(p.read_bytes()))
            except (json.JSONDecodeError, TypeError, UnicodeDecodeError) as exc:
                broken.append({"key": key, "op": "?", "reason": f"unreadable manifest ({type(exc).__name__})"})
                continue
            for name, sha in sorted(m.files.items()):
                blob = self.blobs / sha
                if sha in bad:
                    broken.append({"key": key, "op": m.op, "reason": f"blob for '{name}' is corrupt ({sha[:12]})"})
                    break
                if not blob.is_file():
                    broken.append({"key": key, "op": m.op, "reason": f"blob for '{name}' is missing ({sha[:12]})"})
                    break
                if blob.stat().st_size != m.sizes.get(name, -1):
                    broken.append({"key": key, "op": m.op, "reason": f"blob for '{name}' has the wrong size"})
                    break
        if quarantine and (bad_blobs or broken):
            (qdir / "blobs").mkdir(parents=True, exist_ok=True)
            (qdir / "keys").mkdir(parents=True, exist_ok=True)
            for sha in bad_blobs:
                _move(self.blobs / sha, qdir / "blobs" / sha)
            for e in broken:
                _move(self.keys / f"{e['key']}.json", qdir / "keys" / f"{e['key']}.json")
        return {"blobs": n_blobs, "entries": n_entries, "corrupt_blobs": bad_blobs, "broken_entries": broken,
                "quarantine": str(qdir)}

    def size(self) -> int:
        return sum(p.stat().st_size for p in self.blobs.iterdir() if p.is_file())

    def gc(self, max_size: int | None = None, older_than_s: float | None = None) -> dict:
        """Drop least-recently-used entries until blobs fit max_size; remove orphan blobs and stale temp files."""
        removed = 0
        now = time.time()
        entries = self.entries()
        if older_than_s is not None:
            for m in entries:
                if now - m.created > older_than_s:
                    self._drop(self.keys / f"{m.key}.json")
                    removed += 1
            entries = self.entries()
        live = {sha for m in entries for sha in m.files.values()}
        freed = 0
        for p in list(self.blobs.iterdir()):
            if p.name.endswith(".tmp") or (p.name not in live and now - p.stat().st_mtime > 60):
                freed += p.stat().st_size
                p.unlink(missing_ok=True)
        if max_size is not None:
            total = self.size()
            for m in entries:  # oldest use first
                if total <= max_size:
                    break
                self._drop(self.keys / f"{m.key}.json")
                removed += 1
                still = {sha for e in self.entries() for sha in e.files.values()}
                for sha in m.files.values():
                    b = self.blobs / sha
                    if sha not in still and b.exists():
                        total -= b.stat().st_size
                        freed += b.stat().st_size
                        b.unlink()
        for p in list(self.keys.glob(".*.tmp")) + list(self.tmp.iterdir()):
            if now - p.stat().st_mtime > 60:
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
        return {"removed_entries": removed, "freed_bytes": freed, "size": self.size()}


def _intact(blob: Path, sha: str, size: int) -> bool:
    try:
        return blob.stat().st_size == size and _sha256_file(blob) == sha
    except FileNotFoundError:
        return False


def _move(src: Path, dst: Path) -> None:
    try:
        os.replace(src, dst)
    except FileNotFoundError:
        pass


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
