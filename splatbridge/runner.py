"""Runner: executes a validated graph — cache lookups, parallel independent nodes, events, run record.

Each node's key is computed from its op, version, code identity (sources and dependency versions),
params and its inputs' digests, on the scheduling thread before the node is dispatched, so a hit needs
no upstream artifact at all (a fully cached run loads nothing). A node that fails stops the run cleanly:
nodes already finished stay cached, running ones finish, and the error names the node; with
``keep_going`` every node not downstream of a failure still runs. Nodes declaring ``resources`` or
``thread_safe=False`` are never dispatched beyond a resource's capacity.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from . import __version__, atomic, node_warnings
from .artifacts import Artifact
from .cache import (Cache, CodeIdentity, Manifest, _norm, code_identity, distribution_version, key_material,
                    key_of)
from .errors import CacheError, NodeError, SplatbridgeError
from .graph import BoundNode, Graph
from .node import _reset_progress_sink, _set_progress_sink
from .registry import BUILTIN_DIST, dist_version

EventHook = Callable[..., None]


@dataclass
class NodeRecord:
    op: str
    key: str
    hit: bool
    seconds: float
    peak_rss_mb: float
    inputs: dict[str, str]
    params: dict
    output_type: str
    digest: str
    status: str = "ok"  # ok | failed | skipped
    error: str | None = None
    warnings: list[str] = field(default_factory=list)  # shown while the node ran (hits: as recorded then)


@dataclass
class RunResult:
    graph: Graph
    records: dict[str, NodeRecord]
    manifests: dict[str, Manifest]
    run_dir: Path | None
    seconds: float
    artifacts: dict[str, Artifact] = field(default_factory=dict)  # outputs of this run, as handed downstream
    cache: Cache | None = None

    def artifact(self, name: str) -> Artifact:
        """The output of node `name` (loaded from the cache if this run did not compute it)."""
        if name not in self.artifacts:
            self.artifacts[name] = self.cache.load(self.manifests[name])
        return self.artifacts[name]

    @property
    def hits(self) -> list[str]:
        return [n for n, r in self.records.items() if r.hit]

    @property
    def misses(self) -> list[str]:
        return [n for n, r in self.records.items() if not r.hit and r.status == "ok"]

    @property
    def failed(self) -> dict[str, str]:
        """node -> error, for nodes that failed (not those skipped because of them)."""
        return {n: r.error or "" for n, r in self.records.items() if r.status == "failed"}

    @property
    def skipped(self) -> list[str]:
        return [n for n, r in self.records.items() if r.status == "skipped"]

    def record(self) -> dict:
        return {
            "graph": self.graph.name,
            "source": self.graph.source,
            "run_dir": str(self.run_dir) if self.run_dir else None,
            "seconds": round(self.seconds, 4),
            "splatbridge": __version__,
            "outputs": self.graph.outputs,
            "nodes": {n: r.__dict__ for n, r in self.records.items()},
        }


class _RssSampler:
    """Samples the process RSS every 20 ms; per-node peak = max seen while the node ran (process-wide)."""

    def __init__(self):
        import psutil

        self._proc = psutil.Process()
        self._stop = threading.Event()
        self._active: dict[str, float] = {}
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        while not self._stop.wait(0.02):
            self.sample()

    def sample(self):
        rss = self._proc.memory_info().rss / 2**20
        with self._lock:
            for k in self._active:
                self._active[k] = max(self._active[k], rss)

    def begin(self, name: str):
        with self._lock:
            self._active[name] = 0.0
        self.sample()

    def end(self, name: str) -> float:
        self.sample()
        with self._lock:
            return round(self._active.pop(name, 0.0), 1)

    def close(self):
        self._stop.set()


def code_hash(spec) -> tuple[str, dict[str, str]]:
    """Hash of the node's module and every project-local module it imports, with per-module detail."""
    ident = code_identity_of(spec)
    return ident.hash, ident.modules


def code_identity_of(spec) -> CodeIdentity:
    return code_identity(spec.module, ("splatbridge", spec.module.split(".")[0]))


