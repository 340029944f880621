"""`splatbridge diagnose FILE`: the known failure modes of a 3DGS PLY or a mesh file, measured (entry point
group splatbridge.cli)."""

from __future__ import annotations

import argparse


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="splatbridge diagnose",
                                description="measure the known failure modes of a 3DGS PLY or a mesh file")
    p.add_argument("file")
    p.add_argument("--reference", help="reference mesh (e.g. the CAD tessellation) for surface-distance checks")
    args = p.parse_args(argv)
    from .files import diagnose_file

    print(diagnose_file(args.file, args.reference))
    return 0
