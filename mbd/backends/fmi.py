"""Backends ``fmi2`` / ``fmi3``: controller FMU and plant FMU co-simulated by our master (fmpy's FMU classes).

The FMUs are built (mbd.codegen.fmu.build) from the generated tree that holds
the simulator's controller variant. The master keeps the simulator's order of
operations per 0.5 ms communication step, so that it computes exactly what
the SIL computes:

    set the plant's exogenous inputs (gust, faults, payload, sensor errors)
    get the plant's sensor outputs (direct feedthrough of the sensor errors)
    set the controller's inputs (reference, sensors); controller doStep
    get the controller's outputs (motor commands, set-points, diagnostics)
    log every ``log_every`` steps; set the plant's commands; plant doStep

The controller samples its inputs at the start of its step (a sampled
controller with zero-order hold), so no step of delay is added. Names, wiring
and log layout are the loop's layout in the tree's description.
"""
from __future__ import annotations

import ctypes
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from mbd.codegen.describe import Variant, controller_prefix, plant_prefix
from mbd.codegen.fmu.build import write_fmus
from mbd.codegen.generate import tree
from mbd.core.compose import LoopLayout
from mbd.core.errors import ModelError
from mbd.sim.result import SimResult


class _Fmu:
    """One FMU instance with preallocated value-reference and value buffers."""

    def __init__(self, path: Path, name: str, version: int, dt: float):
        self.unzip = extract(str(path))
        self.md = read_model_description(self.unzip)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        cls = FMU2Slave if version == 2 else FMU3Slave
        self.fmu = cls(guid=self.md.guid, unzipDirectory=self.unzip,
                       modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.version, self.dt = version, dt
        self.fmu.instantiate()
        if version == 2:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=0.0)

    def refs(self, names) -> tuple:
        vrs = np.array([self.vr[n] for n in names], dtype=np.uint32)
        return (vrs, len(names), (ctypes.c_uint32 * len(names)).from_buffer(vrs))

    def set(self, refs, values: np.ndarray) -> None:
        vrs, n, c_vrs = refs
        values = np.ascontiguousarray(values, dtype=np.float64)
        ptr = values.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        if self.version == 2:
            self.fmu.fmi2SetReal(self.fmu.component, c_vrs, n, ptr)
        else:
            self.fmu.fmi3SetFloat64(self.fmu.component, c_vrs, n, ptr, n)

    def get(self, refs, out: np.ndarray) -> None:
        vrs, n, c_vrs = refs
        ptr = out.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        if self.version == 2:
            self.fmu.fmi2GetReal(self.fmu.component, c_vrs, n, ptr)
        else:
            self.fmu.fmi3GetFloat64(self.fmu.component, c_vrs, n, ptr, n)

    def step(self, t: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=self.dt)

    def close(self, initialized: bool) -> None:
        try:
            if initialized:
                self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.unzip, ignore_errors=True)


