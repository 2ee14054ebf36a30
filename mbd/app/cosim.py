"""`make cosim`: every experiment as a closed loop of controller FMU and plant FMU, plus one through SSP.

Our master (mbd.backends.fmi) keeps the simulator's order of operations,
so the co-simulated flights equal the SIL. The same loop is also written as
an SSP (mbd.codegen.fmu.ssp) and run with fmpy.ssp, whose Jacobi master
flies it one step late (mbd.backends.ssp.run_ssp; tests/test_ssp.py).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from mbd import backends
from mbd.app.sil import run_sil
from mbd.app.writers.jsonio import write_json
from mbd.backends.ssp import run_ssp
from mbd.codegen.fmu.build import write_fmus
from mbd.codegen.fmu.ssp import parameters, write_ssp
from mbd.codegen.generate import committed
from mbd.core.fsutil import output_dir
from mbd.core.paths import results_dir
from mbd.sim.flights import FlightRun
from mbd.sim.metrics import flight_metrics
from mbd.sim.result import SimResult
from mbd.models.controllers import run_order
from mbd.sim.scenario import experiments, load_scenario
from mbd.sim.values import controller_values


def ssp_flight(sc, ctrl: str, values: dict) -> FlightRun:
    """The flight the SSP run replays: its exogenous inputs, parameter vector and initial state."""
    return FlightRun(sc, ctrl, values)


def run_cosim(out: Path | None = None, fmi_version: int = 2, ssp_scenario: str | None = None,
              echo=print, scenarios=None, controllers=None, rerun: bool = False) -> dict:
    """`make cosim`: every experiment (default the project's) of every law (default every registered one) with
    controller and plant FMUs, plus the SSP run of one (default the first experiment). Summary, NPZ, plots,
    SSP files and ssp.json are written into one temporary folder (default the project's results/cosim)
    swapped in whole; ``rerun``: also each scenario's Rerun recording."""
    out = Path(out) if out is not None else results_dir("cosim")
    scenarios = experiments() if scenarios is None else tuple(scenarios)
    ssp_scenario = ssp_scenario or scenarios[0]
    controllers = run_order(controllers)
    echo(f"co-simulation: controller FMU + plant FMU (FMI {fmi_version}.0), our master, 0.5 ms steps")
    sc = load_scenario(ssp_scenario)
    with output_dir(out, "cosim") as tmp, tempfile.TemporaryDirectory(prefix="mbd-cosim-fmu-") as fmu_dir:
        doc = run_sil(scenarios, controllers, out=out, backend=backends.get(f"fmi{fmi_version}"), echo=echo,
                      into=tmp, **({"rerun": True} if rerun else {}))
        echo(f"\nSSP ({ssp_scenario}, fmpy.ssp, FMI 2.0): Jacobi master")
        desc = committed().desc
        values = controller_values(controllers)
        rows = {}
        for ctrl in controllers:
            plant = desc.plant("truth")
            lp = desc.loop(plant.prefix, desc.controller(ctrl).prefix)
            paths = write_fmus(Path(fmu_dir), versions=(2,), prefixes=(lp.controller, plant.prefix),
                               echo=lambda *a: None)
            flight = ssp_flight(sc, ctrl, values[ctrl])
            exo, params, x0 = flight.exo(), flight.params, flight.x0
            ssp = tmp / f"{ssp_scenario}_{ctrl}.ssp"
            write_ssp(ssp, lp, plant, paths[(lp.controller, 2)], paths[(plant.prefix, 2)],
                      parameters(lp, plant, params, x0), stop_time_s=sc.duration_s)
            t, log, wall = run_ssp(ssp, lp, plant, exo, params, x0)
            m_ssp = flight_metrics(SimResult(t, log, lp.layout.log.names, lp.layout.log.units, np.zeros(0), wall),
                                   sc)
            m_sil = doc["experiments"].get(ssp_scenario, {}).get(ctrl) or flight_metrics(
                FlightRun(sc, ctrl, values[ctrl], backend=backends.get(f"fmi{fmi_version}")).result(), sc)
            rows[ctrl] = {"ssp": m_ssp, "master": m_sil, "ssp_wall_s": wall}
            echo(f"  {ctrl}: RMSE x/y/z master {m_sil['rmse_x']:.4f}/{m_sil['rmse_y']:.4f}/{m_sil['rmse_z']:.4f} m, "
                 f"SSP {m_ssp['rmse_x']:.4f}/{m_ssp['rmse_y']:.4f}/{m_ssp['rmse_z']:.4f} m; roll RMSE "
                 f"{m_sil['rmse_roll']:.3f} vs {m_ssp['rmse_roll']:.3f} deg ({sc.duration_s:g} s in {wall:.1f} s)")
        write_json(tmp / "ssp.json", rows)
    echo(f"wrote {out}/ssp.json and {out}/*.ssp")
    return {"sil": doc, "ssp": rows}
