"""The records a PIL run replays: controller inputs recorded tick by tick in the simulator.

The simulator flies the scenario on the generated float controller (backend
``c-float``) and records what the controller saw and did per tick; a
corrupted copy puts NaN, Inf, huge and out-of-range values at chosen ticks.
The controller's interface (input and output order, valid ranges, schedule,
status bits, motor limit) is read from the description.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mbd import backends
from mbd.codegen.description import ControllerDesc
from mbd.codegen.generate import Tree
from mbd.sim.flights import FlightRun
from mbd.sim.scenario import Scenario, load_scenario
from mbd.sim.values import controller_values


@dataclass
class Controller:
    """A float controller of a generated tree as the PIL sees it (all from the description)."""

    name: str            # the law (a registered name)
    prefix: str          # tde_f32
    desc: ControllerDesc
    inputs: list[str]
    outputs: list[str]
    ranges: list[tuple[float, float]]
    loops: dict          # loop name -> period in ticks
    attitude: str        # the faster loop
    position: str        # the slower loop
    frame: int
    f_max: float
    input_invalid: int

    @staticmethod
    def of(tree: Tree, name: str) -> "Controller":
        d = tree.desc.controller(name, "refined", "f32")
        sch = d.schedule
        return Controller(name, d.prefix, d, [s.name for s in d.inputs], [s.name for s in d.outputs],
                          [(np.float32(s.lo), np.float32(s.hi)) for s in d.inputs],
                          dict(zip(sch.blocks, sch.every)), sch.fastest, sch.slowest, sch.frame_ticks,
                          d.param_default(*d.motor_limit_param), d.status["INPUT_INVALID"])


@dataclass
class Record:
    name: str
    inputs: np.ndarray       # (n, n_in) float32
    sim_y: np.ndarray        # (n, n_out) float32: the simulator's host float build
    sim_status: np.ndarray   # (n,) int32
    corrupted: list = field(default_factory=list)  # (tick, input name, value) for corrupted records


def record(ctrl: Controller, scenario: str | Scenario, seconds: float, values: dict | None = None) -> Record:
    """Fly ``scenario`` in the SIL on the generated float controller and record its inputs per tick
    (``values``: the run's values of the controller, default the committed files)."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    values = values if values is not None else controller_values((ctrl.name,))[ctrl.name]
    run = FlightRun(sc, ctrl.name, values, backend=backends.get("c-float"))
    sim, exo = run.sim, run.exo()
    n = round(seconds / sim.loop.dt)
    if n > exo.shape[0]:
        raise ValueError(f"{sc.name} lasts {exo.shape[0] * sim.loop.dt:g} s, less than {seconds:g} s")
    _, rec_in, rec_out = sim.record(np.ascontiguousarray(exo[:n]), run.params, run.x0)
    if rec_in.shape[1] != len(ctrl.inputs) or rec_out.shape[1] != len(ctrl.outputs) + 1:
        raise RuntimeError("recorded signals do not match the description")
    return Record(sc.name, rec_in.astype(np.float32), rec_out[:, :-1].astype(np.float32),
                  rec_out[:, -1].astype(np.int32))


def corrupt(rec: Record, ctrl: Controller) -> Record:
    """The record with NaN, +-Inf, huge, out-of-range and extreme in-range values at chosen ticks:
    one frame where every tick (every phase of the schedule) has one bad input, a burst where every
    input is NaN, bad values inside the motor shutdown, and extreme values that are still valid."""
    u = rec.inputs.copy()
    n_in = len(ctrl.inputs)
    bad = [np.nan, np.inf, -np.inf, 1e30, -1e30, 3.4e38, -3.4e38, 1e6]
    marks = []
    t0 = 2000
    for j in range(ctrl.frame):                       # every phase, each input in turn
        k, i, v = t0 + j, j % n_in, bad[j % len(bad)]
        u[k, i] = v
        marks.append((k, ctrl.inputs[i], float(v)))
    for k in range(4000, 4100):                       # a 50 ms burst of NaN in every input
        u[k, :] = np.nan
    marks.append((4000, "all (ticks 4000-4099)", float("nan")))
    for k in range(10200, 10240, 3):                  # during the motor shutdown
        i = (k * 7) % n_in
        u[k, i] = bad[k % len(bad)]
        marks.append((k, ctrl.inputs[i], float(bad[k % len(bad)])))
    valid_extreme = {"ref_pos_x": 99999.0, "meas_vel_z": -149.0, "meas_gyro_x": 59.0, "meas_acc_z": 399.0,
                     "meas_phi": 6.9, "ref_psi": -6.9}
    for j, (name, v) in enumerate(valid_extreme.items()):  # in range: computed, not refused
        if name in ctrl.inputs:
            k = 12000 + 40 * j
            u[k:k + 40, ctrl.inputs.index(name)] = v
            marks.append((k, f"{name} (valid, 40 ticks)", v))
    return Record(rec.name + "+corrupted", u.astype(np.float32), rec.sim_y, rec.sim_status, marks)
