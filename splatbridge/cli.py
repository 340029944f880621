"""The `splatbridge` command line: run / validate / explain graphs, list ops and graphs, manage the cache."""

from __future__ import annotations

import argparse
import json
import os
import sys
import traceback

# torch's OpenMP workers otherwise spin while they wait, taking the cores Warp's threads need (measured by
# the fit.sdf work on 2 cores: 0.58 s of CPU a step spinning, 0.045 s passive); set before torch loads
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from .errors import SplatbridgeError  # noqa: E402

EPILOG = """examples:
  splatbridge graphs                                   list shipped graphs
  splatbridge validate bridge                          check a graph without running it
  splatbridge run bridge params.views=12               run (overrides address graph keys)
  splatbridge run mesh_to_gaussians -m params.n=5000,20000 hydra/launcher=joblib
  splatbridge explain bridge                           why each node would re-run
  splatbridge nodes --verbose                          ops, plugins and plugin errors
  splatbridge describe sample.poisson_disk             inputs, params and output of one op
  splatbridge cache info | cache gc --max-size 5GB | cache verify
  splatbridge run bridge --keep-going                  a failed node stops only its downstream nodes
  splatbridge recommend --from mesh --to 3dgs --goal geometry
  splatbridge diagnose splats.ply --reference part.ply
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="splatbridge", description="Declarative graphs bridging CAD (B-rep), meshes "
                                "and 3D Gaussian Splatting, with a content-addressed cache and Hydra sweeps.",
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", help="show full tracebacks")
    p.add_argument("--version", action="store_true", help="print the version")
    sub = p.add_subparsers(dest="cmd", metavar="COMMAND")

    r = sub.add_parser("run", help="run a graph (a YAML path or a shipped graph name) through Hydra")
    r.add_argument("graph")
    r.add_argument("overrides", nargs="*", help="Hydra overrides: params.n=5000 nodes.x.params.seed=3 hydra.run.dir=out")
    r.add_argument("-m", "--multirun", action="store_true", help="sweep comma-separated override values")
    r.add_argument("--json", action="store_true", help="print the run record as JSON on stdout")
    r.add_argument("--force", action="store_true", help="re-run every node, ignoring cached results")
    r.add_argument("-k", "--keep-going", action="store_true",
                   help="when a node fails, still run every node not downstream of it (exit status 1)")
    r.add_argument("--cache-dir", help="cache root (default $SPLATBRIDGE_CACHE or ~/.cache/splatbridge)")
    r.add_argument("--workers", type=int, help="independent nodes run in parallel (default 2)")
    r.add_argument("--quiet", action="store_true", help="no progress bars")

    v = sub.add_parser("validate", help="check a graph (ops, inputs, types, params, cycles) without running it")
    v.add_argument("graph")
    v.add_argument("overrides", nargs="*")

    e = sub.add_parser("explain", help="say, per node, whether it would hit the cache and what changed")
    e.add_argument("graph")
    e.add_argument("overrides", nargs="*")
    e.add_argument("--cache-dir")

    n = sub.add_parser("nodes", help="table of ops: inputs, params, output, distribution")
    n.add_argument("--verbose", "-v", action="store_true", help="also list plugins, versions and import errors")
    n.add_argument("--refresh", action="store_true", help="rebuild the op manifest (import every plugin); "
                   "`make` runs this at install")
    d = sub.add_parser("describe", help="inputs, params (type, default, constraints) and output of one op")
    d.add_argument("op")
    sub.add_parser("graphs", help="list the graphs shipped with splatbridge")

    c = sub.add_parser("cache", help="inspect or clean the cache")
    csub = c.add_subparsers(dest="cache_cmd", metavar="ACTION")
    csub.add_parser("ls", help="list entries (oldest use first)")
    ci = csub.add_parser("info", help="root, size and entry count, or one entry's manifest")
    ci.add_argument("key", nargs="?")
    cg = csub.add_parser("gc", help="drop least-recently-used entries, orphan blobs and stale temp files")
    cg.add_argument("--max-size", help="e.g. 500MB, 5GB")
    cg.add_argument("--older-than-days", type=float)
    cv = csub.add_parser("verify", help="re-hash every blob; quarantine corrupt entries (exit 1 if any)")
    for sp in (ci, cg, cv, csub.choices["ls"]):
        sp.add_argument("--cache-dir")

    from importlib.metadata import entry_points

    for ep in entry_points(group="splatbridge.cli"):  # subcommands of installed methods; loaded only when run
        if ep.name not in sub.choices:  # their arguments pass through unparsed: prefix_chars no option uses
            sub.add_parser(ep.name, help=f"(from {ep.value.split(':')[0]}; see `splatbridge {ep.name} --help`)",
                           add_help=False, prefix_chars="\x00").add_argument("argv", nargs=argparse.REMAINDER)
            sub.choices[ep.name].set_defaults(_entry_point=ep)
    return p


def _parse_size(s: str) -> int:
    units = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
    t = s.strip().upper().rstrip("B").rstrip("I")
    try:
        if t and t[-1] in units:
            return int(float(t[:-1]) * units[t[-1]])
        return int(float(t))
    except ValueError:
        raise SplatbridgeError(f"--max-size: expected a size like 500MB or 5GB, got {s!r}") from None


def _overrides_to_dict(overrides: list[str]) -> dict:
    """params.n=5 nodes.a.params.k=x -> nested dict (for validate/explain, which do not go through Hydra)."""
    from omegaconf import OmegaConf

    try:
        cfg = OmegaConf.from_dotlist([o.lstrip("+") for o in overrides if not o.startswith("hydra")])
    except Exception as exc:
        raise SplatbridgeError(f"bad override ({exc})") from None
    return OmegaConf.to_container(cfg)


def _cmd_nodes(verbose: bool, refresh: bool = False) -> None:
    from rich.console import Console
    from rich.table import Table

    from .manifest import registry

    reg = registry(refresh)  # the op manifest: no method imported
    if not sys.stdout.isatty():  # plain, greppable lines for pipes and scripts
        for op in sorted(reg.ops):
            s = reg.ops[op]
            ins = ",".join(f"{i.name}:{i.type.__name__}{'?' if i.optional else ''}" for i in s.inputs)
            print(f"{op}\t{ins}\t{','.join(s.params_model.model_fields)}\t{s.output.__name__}\t{s.distribution}")
        if verbose:
            for p in reg.plugins:
                status = "disabled" if p.disabled else (f"error: {p.error}" if p.error else "ok")
                print(f"plugin\t{p.name}\t{p.target}\t{p.distribution}\t{p.version}\t{len(p.ops)} ops\t{status}")
        return
    t = Table(title="splatbridge ops", show_lines=False)
    for col in ("op", "inputs", "params", "output", "distribution"):
        t.add_column(col, overflow="fold")
    for op in sorted(reg.ops):
        s = reg.ops[op]
        ins = ", ".join(f"{i.name}: {i.type.__name__}{'?' if i.optional else ''}" for i in s.inputs)
        t.add_row(op, ins, ", ".join(s.params_model.model_fields), s.output.__name__, s.distribution or "")
    con = Console()
    con.print(t)
    if verbose:
        from .registry import GROUP

        pt = Table(title=f"plugins (entry point group {GROUP})")
        for col in ("entry point", "module", "distribution", "version", "ops", "status"):
            pt.add_column(col, overflow="fold")
        for p in reg.plugins:
            status = "disabled" if p.disabled else (f"[red]error: {p.error}[/]" if p.error else "[green]ok[/]")
            pt.add_row(p.name, p.target, p.distribution, p.version, str(len(p.ops)), status)
        con.print(pt)
    elif reg.errors:
        con.print(f"[yellow]{len(reg.errors)} plugin(s) failed to load; `splatbridge nodes --verbose` shows why[/]")


def _relative(location: str) -> str:
    from pathlib import Path

    try:
        return str(Path(location).relative_to(Path.cwd().resolve()))
    except ValueError:
        return location


def _source_location(fn) -> str:
    """'path/to/file.py:line' of an op's function, relative to the working directory when inside it."""
    import inspect
    from pathlib import Path

    fn = inspect.unwrap(fn)
    try:
        path = Path(inspect.getsourcefile(fn) or "?").resolve()
        line = inspect.getsourcelines(fn)[1]
    except (OSError, TypeError):
        return "unknown (no source file)"
    try:
        path = path.relative_to(Path.cwd().resolve())
    except ValueError:
        pass
    return f"{path}:{line}"