def torch_threads() -> int:
    """torch's intra-op thread count during a run (``SPLATBRIDGE_TORCH_THREADS``, default 1).

    Every torch op in the shipped nodes is small glue around Warp kernels; more OpenMP threads only
    contend with Warp's (measured on 2 cores: a 60-step fit 31.8 s with torch's default, 3.2 s with one).
    torch float reductions can depend on it, so it enters the key of every node whose code imports torch.
    """
    try:
        return max(1, int(os.environ.get("SPLATBRIDGE_TORCH_THREADS", "1")))
    except ValueError:
        raise SplatbridgeError("SPLATBRIDGE_TORCH_THREADS must be a positive integer, got "
                               f"{os.environ.get('SPLATBRIDGE_TORCH_THREADS')!r}") from None


def _threads_in_key(ident: CodeIdentity) -> dict[str, int]:
    return {"torch": torch_threads()} if "torch" in ident.dependencies else {}


def node_material(b: BoundNode, input_digests: dict[str, str | None], ident: CodeIdentity | None = None,
                  stored_settings: dict[str, dict] | None = None) -> tuple[dict, dict[str, str]]:
    """(key material, per-module code hashes) for a bound node given its inputs' digests.

    stored_settings: ``__key_settings__`` values recorded in the op manifest, used for closure modules
    this process has not imported (``explain``); an imported module always answers itself."""
    spec = b.spec
    ident = ident or code_identity_of(spec)
    dist = spec.distribution or BUILTIN_DIST
    deps = ident.dependencies
    extra = [r for r in map(_norm, spec.requires) if r not in deps]  # declared, not found from imports
    if extra:
        deps = dict(sorted({**deps, **{r: distribution_version(r) for r in extra}}.items()))
    dist_v = __version__ if dist == BUILTIN_DIST else (
        distribution_version(dist) if not dist.startswith("dev:") else dist_version(dist))
    material = key_material(spec, b.params, input_digests, dist_v, ident.hash, deps)
    threads = _threads_in_key(ident)
    if threads:
        material["threads"] = threads
    settings = module_settings(ident, stored_settings)
    if settings:
        material["settings"] = settings
    return material, ident.modules


def module_settings(ident: CodeIdentity, stored: dict[str, dict] | None = None) -> dict[str, dict]:
    """{module: settings} from every module of the closure that defines ``__key_settings__()``: the
    process settings its results depend on (a kernel's thread count when its float sums follow it).
    A module not imported in this process answers from ``stored`` (the op manifest) if given."""
    out = {}
    for name in ident.modules:
        mod = sys.modules.get(name)
        if mod is None:
            if stored and name in stored:
                out[name] = stored[name]
            continue
        fn = vars(mod).get("__key_settings__")  # no module __getattr__ hooks
        if callable(fn):
            out[name] = fn()
    return out


def load_module(spec) -> None:
    """Import a manifest spec's module now (no-op for a spec that is already the imported one)."""
    if callable(getattr(type(spec), "real", None)):
        try:
            spec.real()
        except Exception as exc:
            raise NodeError(f"cannot import module '{spec.module}': {type(exc).__name__}: {exc}") from exc


def key_identity(spec) -> tuple[CodeIdentity, dict | None]:
    """(code identity, stored ``__key_settings__``) of an op: from the op manifest when every file it
    read is unchanged (nothing imported), else (stored None) computed after importing the module and
    its code closure, exactly as a node that computes needs. Runs and ``explain`` both key with this."""
    stored = spec.stored_identity() if callable(getattr(type(spec), "stored_identity", None)) else None
    if stored is not None:
        return stored
    load_module(spec)
    ident = code_identity_of(spec)
    import_closure(spec, ident)
    return ident, None


def import_closure(spec, ident: CodeIdentity) -> None:
    """Import the op's module and every module of its code closure now, on the calling (main) thread: a
    run imports only what its nodes need, and native libraries (Warp, pymeshlab, loaded by the groups'
    ``__init__``) are never first loaded in a worker thread. A module that fails to import is left to
    fail where the node imports it, with the node's error."""
    import importlib

    for name in ident.modules:
        if name not in sys.modules:
            try:
                importlib.import_module(name)  # cache-key: dynamic import; the runner, not node code
            except Exception:  # reported by the node that needs it
                pass


def _short(a: Artifact | None) -> str:
    if a is None:
        return "None"
    try:
        return a.summary()
    except Exception:
        return type(a).__name__