def run_master(lay: LoopLayout, plant_states: list[str], plant_outputs: list[str], controller_fmu: Path,
               plant_fmu: Path, version: int, exo: np.ndarray, params: np.ndarray,
               x0: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Fly ``exo`` with the two FMUs; returns the log in the loop's layout, final state and wall time."""
    dt = lay.schedule.tick_s
    ctrl = _Fmu(controller_fmu, "controller", version, dt)
    pl = _Fmu(plant_fmu, "plant", version, dt)
    initialized = False
    nxp = len(plant_states)
    try:
        # parameters: the loop's vector, named "block.param" (the plant's "truth.<p>" without its prefix)
        n_pp = sum(1 for n in lay.params.names if n.startswith("truth."))
        plant_p = [n.split(".", 1)[1] for n in lay.params.names[:n_pp]]
        pl.set(pl.refs(plant_p), params[:n_pp])
        pl.set(pl.refs([f"init_{s}" for s in plant_states]), x0[:nxp])
        ctrl.set(ctrl.refs(lay.params.names[n_pp:]), params[n_pp:])
        for f in (ctrl, pl):
            f.fmu.exitInitializationMode()
        initialized = True
        exo_names = lay.exo.names
        plant_exo = [n for n, src in lay.plant_inputs if src == "exo"]
        plant_cmd = [n for n, src in lay.plant_inputs if src == "controller"]
        ctrl_in_exo = [n for n, src in lay.ctrl_inputs if src == "exo"]
        ctrl_in_sens = [n for n, src in lay.ctrl_inputs if src == "plant"]
        ctrl_out = list(lay.ctrl_outputs)
        r_pexo, r_psens, r_pstate, r_pcmd = (pl.refs(plant_exo), pl.refs(plant_outputs), pl.refs(plant_states),
                                             pl.refs(plant_cmd))
        r_cexo, r_csens, r_cout = ctrl.refs(ctrl_in_exo), ctrl.refs(ctrl_in_sens), ctrl.refs(ctrl_out)
        i_pexo = np.array([exo_names.index(n) for n in plant_exo])
        i_cexo = np.array([exo_names.index(n) for n in ctrl_in_exo])
        i_csens = np.array([plant_outputs.index(n) for n in ctrl_in_sens])
        i_cmd = np.array([ctrl_out.index(n) for n in plant_cmd])

        n_ticks = exo.shape[0]
        log_every = lay.log_every
        log = np.empty((-(-n_ticks // log_every), len(lay.log)))
        sens = np.empty(len(plant_outputs))
        couts = np.empty(len(ctrl_out))
        state = np.empty(nxp)
        buf_pexo, buf_cexo = np.empty(len(plant_exo)), np.empty(len(ctrl_in_exo))
        buf_csens, buf_cmd = np.empty(len(ctrl_in_sens)), np.empty(len(plant_cmd))
        t0 = time.perf_counter()
        for k in range(n_ticks):
            t = k * dt
            e = exo[k]
            np.take(e, i_pexo, out=buf_pexo)
            pl.set(r_pexo, buf_pexo)
            pl.get(r_psens, sens)
            np.take(e, i_cexo, out=buf_cexo)
            ctrl.set(r_cexo, buf_cexo)
            np.take(sens, i_csens, out=buf_csens)
            ctrl.set(r_csens, buf_csens)
            ctrl.step(t)
            ctrl.get(r_cout, couts)
            if k % log_every == 0:
                pl.get(r_pstate, state)
                log[k // log_every] = np.concatenate([state, sens, couts])
            np.take(couts, i_cmd, out=buf_cmd)
            pl.set(r_pcmd, buf_cmd)
            pl.step(t)
        run_s = time.perf_counter() - t0
        pl.get(r_pstate, state)
        x_final = np.concatenate([state, np.full(len(lay.state) - nxp, np.nan)])
        return log, x_final, run_s
    finally:
        ctrl.close(initialized)
        pl.close(initialized)


class FmiCosim:
    def __init__(self, sim, name: str):
        self.name = name
        self.loop = sim.loop
        self.version = int(name[3])
        self.emit_s = 0.0
        variant = Variant.of_switches(sim.controller, sim.switches)
        t = tree(sim.controller, variant)
        self.ctrl_prefix = controller_prefix(sim.controller, variant.name, "f64")
        self.plant_desc = t.desc.plant(sim.plant_kind, "f64")
        lp = t.desc.loop(plant_prefix(sim.plant_kind, "f64"), self.ctrl_prefix)
        if lp.layout != sim.loop.layout:
            raise ModelError(f"{t.root}/description.json: loop {lp.name} is not the simulator's: run `make codegen`")
        t0 = time.perf_counter()
        self._dir = tempfile.TemporaryDirectory(prefix="mbd-fmu-")   # removed with the backend
        paths = write_fmus(Path(self._dir.name), versions=(self.version,), prefixes=(self.ctrl_prefix, self.plant_desc.prefix),
                           tree=t, echo=lambda *a: None)
        self.compile_s = time.perf_counter() - t0
        self.fmus = (paths[(self.ctrl_prefix, self.version)], paths[(self.plant_desc.prefix, self.version)])

    def run(self, exo, params, x0, progress=None) -> SimResult:
        loop = self.loop
        off = len(self.plant_desc.states)
        for b in loop.blocks:  # the controller FMU starts from its reset state, as the simulator does
            if not np.array_equal(x0[off:off + b.nx], np.asarray(b.x0())) or np.any(x0[off + b.nx:off + b.nx + b.ny]):
                raise ValueError("the controller FMU starts from its reset state; x0 differs")
            off += b.nx + b.ny
        log, x_final, run_s = run_master(loop.layout, [s.name for s in self.plant_desc.states],
                                         [s.name for s in self.plant_desc.outputs], *self.fmus, self.version,
                                         exo, np.asarray(params, dtype=np.float64), np.asarray(x0, dtype=np.float64))
        t = np.arange(log.shape[0]) * loop.log_every * loop.dt
        res = SimResult(t, log, loop.log.names, loop.log.units, x_final, run_s)
        res.meta["final_state_time_s"] = exo.shape[0] * loop.dt
        return res
