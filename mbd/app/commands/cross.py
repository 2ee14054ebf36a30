"""`mbd cross`: the float controllers cross-compiled for a Cortex-M4F; size and stack report."""
from __future__ import annotations

from mbd.app.commands.common import add_controller, chosen, with_tools


def add(sub):
    p = sub.add_parser("cross", help="cross-compile the float controllers for a Cortex-M4F; size and stack report")
    add_controller(p, "cross-compile")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.codegen.firmware.cross import run_cross
    return with_tools("make cross", run_cross, controllers=chosen(args.controller))
