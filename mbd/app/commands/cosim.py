"""`mbd cosim`: every experiment as controller FMU + plant FMU (our master), and one through fmpy.ssp."""
from __future__ import annotations

from pathlib import Path

from mbd.app.commands.common import add_controller, controllers, incomplete, scenario_names
from mbd.app.commands.sil import scenario_help
from mbd.core.paths import results_dir


def add(sub):
    p = sub.add_parser("cosim", help="fly every experiment as controller FMU + plant FMU (our master), "
                                     "and one through fmpy.ssp")
    p.add_argument("--fmi", type=int, default=2, choices=[2, 3], help="FMI version of the FMUs (default 2)")
    p.add_argument("--scenario", default=None, help=scenario_help())
    p.add_argument("--ssp-scenario", default=None, metavar="NAME",
                   help="the scenario also flown through fmpy.ssp (default: the first of --scenario)")
    add_controller(p)
    p.add_argument("--out", default=None, help="output folder (default: the project's results/cosim)")
    p.add_argument("--rerun", action="store_true", help="also write each scenario as OUT/rerun/<scenario>.rrd")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.app.cosim import run_cosim
    out = Path(args.out) if args.out else results_dir("cosim")
    scenarios = scenario_names(args.scenario)
    doc = run_cosim(out, args.fmi, args.ssp_scenario or scenarios[0], scenarios=scenarios,
                    controllers=controllers(args.controller), rerun=args.rerun)
    return incomplete(doc["sil"], out)
