"""`make sil`: the paper's experiments flown by both controllers, table beside the paper's."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from mbd.app import plots, report
from mbd.app.jsonio import dumps
from mbd.app.record import LogSpec, record
from mbd.app.ulog import write_flight_ulog
from mbd.app.writers.rerun import RecordingWriter
from mbd.core.fsutil import discard, swap_in, temp_dir_beside
from mbd.models.controllers import CONTROLLERS
from mbd.sim.flights import FlightRun, check_setups, controller_values, simulator
from mbd.sim.scenario import PAPER_EXPERIMENTS, load_scenarios


def _progress(label):
    if not sys.stderr.isatty():
        return None

    def cb(done, total):
        sys.stderr.write(f"\r  {label}: {done:6.1f} / {total:.1f} s simulated")
        if done >= total:
            sys.stderr.write("\r" + " " * 60 + "\r")
        sys.stderr.flush()
    return cb


def sweep_summary(runs: dict[float, dict]) -> dict:
    """Longest off time recovered with every shorter one recovered too."""
    longest = 0.0
    for off in sorted(runs):
        if not runs[off]["recovered"]:
            break
        longest = off
    out = {"runs": {f"{off:g}": m for off, m in sorted(runs.items())}, "longest_recovered_off_s": longest,
           "first_failed_off_s": next((off for off in sorted(runs) if not runs[off]["recovered"]), None)}
    if 0.5 in runs:
        out["overshoot@0.5"] = runs[0.5]["overshoot"]
    return out


def _record(sc, ctrl, values, plant, backend, seed, variant, npz, spec, progress):
    """Fly one flight, streamed: (metrics, the kept copy for plots and ULog, the flight's values); the NPZ
    written as it flies."""
    run = FlightRun(sc, ctrl, values, plant, backend, seed)
    run.meta["variant"] = variant
    m, res = record(run, npz, spec, spec.where(sc, False), progress)
    return m, res, run.values


def run_sil(scenarios=PAPER_EXPERIMENTS, controllers=("pid", "tde"), plant="truth", variant="refined",
            seed=None, out: Path = Path("results/sil"), overrides=None, make_plots=True,
            echo=print, backend: str = "casadi", nominal_file: Path | None = None, into: Path | None = None,
            ulog: bool = False, log_rate_hz: float | None = None, log_signals: tuple[str, ...] | None = None,
            rerun: bool = False) -> dict:
    """Fly ``scenarios`` with ``controllers``; ``overrides``: ``key=value`` text by qualified key;
    ``ulog``: also write each flight as ``ulog/<flight>.ulg`` (mbd.app.ulog); ``log_rate_hz``,
    ``log_signals``: what the NPZ files keep, over each scenario's ``[log]`` (mbd.app.record); ``rerun``: also
    write each scenario's flights as one recording ``rerun/<scenario>.rrd`` (mbd.app.writers.rerun).
    Each flight streams: its log goes to disk chunk by chunk, memory stays bounded whatever its length.

    Every input is checked before the first flight; the output folder is swapped in whole (or, with
    ``into``, written into that folder, which the caller swaps). ``meta.complete`` is false when a
    flight went non-finite (listed in ``meta.non_finite``): the command then exits non-zero."""
    out = Path(out)
    values = controller_values(controllers, variant, nominal_file, overrides)
    flights = load_scenarios(scenarios)
    check_setups(flights, values)
    cli = log_rate_hz is not None or log_signals is not None
    specs = {sc.name: LogSpec.of(sc, log_rate_hz, log_signals) for sc in flights}
    for sc in flights:              # rate and names against each loop's log, before the first flight
        for ctrl in controllers:
            loop = simulator(plant, ctrl, backend, values[ctrl]).loop
            specs[sc.name].resolve(loop.log.names, 1.0 / (loop.log_every * loop.dt), specs[sc.name].where(sc, cli))
    tmp = into if into is not None else temp_dir_beside(out, "sil")
    recordings = RecordingWriter() if rerun else None     # started now: it imports Rerun while we fly
    non_finite: list[str] = []
    t_start = time.perf_counter()
    summary: dict = {}
    models: dict = {}
    timing: dict = {}
    try:
        for sc in flights:
            name = sc.name
            summary[name], models[name] = {}, {}
            runs_for_plot: dict = {}
            for ctrl in controllers:
                if sc.sweep_values:
                    runs, results = {}, {}
                    for off in sc.sweep_values:
                        sc_off = sc.with_fault_duration(off)
                        runs[off], res, vals = _record(sc_off, ctrl, values[ctrl], plant, backend, seed, variant,
                                                       tmp / f"{name}_{ctrl}_off{off:g}.npz", specs[name], None)
                        if not runs[off]["finite"]:
                            non_finite.append(f"{sc_off.name}/{ctrl}")
                        results[off] = res
                        if ulog:
                            write_flight_ulog(tmp / "ulog" / f"{name}_{ctrl}_off{off:g}.ulg", res, sc_off, vals)
                        timing.setdefault(name, {}).setdefault(ctrl, 0.0)
                        timing[name][ctrl] += res.run_s
                    summary[name][ctrl] = sweep_summary(runs)
                    runs_for_plot[ctrl] = results
                    echo(f"  {name:16s} {ctrl:4s} {len(runs)} flights of {sc.duration_s:g} s; longest recovered "
                         f"shutdown {summary[name][ctrl]['longest_recovered_off_s']:g} s")
                else:
                    m, res, vals = _record(sc, ctrl, values[ctrl], plant, backend, seed, variant,
                                           tmp / f"{name}_{ctrl}.npz", specs[name], _progress(f"{name}/{ctrl}"))
                    if not m["finite"]:
                        non_finite.append(f"{name}/{ctrl}")
                    summary[name][ctrl] = m
                    runs_for_plot[ctrl] = res
                    timing.setdefault(name, {})[ctrl] = res.run_s
                    if ulog:
                        write_flight_ulog(tmp / "ulog" / f"{name}_{ctrl}.ulg", res, sc, vals)
                    echo(f"  {name:16s} {ctrl:4s} {sc.duration_s:6.1f} s simulated in {res.run_s:6.3f} s "
                         f"({sc.duration_s / res.run_s:7.0f} x real time); RMSE x/y/z "
                         f"{m['rmse_x']:.3f}/{m['rmse_y']:.3f}/{m['rmse_z']:.3f} m")
                models[name][ctrl] = res.meta["model"] | {"switches": res.meta["switches"]}
            if recordings:                  # written by the worker while the plots are drawn
                recordings.submit(tmp / "rerun" / f"{name}.rrd", sc, runs_for_plot, summary[name])
            if make_plots:
                if sc.sweep_values:
                    plots.sweep_figure(sc, runs_for_plot, tmp / "plots" / f"{name}.png")
                else:
                    plots.experiment_figures(sc, runs_for_plot, tmp / "plots", attitude=name != "hover_gusts")
        rows = report.table_rows(summary)
        table = report.markdown_table(rows)
        sweep = report.sweep_table(summary)
        meta = {"plant": plant, "variant": variant, "seed": seed, "backend": backend, "controllers": list(controllers),
                "labels": {c: CONTROLLERS[c].label for c in controllers}, "overrides": dict(overrides or {}),
                "nominal_file": str(nominal_file) if nominal_file else None,
                "wall_s": time.perf_counter() - t_start, "rollout_s": timing,
                "complete": not non_finite, "non_finite": non_finite}
        doc = {"meta": meta, "experiments": summary, "models": models, "table": rows}
        (tmp / "summary.json").write_text(dumps(doc))
        md = [f"# SIL results ({plant} plant, {variant} laws, {backend} backend)", "", table, ""]
        if sweep:
            md += ["## Motor-off sweep from 5 m (paper 4.2.2)", "", sweep, ""]
        (tmp / "table.md").write_text("\n".join(md))
        if recordings:
            recordings.close()
        if into is None:
            swap_in(tmp, out)
    except BaseException:
        if recordings:
            recordings.abort()
        if into is None:
            discard(tmp)
        raise
    echo("")
    echo(table)
    if sweep:
        echo("")
        echo(sweep)
    echo(f"\nwrote {out}/summary.json, table.md, *.npz, plots/*.png" + (", ulog/*.ulg" if ulog else "")
         + (", rerun/*.rrd (mbd view)" if rerun else ""))
    return doc