def _cmd_describe(op: str) -> None:
    from .manifest import registry

    s = registry().get(op)  # the op manifest: no method imported
    print(f"{s.op}  (version {s.version}, from {s.distribution}: {s.module}.{s._e['qualname']})")
    print(f"  source: {_relative(s.source) if s.source else _source_location(s.fn)}")
    if s.description:
        print(f"  {s.description}")
    print("inputs:")
    for i in s.inputs:
        print(f"  {i.name}: {i.type.__name__}{' (optional)' if i.optional else ''}")
    print("params:")
    for name, f in s.param_fields().items():
        default = "required" if f["required"] else f"default {f['default']!r}"
        extra = f"  [{'; '.join(f['constraints'])}]" if f["constraints"] else ""
        print(f"  {name}: {f['type']} = {default}{extra}")
        if f["description"]:
            print(f"      {f['description']}")
    print(f"output: {s.output.__name__}")


def _cmd_cache(args) -> int:
    from .cache import Cache

    cache = Cache(getattr(args, "cache_dir", None))
    if args.cache_cmd == "ls":
        for m in cache.entries():
            print(f"{m.key[:16]}  {m.op:<28} {m.kind:<16} {m.size / 1e6:9.2f} MB  {m.seconds:8.2f} s")
    elif args.cache_cmd == "info":
        if args.key:
            hits = [m for m in cache.entries() if m.key.startswith(args.key)]
            if not hits:
                raise SplatbridgeError(f"no cache entry starts with '{args.key}'")
            print(json.dumps(hits[0].to_json(), indent=1))
        else:
            ents = cache.entries()
            print(f"root: {cache.root}\nentries: {len(ents)}\nsize: {cache.size() / 1e6:.2f} MB")
    elif args.cache_cmd == "gc":
        res = cache.gc(_parse_size(args.max_size) if args.max_size else None,
                       args.older_than_days * 86400 if args.older_than_days else None)
        print(f"removed {res['removed_entries']} entries, freed {res['freed_bytes'] / 1e6:.2f} MB, "
              f"now {res['size'] / 1e6:.2f} MB")
    elif args.cache_cmd == "verify":
        res = cache.verify()
        for sha in res["corrupt_blobs"]:
            print(f"corrupt blob  {sha[:16]}  (content does not match its digest)")
        for e in res["broken_entries"]:
            print(f"broken entry  {e['key'][:16]}  {e['op']:<28} {e['reason']}")
        n_bad = len(res["corrupt_blobs"]) + len(res["broken_entries"])
        print(f"checked {res['blobs']} blobs and {res['entries']} entries: "
              + (f"{len(res['corrupt_blobs'])} corrupt blob(s), {len(res['broken_entries'])} broken entr(y/ies) "
                 f"moved to {res['quarantine']}" if n_bad else "all intact"))
        return 1 if n_bad else 0
    else:
        raise SplatbridgeError("cache needs an action: ls, info, gc or verify")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args, extra = parser.parse_known_args(argv)
    # overrides may come before or after options: `run g.yaml --json params.n=5`
    if extra:
        if getattr(args, "overrides", None) is None or any(e.startswith("-") for e in extra):
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
        args.overrides = list(args.overrides) + extra
    debug = args.debug or os.environ.get("SPLATBRIDGE_DEBUG") == "1"
    try:
        return _dispatch(args, debug)
    except SplatbridgeError as exc:
        if debug:
            traceback.print_exc()
        sys.stderr.write(f"error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130


def _dispatch(args, debug: bool) -> int:
    from . import __version__

    if args.version:
        print(__version__)
        return 0
    if args.cmd is None:
        _parser().print_help()
        return 0
    if getattr(args, "_entry_point", None) is not None:  # a subcommand from the splatbridge.cli group
        return int(args._entry_point.load()(args.argv) or 0)
    if args.cmd == "run":
        from .app import launch

        settings = {"json": args.json or None, "force": args.force or None, "keep_going": args.keep_going or None,
                    "cache_dir": args.cache_dir,
                    "workers": args.workers, "quiet": args.quiet or args.json or None, "debug": debug or None}
        try:
            launch(args.graph, args.overrides, multirun=args.multirun, settings=settings)
        except SystemExit as exc:
            return int(exc.code or 0) if not isinstance(exc.code, str) else 2
        return 0
    if args.cmd in ("validate", "explain"):
        from .graph import find_graph, load_graph

        path = find_graph(args.graph)
        from .manifest import registry

        graph = load_graph(path, _overrides_to_dict(args.overrides), registry=registry())  # no method imported
        if args.cmd == "validate":
            print(f"{path}: ok — graph '{graph.name}', {len(graph.nodes)} nodes, outputs: {', '.join(graph.outputs)}")
            return 0
        from .cache import Cache
        from .explain import explain

        for row in explain(graph, Cache(args.cache_dir)):
            print(f"{row['status']:<8} {row['node']:<18} {row['op']}")
            for r in row["reasons"]:
                print(f"           - {r}")
        return 0
    if args.cmd == "nodes":
        _cmd_nodes(args.verbose, args.refresh)
        return 0
    if args.cmd == "describe":
        _cmd_describe(args.op)
        return 0
    if args.cmd == "graphs":
        from .graph import read_graph_file, shipped_graphs

        for name, path in shipped_graphs().items():
            try:
                desc = read_graph_file(path)[0].get("description", "")
            except SplatbridgeError as exc:
                desc = f"(unreadable: {exc})"
            print(f"{name:<28} {desc}")
        return 0
    if args.cmd == "cache":
        return _cmd_cache(args)
    raise SplatbridgeError(f"unknown command {args.cmd}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
