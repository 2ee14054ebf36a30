"""`mbd sil`: fly scenarios in the compiled SIL simulator (and, with --campaign, re-fly one draw of a campaign)."""
from __future__ import annotations

from pathlib import Path

from mbd import backends
from mbd.app.commands.common import SEED, add_controller, controllers, incomplete, positive, scenario_names
from mbd.core.errors import ModelError
from mbd.core.paramset import parse_assignments
from mbd.core.paths import results_dir
from mbd.models.variants import VARIANT_DOCS, VARIANTS
from mbd.models.vehicle import PLANTS


def scenario_help() -> str:
    from mbd.sim.scenario import PAPER_EXPERIMENTS, list_scenarios
    try:
        known = ", ".join(list_scenarios())
    except ModelError as exc:
        known = str(exc)
    return ("default: the project's experiments ([tool.mbd] experiments, else the paper's); 'paper' (the paper's "
            "experiments: " + ", ".join(PAPER_EXPERIMENTS) + "), a comma list of names (" + known +
            ") or a .toml path")


def add(sub):
    p = sub.add_parser("sil", help="fly scenarios in the compiled SIL simulator",
                       description="Fly scenarios with every registered law (or those of --controller); print "
                                   "every law against the project's baseline beside the paper's figures; write "
                                   "summary.json, table.md, time series (NPZ) and plots (PNG).")
    p.add_argument("--scenario", default=None, help=scenario_help())
    add_controller(p)
    p.add_argument("--plant", default="truth", choices=list(PLANTS),
                   help="truth: full rigid body (default); euler: the paper's design model")
    p.add_argument("--variant", default="refined", choices=list(VARIANTS),
                   help="; ".join(f"{k}: {v}" for k, v in VARIANT_DOCS.items()))
    p.add_argument("--seed", type=SEED, default=None, help="override every scenario's seed (0 .. 2^32-1)")
    p.add_argument("--backend", default="casadi", choices=list(backends.names()),
                   help="; ".join(f"{k.name}: {k.doc}" for k in backends.BACKENDS.values()))
    p.add_argument("--out", default=None, help="output folder (default: the project's results/sil)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="set one parameter by its qualified key: a controller's gain, limit or switch "
                        "(fpid_tde.m_bar=0.4, fntsm_tde.att_form=euler_vector), the truth plant's value "
                        "(truth.tau_motor=0.05), the controllers' nominal model (nominal.m=0.8) or the airframe "
                        "(airframe=hexa_x as --airframe; airframe.rotor_2_km=0.02: truth and nominal alike); "
                        "a switch changes the compiled model (compiled once, cached)")
    p.add_argument("--nominal", default=None, metavar="FILE",
                   help="nominal-model parameter file (keys g, m, l, Jxx, Jyy, Jzz, F_max, tau_motor, rotor_<i>_px/py/pz/km; "
                        "default: the vehicle file's values)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--ulog", action="store_true",
                   help="also write each flight as OUT/ulog/<scenario>_<controller>.ulg (PX4's ULog: "
                        "PX4 topics in NED/FRD, for pyulog, PlotJuggler, Flight Review)")
    p.add_argument("--rerun", action="store_true",
                   help="also write each scenario's flights, every controller side by side, as one Rerun "
                        "recording OUT/rerun/<scenario>.rrd (3D scene, time series, layout; open with mbd view)")
    p.add_argument("--log-rate", type=positive, default=None, metavar="HZ",
                   help="rate of the NPZ log (400 Hz divided by a whole number; default: the scenario's "
                        "[log] rate_hz, else 400); the metrics always use the full rate")
    p.add_argument("--log-signals", default=None, metavar="A,B,...",
                   help="comma list of the logged signals the NPZ keeps (default: the scenario's [log] "
                        "signals, else all); plots and ULog use every signal")
    p.add_argument("--campaign", default=None, metavar="RESULTS",
                   help="re-fly one draw of the campaign in RESULTS (with --draw K --scenario S) with full logs "
                        "and plots, and compare it with the campaign's rows")
    p.add_argument("--draw", type=int, default=None, metavar="K", help="the draw to re-fly (with --campaign)")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    if args.campaign or args.draw is not None:
        return refly(args)
    from mbd.app.sil import run_sil
    out = Path(args.out) if args.out else results_dir("sil")
    doc = run_sil(scenario_names(args.scenario), controllers(args.controller), args.plant, args.variant, args.seed,
                  out, parse_assignments(args.set), not args.no_plots, backend=backends.get(args.backend),
                  nominal_file=Path(args.nominal) if args.nominal else None, ulog=args.ulog,
                  rerun=args.rerun, log_rate_hz=args.log_rate,
                  log_signals=tuple(args.log_signals.split(",")) if args.log_signals is not None else None)
    return incomplete(doc, out)


def refly(args) -> int:
    """`mbd sil --campaign RESULTS --draw K --scenario S`: one draw of a campaign again, with full logs."""
    from mbd.app.campaign.refly import run_refly
    if not args.campaign or args.draw is None or args.scenario in (None, "paper") or "," in args.scenario:
        raise ModelError("--campaign RESULTS --draw K --scenario S: all three, one scenario")
    out = None if args.out is None else Path(args.out)
    return run_refly(Path(args.campaign), args.draw, args.scenario,
                     None if args.controller in ("all", "both") else controllers(args.controller), out,
                     not args.no_plots, rerun=args.rerun)
