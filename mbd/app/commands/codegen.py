"""`mbd codegen`: the C controllers and plants into the project's generated/, and the host library."""
from __future__ import annotations

from pathlib import Path

from mbd.app.commands.common import add_controller, chosen


def add(sub):
    p = sub.add_parser("codegen", help="generate the C controllers and plants into generated/ and build the "
                                       "host library")
    p.add_argument("--out", default=None, help="output folder (default: the project's generated/)")
    p.add_argument("--no-build", action="store_true", help="do not build the host shared library")
    add_controller(p, "generate (the other stages read generated/: leave out only with --out)")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.codegen.generate import run_codegen
    run_codegen(Path(args.out) if args.out else None, build=not args.no_build, controllers=chosen(args.controller))
    return 0
