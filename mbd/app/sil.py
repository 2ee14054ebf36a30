"""`make sil`: the project's experiments (the paper's, by default) flown by every registered law, the table
of every law against the project's baseline beside the paper's figures."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from mbd.app.writers import plots, report
from mbd.app.writers.jsonio import dumps
from mbd.app.writers.runinfo import run_info
from mbd.app.writers.npz import LogSpec, record
from mbd.app.writers.rerun import RecordingWriter
from mbd.app.writers.ulog import write_flight_ulog
from mbd.core.fsutil import check_out, discard, swap_in, temp_dir_beside
from mbd.core.paths import results_dir
from mbd.models.airframe import current as current_airframe
from mbd.models.controllers import CONTROLLERS, baseline, run_order
from mbd.sim.backend import BackendKind
from mbd.sim.flights import FlightRun, check_setups, simulator
from mbd.sim.rollout import CASADI
from mbd.sim.scenario import PAPER_EXPERIMENTS, experiments, load_scenarios  # noqa: F401 (re-exported)
from mbd.sim.values import controller_values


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


class _Run:
    """What every flight of one `mbd sil` run shares: the choices, the values, where it writes, its tallies."""

    def __init__(self, tmp: Path, values: dict, plant: str, backend: BackendKind, seed, variant: str,
                 specs: dict, ulog: bool, echo):
        self.tmp, self.values, self.plant, self.backend, self.seed = tmp, values, plant, backend, seed
        self.variant, self.specs, self.ulog, self.echo = variant, specs, ulog, echo
        self.non_finite: list[str] = []
        self.timing: dict = {}

    def fly(self, sc, ctrl: str, stem: str, spec: LogSpec, progress=None):
        """Fly one flight, streamed: (metrics, the kept copy for plots and ULog); the NPZ written as it
        flies, the ULog after it."""
        run = FlightRun(sc, ctrl, self.values[ctrl], self.plant, self.backend, self.seed)
        run.meta["variant"] = self.variant
        m, res = record(run, self.tmp / f"{stem}.npz", spec, spec.where(sc, False), progress)
        if not m["finite"]:
            self.non_finite.append(f"{sc.name}/{ctrl}")
        if self.ulog:
            write_flight_ulog(self.tmp / "ulog" / f"{stem}.ulg", res, sc, run.values)
        return m, res

    def scenario(self, sc, ctrl: str):
        """One scenario with one controller: (its summary, what the plots take)."""
        name = sc.name
        if not sc.sweep_values:
            m, res = self.fly(sc, ctrl, f"{name}_{ctrl}", self.specs[name], _progress(f"{name}/{ctrl}"))
            self.timing.setdefault(name, {})[ctrl] = res.run_s
            self.echo(f"  {name:16s} {ctrl:4s} {sc.duration_s:6.1f} s simulated in {res.run_s:6.3f} s "
                      f"({sc.duration_s / res.run_s:7.0f} x real time); RMSE x/y/z "
                      f"{m['rmse_x']:.3f}/{m['rmse_y']:.3f}/{m['rmse_z']:.3f} m")
            return m, res, res.meta
        runs, results = {}, {}
        for off in sc.sweep_values:
            runs[off], results[off] = self.fly(sc.with_fault_duration(off), ctrl, f"{name}_{ctrl}_off{off:g}",
                                               self.specs[name])
            self.timing.setdefault(name, {}).setdefault(ctrl, 0.0)
            self.timing[name][ctrl] += results[off].run_s
        summary = sweep_summary(runs)
        self.echo(f"  {name:16s} {ctrl:4s} {len(runs)} flights of {sc.duration_s:g} s; longest recovered "
                  f"shutdown {summary['longest_recovered_off_s']:g} s")
        return summary, results, results[sc.sweep_values[-1]].meta


def _log_specs(flights, controllers, plant, backend, values, log_rate_hz, log_signals) -> dict:
    """Each scenario's LogSpec, its rate and names checked against each loop's log before the first flight."""
    cli = log_rate_hz is not None or log_signals is not None
    specs = {sc.name: LogSpec.of(sc, log_rate_hz, log_signals) for sc in flights}
    for sc in flights:
        for ctrl in controllers:
            loop = simulator(plant, ctrl, backend, values[ctrl]).loop
            specs[sc.name].resolve(loop.log.names, 1.0 / (loop.log_every * loop.dt), specs[sc.name].where(sc, cli))
    return specs


def run_sil(scenarios=None, controllers=None, plant="truth", variant="refined",
            seed=None, out: Path | None = None, overrides=None, make_plots=True,
            echo=print, backend: BackendKind = CASADI, nominal_file: Path | None = None, into: Path | None = None,
            ulog: bool = False, log_rate_hz: float | None = None, log_signals: tuple[str, ...] | None = None,
            rerun: bool = False) -> dict:
    """Fly ``scenarios`` (default: the project's experiments) with ``controllers`` (default: every registered
    law; flown and reported baseline first) into ``out`` (default the project's ``results/sil``);
    ``overrides``: ``key=value`` text by qualified key;
    ``ulog``: also write each flight as ``ulog/<flight>.ulg`` (mbd.app.writers.ulog); ``log_rate_hz``,
    ``log_signals``: what the NPZ files keep, over each scenario's ``[log]`` (mbd.app.writers.npz); ``rerun``:
    also write each scenario's flights as one recording ``rerun/<scenario>.rrd`` (mbd.app.writers.rerun).
    Each flight streams: its log goes to disk chunk by chunk, memory stays bounded whatever its length.

    Every input is checked before the first flight; the output folder is swapped in whole (or, with
    ``into``, written into that folder, which the caller swaps). ``meta.complete`` is false when a
    flight went non-finite (listed in ``meta.non_finite``): the command then exits non-zero."""
    out = Path(out) if out is not None else results_dir("sil")
    if into is None:
        check_out(out, "sil")            # a folder that is not ours is refused before anything is compiled
    values = controller_values(run_order(controllers), variant, nominal_file, overrides)
    controllers = tuple(values)
    flights = load_scenarios(experiments() if scenarios is None else scenarios)
    check_setups(flights, values)
    specs = _log_specs(flights, controllers, plant, backend, values, log_rate_hz, log_signals)
    tmp = into if into is not None else temp_dir_beside(out, "sil")
    t_start = time.perf_counter()
    run = _Run(tmp, values, plant, backend, seed, variant, specs, ulog, echo)
    recordings = RecordingWriter() if rerun else None     # started now: it imports Rerun while we fly
    summary: dict = {}
    models: dict = {}
    drawn: dict = {}
    try:
        for sc in flights:
            summary[sc.name], models[sc.name], runs_for_plot = {}, {}, {}
            for ctrl in controllers:
                summary[sc.name][ctrl], runs_for_plot[ctrl], meta = run.scenario(sc, ctrl)
                models[sc.name][ctrl] = meta["model"] | {"switches": meta["switches"]}
            if recordings:                  # written by the worker while the plots are drawn
                recordings.submit(tmp / "rerun" / f"{sc.name}.rrd", sc, runs_for_plot, summary[sc.name])
            if make_plots:
                drawn.update(_plots(sc, runs_for_plot, tmp / "plots"))
        meta = {"plant": plant, "variant": variant, "seed": seed, "backend": backend.name,
                "controllers": list(controllers), "labels": {c: CONTROLLERS[c].label for c in controllers},
                "baseline": baseline(), "airframe": {"name": current_airframe().name, "motors": current_airframe().n},
                "overrides": dict(overrides or {}), "nominal_file": str(nominal_file) if nominal_file else None,
                "wall_s": time.perf_counter() - t_start, "rollout_s": run.timing,
                "complete": not run.non_finite, "non_finite": run.non_finite, "plots": drawn,
                "run_info": run_info()}
        doc, table, sweep = _write_tables(tmp, meta, summary, models)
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


def _plots(sc, runs: dict, folder: Path) -> dict[str, list[str]]:
    """The figures of one experiment: file name -> the laws it draws."""
    if sc.sweep_values:
        plots.sweep_figure(sc, runs, folder / f"{sc.name}.png")
        return {f"{sc.name}.png": list(runs)}
    files = plots.experiment_figures(sc, runs, folder, attitude=sc.name != "hover_gusts")
    return {p.name: [c for c in runs if p.stem == f"{sc.name}_{c}_law"] or list(runs) for p in files}


def _write_tables(tmp: Path, meta: dict, summary: dict, models: dict) -> tuple[dict, str, str]:
    """summary.json and table.md: (the summary document, the comparison table, the sweep table)."""
    laws, base = meta["controllers"], meta["baseline"]
    rows = report.table_rows(summary, laws, base)
    table = report.markdown_table(rows, laws, base)
    sweep = report.sweep_table(summary, laws)
    doc = {"meta": meta, "experiments": summary, "models": models, "table": rows}
    (tmp / "summary.json").write_text(dumps(doc))
    md = [f"# SIL results ({meta['plant']} plant, {meta['variant']} laws, {meta['backend']} backend)", "", table, ""]
    if sweep:
        md += ["## Motor-off sweep from 5 m (paper 4.2.2)", "", sweep, ""]
    (tmp / "table.md").write_text("\n".join(md))
    return doc, table, sweep
