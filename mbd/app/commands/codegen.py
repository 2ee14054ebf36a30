"""`mbd codegen`: the C controllers and plants into generated/, and the host library."""
from __future__ import annotations

from pathlib import Path


def add(sub):
    p = sub.add_parser("codegen", help="generate the C controllers and plants into generated/ and build the "
                                       "host library")
    p.add_argument("--out", default=None, help="output folder (default: generated/)")
    p.add_argument("--no-build", action="store_true", help="do not build the host shared library")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.codegen.generate import GENERATED, run_codegen
    run_codegen(Path(args.out) if args.out else GENERATED, build=not args.no_build)
    return 0
