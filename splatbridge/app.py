"""Hydra entry point: compose conf/config.yaml + a graph, run it as a Hydra job, summarise multiruns.

The graph YAML is put in Hydra's ConfigStore as the config ``splatbridge_graph`` that conf/config.yaml
lists in its defaults, so overrides address graph keys directly (``params.n=5000``,
``nodes.samples.params.seed=3``) and ``-m`` sweeps them with any launcher (basic, joblib, submitit).
Pydantic models never enter Hydra: the composed config becomes plain data
(``OmegaConf.to_container(resolve=True)``) before the graph is validated.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path
from typing import Any

from . import atomic
from .errors import GraphError, SplatbridgeError

GRAPH_CONFIG_NAME = "splatbridge_graph"


def conf_dir() -> Path:
    import splatbridge.conf as c

    return Path(c.__file__).parent


def register_graph(data: dict) -> None:
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name=GRAPH_CONFIG_NAME, node=data)


def _job(cfg) -> dict:
    """One Hydra job: validate the composed graph and run it into Hydra's output dir."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from .cache import Cache
    from .graph import validate
    from . import registry as _registry
    from .manifest import registry as manifest_registry
    from .runner import run_graph

    settings = OmegaConf.to_container(cfg.splatbridge, resolve=True)
    data = OmegaConf.to_container(cfg, resolve=True)
    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    source = settings.get("source")
    quiet = settings.get("quiet") or hc.mode.name == "MULTIRUN"
    lines = {}
    if source and Path(source).exists():
        from .graph import _line_index

        lines = _line_index(Path(source).read_text())
    try:
        # the op manifest: the run imports only the ops its nodes use (and their code), on this thread;
        # a process that already discovered its plugins (tests, notebooks) keeps its registry
        reg = _registry._default if _registry._default is not None else manifest_registry()
        graph = validate(data, reg, source, lines)
        result = run_graph(graph, cache=Cache(settings.get("cache_dir")), run_dir=run_dir,
                           workers=int(settings.get("workers", 2)), on_event=None if quiet else _console_events(),
                           force=bool(settings.get("force")), keep_going=bool(settings.get("keep_going")))
    except SplatbridgeError as exc:
        if settings.get("debug"):
            import traceback

            traceback.print_exc()
        _print_error(exc)
        raise SystemExit(2) from None
    record = result.record()
    record["overrides"] = [o for o in hc.overrides.task if not o.lstrip("+").startswith("splatbridge.")]
    atomic.write_text(run_dir / "run.json", json.dumps(record, indent=1, default=str) + "\n", fsync=False)
    _after_run(result, run_dir)
    if settings.get("json"):
        sys.stdout.write(json.dumps(record, default=str) + "\n")
    elif not quiet:
        _print_summary(result, run_dir)
    if result.failed:  # --keep-going: every other node ran; the run still failed
        for name, err in result.failed.items():
            _print_error(SplatbridgeError(err))
        sys.stderr.write(f"{len(result.failed)} node(s) failed ({', '.join(result.failed)}); "
                         f"{len(result.skipped)} downstream node(s) skipped; run record: {run_dir / 'run.json'}\n")
        raise SystemExit(1)
    return record


HOOK_GROUP = "splatbridge.hooks"


def _after_run(result, run_dir: Path) -> None:
    """Post-run hooks (entry point group ``splatbridge.hooks``), each called as
    ``hook(result=..., run_dir=..., **future)`` after a run (the report's run section is one). A hook that
    fails to load or raises is reported on stderr, naming it; the other hooks still run."""
    from importlib.metadata import entry_points

    for ep in sorted(entry_points(group=HOOK_GROUP), key=lambda e: e.name):
        try:
            ep.load()(result=result, run_dir=run_dir)
        except Exception as exc:  # a broken hook must not hide the run's outputs, nor pass unnoticed
            dist = ep.dist.name if ep.dist else "?"
            sys.stderr.write(f"warning: post-run hook '{ep.name}' ({ep.value}, from {dist}) failed: "
                             f"{type(exc).__name__}: {exc}\n")


def _console_events():
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    progress = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[status]}"),
                        TimeElapsedColumn(), console=console, transient=False)
    tasks: dict[str, Any] = {}

    def on_event(kind: str, **ev):
        if kind == "run_start":
            progress.start()
        elif kind == "node_start":
            tasks[ev["node"]] = progress.add_task(f"{ev['node']} [dim]{ev['op']}[/]", total=None, status="")
        elif kind == "node_progress" and ev["node"] in tasks:
            progress.update(tasks[ev["node"]], completed=ev.get("done"), total=ev.get("total"),
                            status=ev.get("message", ""))
        elif kind == "node_end" and ev["node"] in tasks:
            status = "[green]cached[/]" if ev["hit"] else f"[cyan]{ev['seconds']:.2f}s[/]"
            progress.update(tasks[ev["node"]], completed=1, total=1, status=status)
        elif kind == "node_failed":
            if ev["node"] in tasks:
                progress.update(tasks[ev["node"]], status="[red]failed[/]")
        elif kind == "run_end":
            progress.stop()

    return on_event