class _ProcessSettings:
    """Process-wide library state a run needs, set on the calling (main) thread before a node that needs it
    is dispatched, and restored after the run: torch's intra-op thread count. torch may be first imported
    mid-run (a cached run imports only the nodes that compute), so ``apply`` runs again after each import.
    Nodes never set process state."""

    def __init__(self):
        self.before: int | None = None

    def apply(self) -> None:
        torch = sys.modules.get("torch")
        if torch is not None and self.before is None:
            self.before = torch.get_num_threads()
            torch.set_num_threads(torch_threads())

    def restore(self) -> None:
        if self.before is not None:
            sys.modules["torch"].set_num_threads(self.before)
            self.before = None


class _Resources:
    """Counting semaphores over named resources, used by the scheduling thread only (no locking)."""

    def __init__(self, capacity: dict[str, int] | None):
        self.capacity = dict(capacity or {})
        self.used: dict[str, int] = {}

    def fits(self, need: dict[str, int]) -> bool:
        return all(self.used.get(k, 0) + v <= max(self.capacity.get(k, 1), v) for k, v in need.items())

    def take(self, need: dict[str, int]) -> None:
        for k, v in need.items():
            self.used[k] = self.used.get(k, 0) + v

    def give(self, need: dict[str, int]) -> None:
        for k, v in need.items():
            self.used[k] -= v


def run_graph(graph: Graph, *, cache: Cache | None = None, run_dir: str | Path | None = None, workers: int = 2,
              on_event: EventHook | None = None, force: bool | list[str] = False, keep_going: bool = False,
              resources: dict[str, int] | None = None) -> RunResult:
    """Run every node needed for graph.outputs; write outputs + run.json to run_dir if given.

    force: True re-runs every node, or a list of node names to re-run (their results are re-stored).
    keep_going: when a node fails, still run every node not downstream of it (``make -k``); the result
        then holds the failed and skipped records (``RunResult.failed``) instead of raising.
    resources: capacity per resource name (default 1 each); a node's ``resources`` / ``thread_safe=False``
        needs are reserved while it runs, so nodes that cannot share a library never overlap.

    Keys (source hashing included) are computed on this thread before a node is dispatched; worker
    threads only look up, compute and store.
    """
    cache = cache or Cache()
    node_warnings.install()  # process-wide hook: installed here, on the calling thread, never from a worker
    t0 = time.perf_counter()
    run = _Run(graph, cache, on_event or (lambda **kw: None), force, keep_going, max(1, workers), resources)
    run.emit(kind="run_start", graph=graph.name, nodes=list(graph.order))
    run.prepare()
    run.schedule()
    records = {n: run.records[n] for n in graph.order if n in run.records}
    result = RunResult(graph, records, run.manifests, Path(run_dir) if run_dir else None, time.perf_counter() - t0,
                       run.artifacts, cache)
    if run_dir is not None:
        write_run_dir(result, Path(run_dir))
    cache.save_graph_run(graph.name, run.materials)
    if run.failure is not None and not keep_going:
        raise run.failure
    run.emit(kind="run_end", graph=graph.name, seconds=result.seconds, hits=len(result.hits),
             misses=len(result.misses), failed=len(result.failed))
    return result


