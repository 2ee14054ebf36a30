"""Command line: `mbd sil`, `mbd codegen`, `mbd fmu`, `mbd cosim`, `mbd cross`, `mbd pil`, `mbd hil`, `mbd tune`,
`mbd bench`, `mbd scenarios`, `mbd view`."""
from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from mbd.core.errors import ModelError, shown
from mbd.core.paramset import parse_assignments
from mbd.models.controllers import CONTROLLERS
from mbd.models.variants import VARIANT_DOCS, VARIANTS
from mbd.models.vehicle import PLANTS
from mbd.sim import backends


def _controllers(s):
    names = list(CONTROLLERS) if s == "both" else [c.strip() for c in s.split(",")]
    for n in names:
        if n not in CONTROLLERS:
            raise ModelError(f"--controller {n!r}: allowed {', '.join(CONTROLLERS)} or both")
    return tuple(sorted(names, key=lambda n: list(CONTROLLERS).index(n) * -1))  # pid first


def _int_in(lo: int, hi: int, why: str = ""):
    """An argparse type: an integer in lo .. hi (argparse turns the error into its usage error, exit 2)."""
    why = f" ({why})" if why else ""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer (allowed: {lo} .. {hi}{why})") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{v} is outside the allowed {lo} .. {hi}{why}")
        return v
    return parse


SEED = _int_in(0, 2**32 - 1)


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: allowed: a positive number")
    return v


def _incomplete(doc: dict, out) -> int:
    """Exit code 1 with one line when a requested flight did not complete (went non-finite)."""
    bad = doc["meta"].get("non_finite") or []
    if not bad:
        return 0
    print(f"error: {len(bad)} flight(s) went non-finite: {', '.join(bad)} (results, flagged finite=false, "
          f"in {out})", file=sys.stderr)
    return 1


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line on stderr, exit code 2, like every other bad input."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _terminate(signum, frame):
    # SIGTERM (what CI timeouts and `kill` send) unwinds like Ctrl-C, so that the temporary output is
    # removed at once (a SIGKILL's leftovers are removed by the next run)
    raise SystemExit(128 + signum)


