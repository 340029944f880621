"""The `view` subcommand: ``main(argv)`` is the ``splatbridge.cli`` entry point (the CLI passes the arguments
after `view` unparsed, so `splatbridge --help` never imports this package)."""

from __future__ import annotations

import argparse
import sys
import time


def _parser() -> argparse.ArgumentParser:
    v = argparse.ArgumentParser(
        prog="splatbridge view",
        description="Serve an interactive 3D scene (viser) of a run dir or one file: Gaussians as splats with a "
                    "part filter, meshes coloured by their distance to the ground truth, primitives and B-rep faces "
                    "by type, cameras as frustums with their images. A run dir shows every node output as a "
                    "toggle (outputs/ first, the other nodes from the cache).")
    v.add_argument("path", help="run dir (with run.json), artifact folder, or a file: 3DGS or mesh .ply, .glb, "
                                ".step, transforms.json")
    v.add_argument("--host", default="127.0.0.1", help="interface to listen on (0.0.0.0 for other machines)")
    v.add_argument("--port", type=int, default=8080, help="port (the next free one if taken)")
    v.add_argument("--cache-dir", help="cache holding a run's intermediate nodes (default $SPLATBRIDGE_CACHE "
                                       "or ~/.cache/splatbridge)")
    v.add_argument("--all", action="store_true", help="draw every layer at startup, not only the first")
    v.add_argument("--exit-after", type=float, metavar="SECONDS", help=argparse.SUPPRESS)  # tests, benchmarks
    return v


def main(argv: list[str] | None = None) -> int:
    """Entry point of `splatbridge view` (the CLI hands over the arguments after `view`)."""
    args = _parser().parse_args(argv)
    t0 = time.perf_counter()
    from .sources import open_path
    from .server import READY_LINE, SceneServer

    scene = open_path(args.path, args.cache_dir)
    t_load = time.perf_counter() - t0
    if args.all:
        for layer in scene.layers:
            layer.visible = layer.visible or layer.build is not None
    srv = SceneServer(scene, host=args.host, port=args.port)
    srv.show_startup_layers()
    t_ready = time.perf_counter() - t0
    shown = [L.name for L in scene.layers if L.visible and L.build is not None]
    for L in scene.layers:
        for n in L.notes:
            print(f"  {L.name}: {n}", file=sys.stderr)
    url = f"http://{'localhost' if args.host in ('127.0.0.1', '0.0.0.0') else args.host}:{srv.port}"
    print(f"{READY_LINE} {url}  ({len(scene.layers)} layers, shown: {', '.join(shown) or 'none'}; "
          f"loaded in {t_load:.2f} s, ready in {t_ready:.2f} s; process CPU {time.process_time():.2f} s)", flush=True)
    try:
        if args.exit_after is not None:
            time.sleep(args.exit_after)
        else:
            while True:
                time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        srv.stop()
    return 0
