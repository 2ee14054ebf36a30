"""`mbd pil`: processor-in-the-loop on QEMU netduinoplus2 against host and double builds."""
from __future__ import annotations

from mbd.app.commands.common import add_controller, controllers, with_tools


def add(sub):
    p = sub.add_parser("pil", help="processor-in-the-loop on QEMU netduinoplus2 (STM32F405) against host and "
                                   "double builds; instruction counts against the loop budgets")
    add_controller(p, "run on the target")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.app.pil.run import run_pil
    from mbd.models.controllers import CONTROLLERS
    chosen = controllers(args.controller)
    return with_tools("make pil", run_pil, controllers=tuple(c for c in CONTROLLERS if c in chosen))