def main(argv=None) -> int:
    from mbd.sim.scenario import PAPER_EXPERIMENTS, list_scenarios
    ap = _Parser(prog="mbd", description="Model-based design toolchain for multirotor control")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sil = sub.add_parser("sil", help="fly scenarios in the compiled SIL simulator",
                         description="Fly scenarios with one or both controllers; print our figures beside the "
                                     "paper's; write summary.json, table.md, time series (NPZ) and plots (PNG).")
    sil.add_argument("--scenario", default="paper",
                     help="'paper' (the paper's experiments: " + ", ".join(PAPER_EXPERIMENTS) +
                          "), a comma list of names (" + ", ".join(list_scenarios()) + ") or a .toml path")
    sil.add_argument("--controller", default="both", help="tde, pid or both (default both)")
    sil.add_argument("--plant", default="truth", choices=list(PLANTS),
                     help="truth: full rigid body (default); euler: the paper's design model")
    sil.add_argument("--variant", default="refined", choices=list(VARIANTS),
                     help="; ".join(f"{k}: {v}" for k, v in VARIANT_DOCS.items()))
    sil.add_argument("--seed", type=SEED, default=None, help="override every scenario's seed (0 .. 2^32-1)")
    sil.add_argument("--backend", default="casadi", choices=list(backends.names()),
                     help="casadi: rollout generated from the blocks (default); c: the generated C controller "
                          "and plant (generated/, run `make codegen` after changing a model); c-float: the "
                          "generated float controller with the double plant; fmi2/fmi3: controller and plant FMUs "
                          "co-simulated by our master")
    sil.add_argument("--out", default="results/sil", help="output folder (default results/sil)")
    sil.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="set one parameter by its qualified key: a controller's gain, limit or switch "
                          "(fpid_tde.m_bar=0.4, fntsm_tde.att_form=euler_vector), the truth plant's value "
                          "(truth.tau_motor=0.05) or the controllers' nominal model (nominal.m=0.8); "
                          "a switch changes the compiled model (compiled once, cached)")
    sil.add_argument("--nominal", default=None, metavar="FILE",
                     help="nominal-model parameter file (keys g, m, l, Jxx, Jyy, Jzz, F_max, tau_motor, c_tau; "
                          "default: the vehicle file's values)")
    sil.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    sil.add_argument("--ulog", action="store_true",
                     help="also write each flight as OUT/ulog/<scenario>_<controller>.ulg (PX4's ULog: "
                          "PX4 topics in NED/FRD, for pyulog, PlotJuggler, Flight Review)")
    sil.add_argument("--rerun", action="store_true",
                     help="also write each scenario's flights, every controller side by side, as one Rerun "
                          "recording OUT/rerun/<scenario>.rrd (3D scene, time series, layout; open with mbd view)")
    sil.add_argument("--log-rate", type=_positive, default=None, metavar="HZ",
                     help="rate of the NPZ log (400 Hz divided by a whole number; default: the scenario's "
                          "[log] rate_hz, else 400); the metrics always use the full rate")
    sil.add_argument("--log-signals", default=None, metavar="A,B,...",
                     help="comma list of the logged signals the NPZ keeps (default: the scenario's [log] "
                          "signals, else all); plots and ULog use every signal")
    sil.add_argument("--campaign", default=None, metavar="RESULTS",
                     help="re-fly one draw of the campaign in RESULTS (with --draw K --scenario S) with full logs "
                          "and plots, and compare it with the campaign's rows")
    sil.add_argument("--draw", type=int, default=None, metavar="K", help="the draw to re-fly (with --campaign)")

    camp = sub.add_parser("campaign", help="robustness campaign: Monte Carlo over model mismatch, wind, payload "
                                           "and faults, on Dask",
                          description="Fly every draw of a campaign file (models/campaigns/) with every controller "
                                      "in every scenario, on a Dask LocalCluster (one worker process per core) or "
                                      "an existing cluster; rows as Parquet (resumed when run again), "
                                      "summary.json, report.md and plots.")
    camp.add_argument("file", nargs="?", default="default",
                      help="campaign name (models/campaigns/: default) or a .toml path")
    camp.add_argument("--out", default=None, help="output folder (default results/campaign/<name>)")
    camp.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                      help="run on an existing Dask cluster (dask-jobqueue, Kubernetes, SSH ...) instead of a "
                           "LocalCluster")
    camp.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: one per core)")
    camp.add_argument("--draws", type=int, default=None, help="override the campaign's number of draws")
    camp.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    camp.add_argument("--bench", action="store_true",
                      help="measure flights per second with 1 and with 2 workers on the campaign (default: its "
                           "first 128 draws) instead of running it")
    camp.add_argument("--repeats", type=int, default=3, help="--bench: measurements per worker count (default 3)")

    tune = sub.add_parser("tune", help="tune both controllers with the same optimiser and budget")
    tune.add_argument("--controller", default="both")
    tune.add_argument("--evals", type=_int_in(2, 10**6, "the start and at least one candidate"),
                      default=None, help="evaluations per controller (default: the committed budget)")
    tune.add_argument("--seed", type=SEED, default=0)
    tune.add_argument("--dry-run", action="store_true", help="do not write the gains files")

    bench = sub.add_parser("bench", help="benchmark the simulator (medians over repeats)")
    bench.add_argument("--repeats", type=_int_in(1, 1000), default=5)
    bench.add_argument("--scenario", default="paper")
    bench.add_argument("--baseline", default=None, metavar="REV",
                       help="also time the same flights on git revision REV (checked out once into build/bench/), "
                            "one repeat here and one there in turn, and print the ratio")
    bench.add_argument("--sil-only", action="store_true", help="skip the co-simulation and per-step figures")

    cg = sub.add_parser("codegen", help="generate the C controllers and plants into generated/ and build the "
                                         "host library")
    cg.add_argument("--out", default=None, help="output folder (default: generated/)")
    cg.add_argument("--no-build", action="store_true", help="do not build the host shared library")

    fmu = sub.add_parser("fmu", help="build the FMI 2.0 and 3.0 Co-Simulation FMUs into build/fmu")
    fmu.add_argument("--out", default=None, help="output folder (default build/fmu)")
    cos = sub.add_parser("cosim", help="fly every experiment as controller FMU + plant FMU (our master), "
                                       "and one through fmpy.ssp")
    cos.add_argument("--fmi", type=int, default=2, choices=[2, 3], help="FMI version of the FMUs (default 2)")
    cos.add_argument("--out", default="results/cosim", help="output folder (default results/cosim)")
    cos.add_argument("--rerun", action="store_true", help="also write each scenario as OUT/rerun/<scenario>.rrd")

    sub.add_parser("cross", help="cross-compile the float controllers for a Cortex-M4F; size and stack report")
    sub.add_parser("pil", help="processor-in-the-loop on QEMU netduinoplus2 (STM32F405) against host and "
                               "double builds; instruction counts against the loop budgets")

    hil = sub.add_parser("hil", help="closed-loop HIL: the float controller's firmware on QEMU netduinoplus2 flies the "
                                     "truth plant over MAVLink 2 in lockstep",
                         description="Fly scenarios with the firmware in the loop; summary.json, NPZ and plots as "
                                     "`mbd sil`, the firmware's instructions per tick, the comparison with the SIL "
                                     "built with the target's libm, and what injected link faults did.")
    hil.add_argument("--scenario", default=",".join(("hover_gusts", "crash_recovery")),
                     help="comma list of scenario names (default hover_gusts,crash_recovery)")
    hil.add_argument("--controller", default="both", help="tde, pid or both (default both)")
    hil.add_argument("--seed", type=SEED, default=None, help="override every scenario's seed (0 .. 2^32-1)")
    hil.add_argument("--seconds", type=float, default=None, help="fly only the first SECONDS of each scenario")
    hil.add_argument("--faults", default=None, metavar="KIND=RATE,...",
                     help="link faults per frame host -> firmware: drop, delay, corrupt (bit flip), truncate, "
                          "duplicate, garbage (bytes after a frame), all; rates in [0, 1]; delay_max=STEPS; "
                          "outage=T0:T1 (sensor messages dropped, the clock kept)")
    hil.add_argument("--fault-seed", type=SEED, default=0, help="seed of the fault draws (default 0)")
    hil.add_argument("--out", default="results/hil", help="output folder (default results/hil)")
    hil.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    hil.add_argument("--rerun", action="store_true", help="also write each scenario as OUT/rerun/<scenario>.rrd")

    sub.add_parser("scenarios", help="list the scenario files")
    view = sub.add_parser("view", help="open flights' Rerun recordings (mbd sil --rerun) in Rerun's viewer",
                          description="Open a recording (.rrd), a results folder (all its flights) or a campaign "
                                      "draw's refly folder in Rerun's native viewer, or serve the web viewer.")
    view.add_argument("path", help="a .rrd file, a results folder (results/sil) or a refly folder")
    view.add_argument("--web", action="store_true", help="serve Rerun's web viewer on this machine instead of the "
                                                         "native viewer (open the printed address in a browser)")
    view.add_argument("--port", type=_int_in(1, 65535), default=9090, help="--web: the viewer's HTTP port (9090)")
    view.add_argument("--grpc-port", type=_int_in(1, 65535), default=9876,
                      help="--web: the port that serves the recordings to the viewer (9876)")
    args = ap.parse_args(argv)
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminate)
    try:
        if args.cmd == "sil" and (args.campaign or args.draw is not None):
            from mbd.app.campaign.refly import run_refly
            if not args.campaign or args.draw is None or args.scenario == "paper" or "," in args.scenario:
                raise ModelError("--campaign RESULTS --draw K --scenario S: all three, one scenario")
            out = None if args.out == sil.get_default("out") else Path(args.out)
            return run_refly(Path(args.campaign), args.draw, args.scenario,
                             None if args.controller == "both" else _controllers(args.controller), out,
                             not args.no_plots, rerun=args.rerun)
        elif args.cmd == "campaign":
            if args.workers is not None and args.workers < 1:
                raise ModelError(f"--workers {args.workers}: allowed 1 or more")
            if args.bench:
                from mbd.app.campaign.bench import run_campaign_bench
                run_campaign_bench(args.file, repeats=args.repeats, draws=args.draws)
            else:
                from mbd.app.campaign import run_campaign
                run_campaign(args.file, Path(args.out) if args.out else None, args.scheduler, args.workers,
                             args.draws, make_plots=not args.no_plots)
        elif args.cmd == "sil":
            from mbd.app.sil import run_sil
            names = PAPER_EXPERIMENTS if args.scenario == "paper" else tuple(args.scenario.split(","))
            doc = run_sil(names, _controllers(args.controller), args.plant, args.variant, args.seed,
                          Path(args.out), parse_assignments(args.set), not args.no_plots, backend=args.backend,
                          nominal_file=Path(args.nominal) if args.nominal else None, ulog=args.ulog, rerun=args.rerun,
                          log_rate_hz=args.log_rate,
                          log_signals=tuple(args.log_signals.split(",")) if args.log_signals is not None else None)
            return _incomplete(doc, args.out)
        elif args.cmd == "tune":
            from mbd.app.tune import run_tune
            run_tune(_controllers(args.controller), args.evals, args.seed, write=not args.dry_run)
        elif args.cmd == "bench":
            from mbd.app.bench import run_bench
            names = PAPER_EXPERIMENTS if args.scenario == "paper" else tuple(args.scenario.split(","))
            run_bench(names, args.repeats, baseline=args.baseline, extras=not args.sil_only)
        elif args.cmd == "codegen":
            from mbd.codegen.generate import GENERATED, run_codegen
            run_codegen(Path(args.out) if args.out else GENERATED, build=not args.no_build)
        elif args.cmd == "fmu":
            from mbd.codegen.fmu.build import OUT_DIR, build_fmus
            out = Path(args.out) if args.out else OUT_DIR
            print(f"building FMUs into {out}")
            build_fmus(out)
        elif args.cmd == "cosim":
            from mbd.app.cosim import run_cosim
            return _incomplete(run_cosim(Path(args.out), args.fmi, rerun=args.rerun)["sil"], args.out)
        elif args.cmd == "cross":
            from mbd.codegen import cross
            return cross.main()
        elif args.cmd == "pil":
            from mbd.app.pil import run as pil
            return pil.main()
        elif args.cmd == "hil":
            from mbd.app.hil.faults import LinkFaults
            from mbd.app.hil.run import run_hil
            faults = LinkFaults.parse(args.faults, args.fault_seed)
            names = tuple(s for s in args.scenario.split(",") if s)
            try:
                run_hil(names, _controllers(args.controller), args.seed, Path(args.out), faults, args.seconds,
                        not args.no_plots, echo=lambda *a: print(*a, flush=True),   # minutes per flight: show each
                        rerun=args.rerun)
            except RuntimeError as exc:   # a tool missing (ToolMissing: exit 2, as make pil) or a check failed
                from mbd.codegen.target.toolchain import ToolMissing
                print(f"mbd hil: {exc}", file=sys.stderr)
                return 2 if isinstance(exc, ToolMissing) else 1
        elif args.cmd == "view":
            from mbd.app.view import view
            return view(Path(args.path), args.web, args.port, args.grpc_port)
        elif args.cmd == "scenarios":
            from mbd.sim.scenario import load_scenario
            for n in list_scenarios():
                print(f"{n:18s} {load_scenario(n).title}")
    except ModelError as exc:
        print(f"error: {shown(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        # the file system refused (full, read-only, unwritable --out ...): one line, the old output is kept
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {shown(where)}{shown(exc.strerror or exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0
