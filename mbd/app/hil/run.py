"""`make hil` / `mbd hil`: the generated float controller's firmware on QEMU netduinoplus2 flies the truth plant
on the host over MAVLink 2, in lockstep (lockstep.py); summary, NPZ and plots as `make sil`, plus the
firmware's instructions per tick, the checks of checks.py and, with --faults, what was injected and how
the firmware answered.

Every input is checked before QEMU starts (scenario and controller names, fault rates, seconds); the output
folder is swapped in whole (mbd.core.fsutil), so an interrupted run leaves the previous one.
"""
from __future__ import annotations

import functools
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mbd import backends
from mbd.app.hil import checks
from mbd.app.hil.faults import LinkFaults
from mbd.app.hil.hostlib import reference_flight
from mbd.app.hil.lockstep import flight_exo, fly
from mbd.app.pil.compare import budgets
from mbd.app.writers import plots
from mbd.app.writers.jsonio import dumps
from mbd.app.writers.npz import LogSpec, record
from mbd.codegen.firmware.hil.build import FAILSAFE_AFTER_S, FAILSAFE_THRUST_N, build
from mbd.codegen.firmware.program import build_host, newlib_host
from mbd.codegen.firmware.replay import run_host
from mbd.codegen.firmware.toolchain import require
from mbd.codegen.generate import committed
from mbd.core.errors import ModelError, unknown_key
from mbd.core.fsutil import check_out, discard, swap_in, temp_dir_beside
from mbd.core.paths import build_dir as build_folder
from mbd.core.paths import results_dir
from mbd.models.controllers import CONTROLLERS, run_order
from mbd.sim.flights import FlightRun
from mbd.sim.scenario import Scenario, list_scenarios, load_scenario
from mbd.sim.values import controller_values

SCENARIOS = ("hover_gusts", "crash_recovery")


class HilRun(FlightRun):
    """A FlightRun whose log comes from the HIL flight (for the SIL's metrics, NPZ writer and plots)."""

    def __init__(self, sc, controller, values, seed, progs, workdir, faults, ticks):
        super().__init__(sc, controller, values, "truth", backends.get("c-float"), seed)
        self.progs, self.workdir, self.faults, self.ticks = progs, workdir, faults, ticks
        self.flight = None
        self.meta["backend"] = "hil (QEMU netduinoplus2, MAVLink 2 lockstep)"

    def chunks(self, progress=None):
        self.flight = fly(self.progs, self, self.workdir, self.faults, self.ticks, progress)
        self.run_s = self.flight.wall_s
        self.final_state = np.full(len(self.sim.loop.state), np.nan)
        self.meta["final_state_time_s"] = None
        loop = self.sim.loop
        yield np.arange(len(self.flight.log)) * loop.log_every * loop.dt, self.flight.log


def shortened(sc: Scenario, seconds: float | None) -> Scenario:
    if seconds is None or seconds >= sc.duration_s:
        return sc
    return replace(sc, duration_s=float(seconds))


def check_args(scenarios, controllers, seconds) -> list[Scenario]:
    """Refuse bad names and durations with one line before anything runs."""
    if not scenarios:     # e.g. --scenario ,,,
        raise ModelError("--scenario names no scenario; allowed: a comma list of "
                         + ", ".join(n for n in list_scenarios() if not load_scenario(n).sweep_values))
    for c in controllers:
        if c not in CONTROLLERS:
            raise unknown_key("--controller", c, CONTROLLERS)
    flights = []
    for s in scenarios:
        if s not in list_scenarios():
            raise unknown_key("--scenario", s, list_scenarios())
        sc = load_scenario(s)
        if sc.sweep_values:
            raise ModelError(f"--scenario {s}: a sweep scenario; allowed: one flight per scenario "
                             f"({', '.join(n for n in list_scenarios() if not load_scenario(n).sweep_values)})")
        flights.append(sc)
    if seconds is not None and not 0.01 <= seconds <= 3600:
        raise ModelError(f"--seconds {seconds:g}; allowed: 0.01 .. 3600")
    return flights


@functools.cache
def _newlib_host(out: Path) -> dict:
    """newlib's libm for the host, compiled once per folder and process (about 190 compiler runs)."""
    return newlib_host(out)


def _replay(tree, prefix, out: Path, flight, n_in: int, n_out: int):
    nl = _newlib_host(out)
    exe = build_host(tree, prefix, "newlib", out / "replay", nl)
    return run_host(exe, checks.replay_inputs(flight, n_in), out / "replay" / prefix, n_out)