def _print_error(exc: BaseException) -> None:
    sys.stderr.write(f"error: {exc}\n")


def _print_summary(result, run_dir: Path) -> None:
    from rich.console import Console

    console = Console(stderr=True)
    hits = len(result.hits)
    bad = len(result.failed) + len(result.skipped)
    console.print(f"[bold]{result.graph.name}[/]: {len(result.records)} nodes, {hits} cached, "
                  f"{len(result.records) - hits - bad} ran"
                  + (f", [red]{len(result.failed)} failed, {len(result.skipped)} skipped[/]" if bad else "")
                  + f", {result.seconds:.2f} s")
    for name in result.graph.outputs:
        d = run_dir / "outputs" / name
        if d.exists():
            files = sorted(p.name for p in d.iterdir() if p.is_file())
            console.print(f"  {name:<16} {d}  [dim]{', '.join(files[:4])}{' …' if len(files) > 4 else ''}[/]")
    console.print(f"run dir: {run_dir}")


# ----------------------------------------------------------------------------------------------
# multirun summary


def collect_sweep(sweep_dir: Path) -> list[dict]:
    """One row per job: its overrides and every number of every Metrics output."""
    rows = []
    for rj in sorted(Path(sweep_dir).glob("*/run.json"), key=lambda p: (len(p.parent.name), p.parent.name)):
        rec = json.loads(rj.read_text())
        row: dict[str, Any] = {"job": rj.parent.name, "overrides": " ".join(rec.get("overrides", []))}
        for name, node in rec["nodes"].items():
            mj = rj.parent / "outputs" / name / "metrics.json"
            if node.get("output_type") == "Metrics" and mj.exists():
                for k, v in json.loads(mj.read_text())["values"].items():
                    row[f"{name}.{k}"] = v
        row["seconds"] = rec.get("seconds")
        rows.append(row)
    return rows


def write_summary(sweep_dir: Path, rows: list[dict]) -> list[Path]:
    """summary.csv, summary.md and one plot per metric (matplotlib) in the sweep dir."""
    sweep_dir = Path(sweep_dir)
    cols = list(dict.fromkeys(k for r in rows for k in r))
    with open(sweep_dir / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)

    def fmt(v):
        return f"{v:.5g}" if isinstance(v, float) else ("" if v is None else str(v))

    md = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    md += ["| " + " | ".join(fmt(r.get(c)) for c in cols) + " |" for r in rows]
    (sweep_dir / "summary.md").write_text("\n".join(md) + "\n")
    written = [sweep_dir / "summary.csv", sweep_dir / "summary.md"]
    metrics = [c for c in cols if c not in ("job", "overrides") and all(isinstance(r.get(c), (int, float)) or r.get(c) is None for r in rows)]
    if rows and metrics:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        plots = sweep_dir / "plots"
        plots.mkdir(exist_ok=True)
        labels = [r["overrides"] or r["job"] for r in rows]
        for c in metrics:
            fig, ax = plt.subplots(figsize=(max(4, 0.9 * len(rows) + 2), 3.2))
            ax.bar(range(len(rows)), [r.get(c) if r.get(c) is not None else float("nan") for r in rows], color="#4477aa")
            ax.set_xticks(range(len(rows)), labels, rotation=30, ha="right", fontsize=7)
            ax.set_title(c, fontsize=9)
            p = plots / (c.replace("/", "_") + ".png")
            fig.savefig(p, dpi=90, bbox_inches="tight")
            plt.close(fig)
            written.append(p)
    return written


try:
    from hydra.experimental.callback import Callback
except ImportError:  # pragma: no cover
    Callback = object


class SweepSummary(Callback):
    """Hydra callback: after a multirun, write the summary table of every Metrics output across jobs."""

    def on_multirun_end(self, config, **kwargs) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        rows = collect_sweep(sweep_dir)
        if rows:
            write_summary(sweep_dir, rows)
            sys.stderr.write(f"summary of {len(rows)} jobs: {sweep_dir / 'summary.md'}\n")


# ----------------------------------------------------------------------------------------------


def launch(graph: str, overrides: list[str], *, multirun: bool = False, settings: dict | None = None) -> None:
    """Compose and run through Hydra (what `splatbridge run` calls)."""
    import hydra

    from .graph import find_graph, read_graph_file

    path = find_graph(graph)
    data, _ = read_graph_file(path)
    if "splatbridge" in data:
        raise GraphError(f"{path}: the top-level key 'splatbridge' is reserved for run settings")
    register_graph(data)
    sets = {"source": str(path)}
    sets.update(settings or {})
    extra = [f"++splatbridge.{k}={json.dumps(v) if isinstance(v, str) else v}" for k, v in sets.items() if v is not None]
    argv = [sys.argv[0]] + extra + list(overrides) + (["--multirun"] if multirun else [])
    main = hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")(_job)
    old = sys.argv
    sys.argv = argv
    try:
        main()
    finally:
        sys.argv = old
