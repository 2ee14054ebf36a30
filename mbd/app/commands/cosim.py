"""`mbd cosim`: every experiment as controller FMU + plant FMU (our master), and one through fmpy.ssp."""
from __future__ import annotations

from pathlib import Path

from mbd.app.commands.common import incomplete
from mbd.core.paths import results_dir

OUT = str(results_dir("cosim"))


def add(sub):
    p = sub.add_parser("cosim", help="fly every experiment as controller FMU + plant FMU (our master), "
                                     "and one through fmpy.ssp")
    p.add_argument("--fmi", type=int, default=2, choices=[2, 3], help="FMI version of the FMUs (default 2)")
    p.add_argument("--out", default=OUT, help=f"output folder (default {OUT})")
    p.add_argument("--rerun", action="store_true", help="also write each scenario as OUT/rerun/<scenario>.rrd")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.app.cosim import run_cosim
    return incomplete(run_cosim(Path(args.out), args.fmi, rerun=args.rerun)["sil"], args.out)
