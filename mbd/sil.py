"""`make sil`: the paper's experiments flown by both controllers, table beside the paper's."""
from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from mbd import plots, report
from mbd.fsutil import swap_in, temp_dir_beside
from mbd.metrics import flight_metrics
from mbd.models.controllers import CONTROLLERS
from mbd.runner import fly, simulator
from mbd.scenario import load_scenario
from mbd.simulate import load_gains, load_vehicle

PAPER_EXPERIMENTS = ("hover_gusts", "crash_recovery", "spiral", "motor_off_sweep")


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return None if not np.isfinite(v) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _save_npz(path: Path, res) -> None:
    np.savez_compressed(path, t=res.t, log=res.log, names=np.array(res.names), units=np.array(res.units))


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


def run_sil(scenarios=PAPER_EXPERIMENTS, controllers=("pid", "tde"), plant="truth", variant="refined",
            seed=None, out: Path = Path("results/sil"), overrides=None, make_plots=True,
            echo=print, backend: str = "casadi") -> dict:
    out = Path(out)
    vehicle = load_vehicle()
    gains = {c: load_gains(c) for c in controllers}
    tmp = temp_dir_beside(out)
    t_start = time.perf_counter()
    summary: dict = {}
    timing: dict = {}
    try:
        for name in scenarios:
            sc = load_scenario(name)
            summary[name] = {}
            runs_for_plot: dict = {}
            for ctrl in controllers:
                sim = simulator(plant, ctrl, backend)
                ov = {k: v for k, v in (overrides or {}).items() if k.split(".")[0] in
                      {b.name for b in sim.blocks} | {sim.plant.name}}
                if sc.sweep_values:
                    runs, results = {}, {}
                    for off in sc.sweep_values:
                        sc_off = sc.with_fault_duration(off)
                        res = fly(sim, sc_off, vehicle, gains[ctrl], variant, ov, seed)
                        runs[off] = flight_metrics(res, sc_off)
                        results[off] = res
                        _save_npz(tmp / f"{name}_{ctrl}_off{off:g}.npz", res)
                        timing.setdefault(name, {}).setdefault(ctrl, 0.0)
                        timing[name][ctrl] += res.run_s
                    summary[name][ctrl] = sweep_summary(runs)
                    runs_for_plot[ctrl] = results
                    echo(f"  {name:16s} {ctrl:4s} {len(runs)} flights of {sc.duration_s:g} s; longest recovered "
                         f"shutdown {summary[name][ctrl]['longest_recovered_off_s']:g} s")
                else:
                    res = fly(sim, sc, vehicle, gains[ctrl], variant, ov, seed, _progress(f"{name}/{ctrl}"))
                    m = flight_metrics(res, sc)
                    summary[name][ctrl] = m
                    runs_for_plot[ctrl] = res
                    timing.setdefault(name, {})[ctrl] = res.run_s
                    _save_npz(tmp / f"{name}_{ctrl}.npz", res)
                    echo(f"  {name:16s} {ctrl:4s} {sc.duration_s:6.1f} s simulated in {res.run_s:6.3f} s "
                         f"({sc.duration_s / res.run_s:7.0f} x real time); RMSE x/y/z "
                         f"{m['rmse_x']:.3f}/{m['rmse_y']:.3f}/{m['rmse_z']:.3f} m")
            if make_plots:
                if sc.sweep_values:
                    plots.sweep_figure(sc, runs_for_plot, tmp / "plots" / f"{name}.png")
                else:
                    plots.experiment_figure(sc, runs_for_plot, tmp / "plots" / f"{name}.png",
                                            attitude=name != "hover_gusts")
                    if name == "spiral":
                        plots.spiral_path_figure(sc, runs_for_plot, tmp / "plots" / "spiral_path.png")
        rows = report.table_rows(summary)
        table = report.markdown_table(rows)
        sweep = report.sweep_table(summary)
        meta = {"plant": plant, "variant": variant, "seed": seed, "backend": backend, "controllers": list(controllers),
                "labels": {c: CONTROLLERS[c].label for c in controllers},
                "wall_s": time.perf_counter() - t_start, "rollout_s": timing}
        doc = {"meta": meta, "experiments": summary, "table": rows}
        (tmp / "summary.json").write_text(json.dumps(_jsonable(doc), indent=1, sort_keys=True) + "\n")
        md = [f"# SIL results ({plant} plant, {variant} laws, {backend} backend)", "", table, ""]
        if sweep:
            md += ["## Motor-off sweep from 5 m (paper 4.2.2)", "", sweep, ""]
        (tmp / "table.md").write_text("\n".join(md))
        swap_in(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    echo("")
    echo(table)
    if sweep:
        echo("")
        echo(sweep)
    echo(f"\nwrote {out}/summary.json, table.md, *.npz, plots/*.png")
    return doc