def fly_one(tree, progs, sc, ctrl_name, values, seed, faults, tmp: Path, work: Path) -> tuple:
    c = progs.wire.ctrl
    ticks = int(round(sc.duration_s / c.tick_s))
    run = HilRun(sc, ctrl_name, values, seed, progs, work / f"{sc.name}_{ctrl_name}", faults, ticks)
    _check_params(run, c)
    metrics, res = record(run, tmp / f"{sc.name}_{ctrl_name}.npz", LogSpec(), "log")
    f = run.flight
    loop = run.sim.loop
    lp = tree.desc.loop("truth", c.prefix)
    ref = reference_flight(progs.reference, lp.name, run.x0, flight_exo(run, ticks), run.params,
                           f.log.shape[1], loop.log_every)
    rp = _replay(tree, c.prefix, work, f, len(c.inputs), len(c.outputs))
    f_max = c.param_default(*c.motor_limit_param)
    inj = f.faults["injected"]
    fw = {k: f.report[k] for k in ("frames_ok", "crc_errors", "late", "duplicates", "ticks", "refused", "missed",
                                   "failsafe_ticks")}
    doc = {"scenario": sc.name, "controller": ctrl_name, "seconds": sc.duration_s, "ticks": ticks,
           "metrics": metrics, "lockstep_steps": f.steps,
           "speed": {"wall_s": f.wall_s, "real_time_factor": sc.duration_s / f.wall_s,
                     "bytes_to_firmware": f.bytes_out, "bytes_from_firmware": f.bytes_in,
                     "ms_per_step": 1e3 * f.wall_s / max(f.steps, 1)},
           "instructions": checks.instruction_stats(f, c),
           "firmware": {"exit": f.qemu_exit, "nop100": f.report["nop100"], "stack_bytes": f.report["stack_bytes"],
                        "counter_overhead": f.report["counter_overhead"], "counts": fw},
           "host_copy_of_link": f.shadow,
           "link_counts_agree": all(f.shadow[k] == fw[k] for k in f.shadow),
           "vs_reference": checks.vs_reference(f.log, ref, run.names),
           "vs_replay": checks.vs_replay(f, rp, [[o.name for o in c.outputs].index(m) for m in progs.wire.motors]),
           "inputs": checks.inputs_intact(f), "safety": checks.safety(f, f_max),
           "faults": {"config": f.faults and {k: v for k, v in f.faults.items() if k != "injected"},
                      "injected": inj}}
    return doc, res


def _check_params(run: HilRun, c) -> None:
    """The firmware runs the generated default parameters: the flight's controller values must be them."""
    names = run.sim.loop.params.names
    for st in c.steps:
        for q in st.params:
            i = names.index(f"{st.block}.{q.name}")
            if np.float32(run.params[i]) != np.float32(q.default):
                raise ModelError(f"{st.block}.{q.name} = {run.params[i]:g}: the firmware flies the generated "
                                 f"defaults ({q.default:g}); allowed: no --set of controller values")


def line(d: dict) -> str:
    w = d["instructions"]["worst_tick"]
    s = d["speed"]
    worst = "no tick answered (every clock lost)" if w is None else \
        f"worst tick {w['instructions']} instructions incl. MAVLink ({100 * w['share_of_400Hz_budget']:.2f} % of the 400 Hz budget)"
    return (f"  {d['scenario']:16s} {d['controller']:4s} {d['seconds']:5.1f} s in {s['wall_s']:6.1f} s "
            f"({s['real_time_factor']:.2f} x real time); {worst}; vs SIL (newlib): "
            f"{'bit-identical' if d['vs_reference']['bit_identical'] else 'DIFFERS'}")


def failures(d: dict) -> list[str]:
    tag = f"{d['scenario']}/{d['controller']}"
    bad = []
    if d["firmware"]["exit"] != 0:
        bad.append(f"{tag}: QEMU exit {d['firmware']['exit']}")
    if d["firmware"]["nop100"] != 100:
        bad.append(f"{tag}: the counter counted {d['firmware']['nop100']} for 100 NOPs")
    if not d["link_counts_agree"]:
        bad.append(f"{tag}: the firmware's link counts {d['firmware']['counts']} are not the host copy's "
                   f"{d['host_copy_of_link']} (bytes lost in QEMU?)")
    for k in ("commands_identical", "status_identical"):
        if not d["vs_replay"][k]:
            bad.append(f"{tag}: answers differ from the host replay ({k})")
    if not d["inputs"]["intact"]:
        bad.append(f"{tag}: the firmware used {d['inputs']['values_not_sent']} values that were not sent")
    if not (d["safety"]["commands_finite"] and d["safety"]["commands_in_range"]):
        bad.append(f"{tag}: commands not finite or outside [0, F_max]")
    if not any(d["faults"]["injected"][k] for k in d["faults"]["injected"] if k != "frames") \
            and not d["vs_reference"]["bit_identical"]:
        bad.append(f"{tag}: differs from the SIL with the target's libm {d['vs_reference']['first_difference']}")
    return bad