class _Run:
    """The state of one run_graph call: keys and dispatch on the calling thread, node execution on the
    pool's worker threads (``execute``), shared results under ``lock``."""

    def __init__(self, graph: Graph, cache: Cache, emit: EventHook, force: bool | list[str], keep_going: bool,
                 pool_size: int, resources: dict[str, int] | None):
        self.graph, self.cache, self.emit, self.keep_going, self.pool_size = graph, cache, emit, keep_going, pool_size
        self.forced = set(graph.order) if force is True else set(force or [])
        self.records: dict[str, NodeRecord] = {}
        self.manifests: dict[str, Manifest] = {}
        # inputs handed to a node are the stored artifacts (loaded once per run), not the producer's object:
        # a key names its inputs by digest, so the result must follow from the stored bytes alone (OCCT
        # shapes carry float bits a STEP file does not, which differ between processes). Artifact types
        # whose files give back exactly the object declare ``roundtrip_exact = True`` and are passed in memory.
        self.artifacts: dict[str, Artifact] = {}
        self.lock = threading.Lock()
        self.materials: dict[str, dict] = {}
        self.idents: dict[str, CodeIdentity] = {}
        self.stored_settings: dict[str, dict] = {}  # __key_settings__ from the manifest, for unimported modules
        self.imported: set[str] = set()  # nodes whose code closure this process has imported
        self.settings = _ProcessSettings()
        self.failure: BaseException | None = None
        self.blocked: dict[str, str] = {}  # node -> the failed node upstream of it
        self.res = _Resources(resources)
        self.pending = list(graph.order)

    # -- before anything runs (calling thread)
    def prepare(self) -> None:
        """Key every op before anything runs: from the op manifest's stored code identity when its files
        are unchanged (nothing imported, so a cached run costs no imports), else by importing the module
        and its code closure; every problem at once unless keep_going (then those nodes fail, the rest run)."""
        errors: dict[str, SplatbridgeError] = {}
        for name in self.graph.order:
            spec = self.graph.nodes[name].spec
            try:
                self.idents[name], stored = key_identity(spec)
                if stored is None:
                    self.imported.add(name)
                else:
                    self.stored_settings[name] = stored
            except SplatbridgeError as exc:
                errors[name] = NodeError(f"node '{name}' ({spec.op}): {exc}", node=name, op=spec.op)
        if errors and not self.keep_going:
            if len(errors) == 1:
                raise next(iter(errors.values()))
            raise NodeError(f"{len(errors)} nodes cannot be keyed:\n" + "\n".join(f"  - {e}" for e in errors.values()))
        for name, exc in errors.items():
            self.pending.remove(name)
            self.fail(name, exc)

    def ensure_imported(self, name: str) -> None:
        """Before a node computes: its module and code closure imported on the calling (main) thread, so
        native libraries are never first loaded in a worker. Only misses pay this."""
        if name in self.imported:
            return
        spec = self.graph.nodes[name].spec
        load_module(spec)
        import_closure(spec, self.idents[name])
        self.imported.add(name)
        self.settings.apply()  # torch may have just been imported: give it the run's thread count

    def failed_record(self, name: str, status: str, error: str | None, key: str = "") -> NodeRecord:
        b = self.graph.nodes[name]
        return NodeRecord(b.spec.op, key, False, 0.0, 0.0, dict(b.inputs), b.params, b.spec.output.__name__, "",
                          status, error)

    def fail(self, name: str, exc: BaseException, key: str = "") -> None:
        self.failure = self.failure or exc
        self.records[name] = self.failed_record(name, "failed", str(exc), key)
        self.emit(kind="node_failed", node=name, error=str(exc))

    def material_of(self, name: str) -> tuple[str, dict]:
        b = self.graph.nodes[name]
        digests = {inp: self.manifests[src].digest for inp, src in b.inputs.items()}
        for i in b.spec.inputs:
            digests.setdefault(i.name, None)
        material, modules = node_material(b, digests, self.idents[name], self.stored_settings.get(name))
        key = key_of(material)
        self.materials[name] = {"material": material, "modules": modules}
        return key, material

    # -- on a worker thread
    def execute(self, name: str, key: str, material: dict, sampler: _RssSampler):
        b = self.graph.nodes[name]
        start = time.perf_counter()
        sampler.begin(name)
        self.emit(kind="node_start", node=name, op=b.spec.op, key=key)
        rerun = name in self.forced or b.spec.always_run
        m = None if rerun else self.cache.lookup(key)
        hit = m is not None
        out = None
        if m is None:
            with self.cache.lock(key):
                m = None if rerun else self.cache.lookup(key)  # another worker may have made it meanwhile
                hit = m is not None
                if m is None:
                    out, caught = self.compute(name)
                    try:
                        m = self.cache.store(key, out, b.spec.op, material, time.perf_counter() - start,
                                             warnings=caught)
                    except CacheError as exc:
                        raise NodeError(f"node '{name}' ({b.spec.op}): {exc}", node=name, op=b.spec.op) from exc
        secs = time.perf_counter() - start
        rec = NodeRecord(b.spec.op, key, hit, round(secs, 4), sampler.end(name), dict(b.inputs), b.params,
                         b.spec.output.__name__, m.digest, warnings=list(m.warnings))
        self.emit(kind="node_end", node=name, op=b.spec.op, hit=hit, seconds=secs)
        return rec, m, out

    def compute(self, name: str) -> tuple[Artifact, list]:
        """Call the node on its stored inputs: (output, warnings it showed); errors name the node."""
        b = self.graph.nodes[name]
        inputs = {}
        with self.lock:
            for inp, src in b.inputs.items():
                if src not in self.artifacts:
                    self.artifacts[src] = self.cache.load(self.manifests[src])
                inputs[inp] = self.artifacts[src]
        token = _set_progress_sink(lambda **kw: self.emit(kind="node_progress", node=name, **kw))
        try:
            with node_warnings.capture() as caught:
                out = b.spec.call(inputs, b.params)
        except SplatbridgeError as exc:
            raise NodeError(f"node '{name}' ({b.spec.op}): {exc}", node=name, op=b.spec.op) from exc
        except Exception as exc:
            args = ", ".join(f"{k}={_short(v)}" for k, v in inputs.items())
            raise NodeError(
                f"node '{name}' ({b.spec.op}, {b.spec.module}.{b.spec.fn.__name__}({args})) failed: "
                f"{type(exc).__name__}: {exc}", node=name, op=b.spec.op) from exc
        finally:
            _reset_progress_sink(token)
        if not isinstance(out, b.spec.output):
            raise NodeError(f"node '{name}' ({b.spec.op}) returned {type(out).__name__}, "
                            f"expected {b.spec.output.__name__}", node=name, op=b.spec.op)
        return out, caught

    # -- scheduling (calling thread)
    def schedule(self) -> None:
        """Dispatch ready nodes within the pool size and resource capacities until nothing is left."""
        running: dict[Future, tuple[str, str, dict]] = {}
        sampler = _RssSampler()
        try:
            self.settings.apply()
            with ThreadPoolExecutor(max_workers=self.pool_size, thread_name_prefix="sb-node") as pool:
                while self.pending or running:
                    if self.failure is None or self.keep_going:
                        self.dispatch(pool, running, sampler)
                    if not running:
                        break
                    done, _ = wait(list(running), return_when=FIRST_COMPLETED)
                    for f in done:
                        self.collect(f, *running.pop(f))
        finally:
            sampler.close()
            self.settings.restore()
        for n in self.pending:
            self.records[n] = self.failed_record(n, "skipped", "not run: the run stopped at the first failure "
                                                               "(--keep-going runs every node not downstream of it)")

    def dispatch(self, pool: ThreadPoolExecutor, running: dict, sampler: _RssSampler) -> None:
        for n in list(self.pending):
            ups = self.graph.upstream(n)
            bad = next((u for u in ups if u in self.records and self.records[u].status != "ok"), None)
            if bad is not None:
                self.pending.remove(n)
                self.blocked[n] = self.blocked.get(bad, bad)
                self.records[n] = self.failed_record(n, "skipped", f"upstream node '{self.blocked[n]}' failed")
                continue
            if len(running) >= self.pool_size or not all(u in self.manifests for u in ups):
                continue
            need = self.graph.nodes[n].spec.needs()
            if not self.res.fits(need):
                continue
            try:
                key, material = self.material_of(n)
                if n in self.forced or self.graph.nodes[n].spec.always_run or self.cache.lookup(key) is None:
                    self.ensure_imported(n)
            except SplatbridgeError as exc:
                self.pending.remove(n)
                op = self.graph.nodes[n].spec.op
                self.fail(n, NodeError(f"node '{n}' ({op}): {exc}", node=n, op=op))
                continue
            self.pending.remove(n)
            self.res.take(need)
            running[pool.submit(self.execute, n, key, material, sampler)] = (n, key, need)

    def collect(self, f: Future, n: str, key: str, need: dict) -> None:
        self.res.give(need)
        exc = f.exception()
        if exc is not None:
            self.fail(n, exc, key)
            return
        rec, m, out = f.result()
        with self.lock:
            self.manifests[n] = m
            self.records[n] = rec
            if out is not None and getattr(type(out), "roundtrip_exact", False):
                self.artifacts[n] = out  # the stored files give back exactly this object


def _write_json_atomic(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_text(path, json.dumps(obj, indent=1, default=str) + "\n", fsync=False)


def write_run_dir(result: RunResult, run_dir: Path) -> None:
    """outputs/<node>/ in each artifact's own format (from the cache blobs) + run.json, each atomically."""
    out_root = run_dir / "outputs"
    out_root.mkdir(parents=True, exist_ok=True)
    for name in result.graph.outputs:
        m = result.manifests.get(name)
        if m is None:
            continue
        final = out_root / name
        with atomic.target_dir(final) as tmp:
            result.cache.materialize(m, tmp)
    _write_json_atomic(run_dir / "run.json", result.record())
