"""`make cosim`: every experiment as a closed loop of controller FMU and plant FMU, plus one through SSP.

Our master (mbd.sim.backends.fmi) keeps the simulator's order of operations,
so the co-simulated flights equal the SIL. The same loop is also written as
an SSP (mbd.codegen.fmu.ssp) and run with fmpy.ssp, whose master steps all
FMUs and then copies every connection (Jacobi): the controller's commands reach
the plant one 0.5 ms step late (one step of delay in the loop in total; the
plant's outputs reach the controller as with our master), the system inputs
reach the FMUs one step late, and the first step runs on zero inputs (every
connector starts at 0). See run_ssp and tests/test_ssp.py.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from mbd.app.jsonio import write_json
from mbd.app.sil import run_sil
from mbd.codegen.fmu.build import write_fmus
from mbd.codegen.fmu.ssp import parameters, write_ssp
from mbd.codegen.generate import committed
from mbd.core.fsutil import output_dir
from mbd.sim.flights import controller_values, scenario_values, simulator
from mbd.sim.metrics import flight_metrics
from mbd.sim.result import SimResult
from mbd.sim.scenario import load_scenario
from mbd.sim.signals import signals


class _Param:
    def __init__(self, name, value):
        self.name, self.value = name, value


class _ParamSet:
    def __init__(self, params):
        self.parameters = [_Param(n, v) for n, v in params]


def run_ssp(ssp: Path, lp, plant, exo: np.ndarray, params: np.ndarray, x0: np.ndarray):
    """Run the SSP with fmpy.ssp (Jacobi master, FMI 2.0); returns (t, log in the loop's layout, wall s).

    The system inputs are given as they are (exo[k] at t = k dt): fmpy.ssp copies them to the FMUs after
    step k, so the FMUs see them from step k + 1 on, and step 0 runs on zeros. The log row of step k holds
    the values after that step, i.e. at t = (k + 1) dt."""
    from fmpy.ssp.simulation import simulate_ssp
    lay = lp.layout
    dt = lay.schedule.tick_s
    pv = parameters(lp, plant, params, x0)
    pset = _ParamSet([(f"{comp}.{n}", v) for comp, d in pv.items() for n, v in d.items()])
    n_ticks = exo.shape[0]
    cols = {n: exo[:, i] for i, n in enumerate(lay.exo.names)}
    inputs = {n: (lambda t, c=c: float(c[min(int(round(t / dt)), n_ticks - 1)])) for n, c in cols.items()}
    t0 = time.perf_counter()
    res = simulate_ssp(str(ssp), start_time=0.0, stop_time=n_ticks * dt - 0.5 * dt, step_size=dt,
                       parameter_set=pset, input=inputs)
    wall = time.perf_counter() - t0
    names = ([f"plant.{s.name}" for s in plant.states] + [f"plant.{s.name}" for s in plant.outputs]
             + [f"controller.{n}" for n in lay.ctrl_outputs])
    log = np.column_stack([res[n] for n in names])[::lay.log_every]
    t = res["time"][::lay.log_every] + dt
    return t, log, wall


def run_cosim(out: Path = Path("results/cosim"), fmi_version: int = 2, ssp_scenario: str = "hover_gusts",
              echo=print, rerun: bool = False) -> dict:
    """`make cosim`: every experiment with controller and plant FMUs, plus the SSP run of one. Summary,
    NPZ, plots, SSP files and ssp.json are written into one temporary folder swapped in whole."""
    echo(f"co-simulation: controller FMU + plant FMU (FMI {fmi_version}.0), our master, 0.5 ms steps")
    sc = load_scenario(ssp_scenario)
    with output_dir(out, "cosim") as tmp, tempfile.TemporaryDirectory(prefix="mbd-cosim-fmu-") as fmu_dir:
        doc = run_sil(out=out, backend=f"fmi{fmi_version}", echo=echo, into=tmp, **({"rerun": True} if rerun else {}))
        echo(f"\nSSP ({ssp_scenario}, fmpy.ssp, FMI 2.0): Jacobi master")
        desc = committed().desc
        values = controller_values(("pid", "tde"))
        rows = {}
        for ctrl in ("pid", "tde"):
            plant = desc.plant("truth")
            lp = desc.loop(plant.prefix, desc.controller(ctrl).prefix)
            paths = write_fmus(Path(fmu_dir), versions=(2,), prefixes=(lp.controller, plant.prefix),
                               echo=lambda *a: None)
            vals = scenario_values(sc, values[ctrl], ctrl)
            sim = simulator("truth", ctrl, "casadi", vals)
            exo = signals(sc, sim.loop.exo.names, sim.loop.dt)
            params = sim.param_vector(vals)
            x0 = sim.initial_state(vals, sc.start_position, sc.start_yaw)
            ssp = tmp / f"{ssp_scenario}_{ctrl}.ssp"
            write_ssp(ssp, lp, plant, paths[(lp.controller, 2)], paths[(plant.prefix, 2)],
                      parameters(lp, plant, params, x0), stop_time_s=sc.duration_s)
            t, log, wall = run_ssp(ssp, lp, plant, exo, params, x0)
            m_ssp = flight_metrics(SimResult(t, log, lp.layout.log.names, lp.layout.log.units, np.zeros(0), wall),
                                   sc)
            m_sil = doc["experiments"][ssp_scenario][ctrl]
            rows[ctrl] = {"ssp": m_ssp, "master": m_sil, "ssp_wall_s": wall}
            echo(f"  {ctrl}: RMSE x/y/z master {m_sil['rmse_x']:.4f}/{m_sil['rmse_y']:.4f}/{m_sil['rmse_z']:.4f} m, "
                 f"SSP {m_ssp['rmse_x']:.4f}/{m_ssp['rmse_y']:.4f}/{m_ssp['rmse_z']:.4f} m; roll RMSE "
                 f"{m_sil['rmse_roll']:.3f} vs {m_ssp['rmse_roll']:.3f} deg ({sc.duration_s:g} s in {wall:.1f} s)")
        write_json(tmp / "ssp.json", rows)
    echo(f"wrote {out}/ssp.json and {out}/*.ssp")
    return {"sil": doc, "ssp": rows}