def run_hil(scenarios=SCENARIOS, controllers=None, seed: int | None = None, out: Path | None = None,
            faults: LinkFaults = LinkFaults(), seconds: float | None = None, make_plots: bool = True,
            build_dir: Path | None = None, echo=print, rerun: bool = False) -> dict:
    """Fly ``scenarios`` with the firmware of every registered law (or ``controllers``, baseline first) into
    ``out`` (default the project's ``results/hil``), building into ``build_dir`` (its ``build/hil``);
    ``rerun``: also each scenario's Rerun recording."""
    controllers = run_order(controllers)
    flights = [shortened(sc, seconds) for sc in check_args(scenarios, controllers, seconds)]
    out = Path(out) if out is not None else results_dir("hil")
    build_dir = build_dir if build_dir is not None else build_folder("hil")
    check_out(out, "hil")
    require()
    values = controller_values(controllers)
    tree = committed()
    build_dir = Path(build_dir).resolve()
    t0 = time.perf_counter()
    progs = {c: build(tree, tree.desc.controller(c, "refined", "f32").prefix, build_dir) for c in controllers}
    echo(f"hil: firmware and host programs built in {time.perf_counter() - t0:.1f} s ({build_dir})")
    tmp = temp_dir_beside(out, "hil")
    try:
        flights_doc: dict = {}
        for sc in flights:
            runs = {}
            flights_doc[sc.name] = {}
            for c in controllers:
                d, res = fly_one(tree, progs[c], sc, c, values[c], seed, faults, tmp, build_dir / "flights")
                flights_doc[sc.name][c] = d
                runs[c] = res
                echo(line(d))
            if make_plots:
                plots.experiment_figures(sc, runs, tmp / "plots", attitude=sc.name != "hover_gusts")
            if rerun:
                from mbd.app.writers.rerun import write_scenario
                write_scenario(tmp / "rerun" / f"{sc.name}.rrd", sc, runs,
                               {c: d["metrics"] for c, d in flights_doc[sc.name].items()})
        bad = [b for sc in flights_doc.values() for d in sc.values() for b in failures(d)]
        first = progs[controllers[0]]
        doc = {"meta": {"seed": seed, "controllers": list(controllers), "scenarios": [s.name for s in flights],
                        "seconds": seconds, "faults": faults.to_dict(), "failsafe_after_s": FAILSAFE_AFTER_S,
                        "failsafe_thrust_N": FAILSAFE_THRUST_N, "wall_s": time.perf_counter() - t0,
                        "transport": "QEMU -chardev socket (loopback TCP) on USART1, MAVLink 2",
                        "budget_cycles": budgets(first.wire.ctrl.schedule), "complete": not bad, "failures": bad},
               "flights": flights_doc}
        (tmp / "summary.json").write_text(dumps(doc))
        for c, p in progs.items():
            (tmp / f"{p.wire.dialect}.xml").write_bytes((p.root / "xml" / f"{p.wire.dialect}.xml").read_bytes())
        swap_in(tmp, out)
    except BaseException:
        discard(tmp)
        raise
    answered = [d for sc in flights_doc.values() for d in sc.values() if d["instructions"]["worst_tick"]]
    if answered:
        worst = max(answered, key=lambda d: d["instructions"]["worst_tick"]["instructions"])
        w = worst["instructions"]["worst_tick"]
        echo(f"\nworst tick incl. MAVLink decode and encode: {w['instructions']} instructions "
             f"({worst['scenario']}/{worst['controller']}, tick {w['tick']}: rx {w['rx']}, controller {w['controller']}, "
             f"tx {w['tx']}) = {100 * w['share_of_400Hz_budget']:.2f} % of the 400 Hz budget "
             f"({doc['meta']['budget_cycles']['attitude']} cycles at 168 MHz)")
    else:
        echo("\nno tick answered: the faults took every clock message")
    echo(f"wrote {out}/summary.json, *.npz, plots/*.png, the dialects (*.xml)" + (", rerun/*.rrd" if rerun else ""))
    if bad:
        raise RuntimeError("HIL checks failed:\n  " + "\n  ".join(bad))
    return doc

