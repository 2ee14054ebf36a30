"""`mbd hil`: the float controller's firmware on QEMU netduinoplus2 flies the truth plant over MAVLink 2."""
from __future__ import annotations

import sys
from pathlib import Path

from mbd.app.commands.common import SEED, add_controller, controllers
from mbd.core.paths import results_dir


def add(sub):
    p = sub.add_parser("hil", help="closed-loop HIL: the float controller's firmware on QEMU netduinoplus2 flies the "
                                   "truth plant over MAVLink 2 in lockstep",
                       description="Fly scenarios with the firmware in the loop; summary.json, NPZ and plots as "
                                   "`mbd sil`, the firmware's instructions per tick, the comparison with the SIL "
                                   "built with the target's libm, and what injected link faults did.")
    p.add_argument("--scenario", default=",".join(("hover_gusts", "crash_recovery")),
                   help="comma list of scenario names (default hover_gusts,crash_recovery)")
    add_controller(p)
    p.add_argument("--seed", type=SEED, default=None, help="override every scenario's seed (0 .. 2^32-1)")
    p.add_argument("--seconds", type=float, default=None, help="fly only the first SECONDS of each scenario")
    p.add_argument("--faults", default=None, metavar="KIND=RATE,...",
                   help="link faults per frame host -> firmware: drop, delay, corrupt (bit flip), truncate, "
                        "duplicate, garbage (bytes after a frame), all; rates in [0, 1]; delay_max=STEPS; "
                        "outage=T0:T1 (sensor messages dropped, the clock kept)")
    p.add_argument("--fault-seed", type=SEED, default=0, help="seed of the fault draws (default 0)")
    p.add_argument("--out", default=None, help="output folder (default: the project's results/hil)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--rerun", action="store_true", help="also write each scenario as OUT/rerun/<scenario>.rrd")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.app.hil.faults import LinkFaults
    from mbd.app.hil.run import run_hil
    from mbd.codegen.firmware.toolchain import ToolMissing
    faults = LinkFaults.parse(args.faults, args.fault_seed)
    names = tuple(s for s in args.scenario.split(",") if s)
    try:
        run_hil(names, controllers(args.controller), args.seed, Path(args.out) if args.out else results_dir("hil"),
                faults, args.seconds,
                not args.no_plots, echo=lambda *a: print(*a, flush=True),   # minutes per flight: show each
                rerun=args.rerun)
    except RuntimeError as exc:   # a tool missing (ToolMissing: exit 2, as make pil) or a check failed
        print(f"mbd hil: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ToolMissing) else 1
    return 0
