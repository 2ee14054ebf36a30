"""`mbd fmu`: FMI 2.0 and 3.0 Co-Simulation FMUs of the controllers and the plant."""
from __future__ import annotations

from pathlib import Path


def add(sub):
    p = sub.add_parser("fmu", help="build the FMI 2.0 and 3.0 Co-Simulation FMUs into build/fmu")
    p.add_argument("--out", default=None, help="output folder (default build/fmu)")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.codegen.fmu.build import OUT_DIR, build_fmus
    out = Path(args.out) if args.out else OUT_DIR
    print(f"building FMUs into {out}")
    build_fmus(out)
    return 0
