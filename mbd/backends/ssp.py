"""The closed loop as an SSP run by fmpy.ssp (FMI 2.0), whose master steps all FMUs and then copies every
connection (Jacobi): the controller's commands reach the plant one 0.5 ms step late (one step of delay in
the loop in total; the plant's outputs reach the controller as with our master), the system inputs reach
the FMUs one step late, and the first step runs on zero inputs (every connector starts at 0).

Not a backend of the simulator (its flights are not the SIL's, by that step); `make cosim` flies it
beside our master (mbd.backends.fmi) and tests/test_ssp.py measures the difference.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from mbd.codegen.fmu.ssp import parameters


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
