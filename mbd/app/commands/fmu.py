"""`mbd fmu`: FMI 2.0 and 3.0 Co-Simulation FMUs of the registered laws and the plant."""
from __future__ import annotations

from pathlib import Path

from mbd.app.commands.common import add_controller, controllers


def add(sub):
    p = sub.add_parser("fmu", help="build the FMI 2.0 and 3.0 Co-Simulation FMUs into build/fmu")
    p.add_argument("--out", default=None, help="output folder (default: the project's build/fmu)")
    add_controller(p, "build as FMUs")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.codegen.fmu.build import build_fmus, fmu_models, out_dir
    out = Path(args.out) if args.out else out_dir()
    print(f"building FMUs into {out}")
    build_fmus(out, prefixes=fmu_models(controllers(args.controller)))
    return 0
