"""`splatbridge recommend`: the methods database on the command line (entry point group splatbridge.cli)."""

from __future__ import annotations

import argparse

from splatbridge import SplatbridgeError


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="splatbridge recommend",
                                description="recommend a conversion pipeline from the methods database")
    p.add_argument("--from", dest="source", choices=["cad", "mesh", "points", "images", "3dgs"])
    p.add_argument("--to", dest="target", choices=["3dgs", "mesh", "brep", "images"])
    p.add_argument("--goal", choices=["geometry", "appearance", "speed", "deformation", "printing"], default="geometry")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two methods side by side")
    args = p.parse_args(argv)
    from .advice import compare, recommend

    if args.compare:
        print(compare(*args.compare))
        return 0
    if not (args.source and args.target):
        raise SplatbridgeError("recommend needs --from and --to (or --compare A B)")
    print(recommend(args.source, args.target, args.goal))
    return 0
