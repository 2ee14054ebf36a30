"""Closed-loop co-simulation of the controller FMU and the plant FMU (fmpy).

Our master, on fmpy's FMU classes, keeps the simulator's order of operations
per 0.5 ms communication step, so that it computes exactly what `make sil`
computes:

    set the plant's exogenous inputs (gust, faults, payload, sensor errors)
    get the plant's sensor outputs (direct feedthrough of the sensor errors)
    set the controller's inputs (reference, sensors); controller doStep
    get the controller's outputs (motor commands, set-points, diagnostics)
    log every 5th step; set the plant's commands; plant doStep

The controller samples its inputs at the start of its step (a sampled
controller with zero-order hold), so no step of delay is added. fmpy.ssp's
master (`run_ssp`) instead steps all FMUs first and then copies every
connection (Jacobi): each direction of the loop gets one 0.5 ms delay.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import tempfile
import time
import zipfile
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from mbd.compose import ClosedLoop

DT = 0.0005


class _Fmu:
    """One FMU instance with preallocated value-reference and value buffers."""

    def __init__(self, path: Path, name: str, version: int):
        self.unzip = extract(str(path))
        self.md = read_model_description(self.unzip)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        cls = FMU2Slave if version == 2 else FMU3Slave
        self.fmu = cls(guid=self.md.guid, unzipDirectory=self.unzip,
                       modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.version = version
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
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=DT)

    def close(self, initialized: bool) -> None:
        try:
            if initialized:
                self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.unzip, ignore_errors=True)


def run_master(loop: ClosedLoop, controller_fmu: Path, plant_fmu: Path, version: int, exo: np.ndarray,
               params: np.ndarray, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Fly ``exo`` with the two FMUs; returns the SIL-layout log, final state and wall time."""
    plant, blocks = loop.plant, loop.blocks
    ctrl = _Fmu(controller_fmu, "controller", version)
    pl = _Fmu(plant_fmu, "plant", version)
    initialized = False
    try:
        # parameters: the loop's vector, named "block.param" (the plant's without its prefix)
        pnames = loop.params.names
        plant_p = [(n.split(".", 1)[1], v) for n, v in zip(pnames, params) if n.startswith(plant.name + ".")]
        ctrl_p = [(n, v) for n, v in zip(pnames, params) if not n.startswith(plant.name + ".")]
        pl.set(pl.refs([n for n, _ in plant_p]), np.array([v for _, v in plant_p]))
        pl.set(pl.refs([f"init_{s.name}" for s in plant.states]), np.ascontiguousarray(x0[:plant.nx]))
        ctrl.set(ctrl.refs([n for n, _ in ctrl_p]), np.array([v for _, v in ctrl_p]))
        off = plant.nx
        for b in blocks:  # the controller FMU starts from its reset state, as the simulator does
            if not np.array_equal(x0[off:off + b.nx], np.asarray(b.x0())) or np.any(x0[off + b.nx:off + b.nx + b.ny]):
                raise ValueError("the controller FMU starts from its reset state; x0 differs")
            off += b.nx + b.ny
        for f in (ctrl, pl):
            f.fmu.exitInitializationMode()
        initialized = True

        exo_names = loop.exo.names
        plant_exo = [s.name for s in plant.inputs if s.name in exo_names]
        plant_cmd = [s.name for s in plant.inputs if s.name not in exo_names]
        ctrl_in = []
        for b in blocks:
            for s in b.inputs:
                if s.name not in ctrl_in and s.name not in {o.name for bb in blocks for o in bb.outputs}:
                    ctrl_in.append(s.name)
        ctrl_in_exo = [n for n in ctrl_in if n in exo_names]
        ctrl_in_sens = [n for n in ctrl_in if n not in exo_names]
        ctrl_out = [s.name for b in blocks for s in b.outputs]
        r_pexo, r_psens, r_pstate, r_pcmd = (pl.refs(plant_exo), pl.refs([s.name for s in plant.outputs]),
                                             pl.refs([s.name for s in plant.states]), pl.refs(plant_cmd))
        r_cexo, r_csens, r_cout = ctrl.refs(ctrl_in_exo), ctrl.refs(ctrl_in_sens), ctrl.refs(ctrl_out)
        i_pexo = np.array([exo_names.index(n) for n in plant_exo])
        i_cexo = np.array([exo_names.index(n) for n in ctrl_in_exo])
        sens_names = [s.name for s in plant.outputs]
        i_csens = np.array([sens_names.index(n) for n in ctrl_in_sens])
        i_cmd = np.array([ctrl_out.index(n) for n in plant_cmd])

        n_ticks = exo.shape[0]
        log_every = loop.log_every
        log = np.empty((-(-n_ticks // log_every), len(loop.log)))
        sens = np.empty(len(sens_names))
        couts = np.empty(len(ctrl_out))
        state = np.empty(plant.nx)
        buf_pexo = np.empty(len(plant_exo))
        buf_cexo = np.empty(len(ctrl_in_exo))
        buf_csens = np.empty(len(ctrl_in_sens))
        buf_cmd = np.empty(len(plant_cmd))
        t0 = time.perf_counter()
        for k in range(n_ticks):
            t = k * DT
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
        x_final = np.concatenate([state, np.full(len(loop.state) - plant.nx, np.nan)])
        return log, x_final, run_s
    finally:
        ctrl.close(initialized)
        pl.close(initialized)


# --- SSP -------------------------------------------------------------------------
def write_ssp(path: Path, controller_fmu: Path, plant_fmu: Path, loop: ClosedLoop, params: dict[str, float]) -> None:
    """The closed loop as an SSP: both FMUs, their connections, the exogenous signals
    as system inputs and the logged signals as system outputs."""
    plant, blocks = loop.plant, loop.blocks
    exo = list(loop.exo.names)
    ctrl_outputs = [s.name for b in blocks for s in b.outputs]
    sensors = [s.name for s in plant.outputs]
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
             'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="closed_loop">',
             '  <ssd:System name="closed_loop">', '    <ssd:Connectors>']
    for n in exo:
        lines.append(f'      <ssd:Connector name="{n}" kind="input"><ssc:Real/></ssd:Connector>')
    lines.append('    </ssd:Connectors>')
    lines.append('    <ssd:Elements>')
    comps = [("controller", controller_fmu, [(n, "input") for n in exo if n.startswith("ref_")]
              + [(n, "input") for n in sensors if n in {s.name for b in blocks for s in b.inputs}]
              + [(n, "output") for n in ctrl_outputs]),
             ("plant", plant_fmu, [(s.name, "input") for s in plant.inputs]
              + [(s.name, "output") for s in plant.outputs] + [(s.name, "output") for s in plant.states])]
    for name, fmu, conns in comps:
        lines.append(f'      <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
                     f'source="resources/{Path(fmu).name}">')
        lines.append('        <ssd:Connectors>')
        for c, kind in conns:
            lines.append(f'          <ssd:Connector name="{c}" kind="{kind}"><ssc:Real/></ssd:Connector>')
        lines.append('        </ssd:Connectors>')
        lines.append('        <ssd:ParameterBindings><ssd:ParameterBinding>'
                     '<ssd:ParameterValues><ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
                     'version="1.0" name="p"><ssv:Parameters>')
        for pn, pv in params.get(name, {}).items():
            lines.append(f'            <ssv:Parameter name="{escape(pn)}"><ssv:Real value="{pv!r}"/></ssv:Parameter>')
        lines.append('          </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
                     '</ssd:ParameterBinding></ssd:ParameterBindings>')
        lines.append('      </ssd:Component>')
    lines.append('    </ssd:Elements>')
    lines.append('    <ssd:Connections>')
    plant_inputs = {s.name for s in plant.inputs}
    for n in exo:
        if n in plant_inputs:
            lines.append(f'      <ssd:Connection startConnector="{n}" endElement="plant" endConnector="{n}"/>')
        else:
            lines.append(f'      <ssd:Connection startConnector="{n}" endElement="controller" endConnector="{n}"/>')
    ctrl_inputs = {s.name for b in blocks for s in b.inputs}
    for n in sensors:
        if n in ctrl_inputs:
            lines.append(f'      <ssd:Connection startElement="plant" startConnector="{n}" endElement="controller" '
                         f'endConnector="{n}"/>')
    for s in plant.inputs:
        if s.name in ctrl_outputs:
            lines.append(f'      <ssd:Connection startElement="controller" startConnector="{s.name}" '
                         f'endElement="plant" endConnector="{s.name}"/>')
    lines += ['    </ssd:Connections>', '  </ssd:System>', '</ssd:SystemStructureDescription>']
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", "\n".join(lines) + "\n")
            z.write(controller_fmu, f"resources/{Path(controller_fmu).name}")
            z.write(plant_fmu, f"resources/{Path(plant_fmu).name}")
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


class _Param:
    def __init__(self, name, value):
        self.name, self.value = name, value


class _ParamSet:
    def __init__(self, params):
        self.parameters = [_Param(n, v) for n, v in params]


def ssp_parameters(loop: ClosedLoop, params: np.ndarray, x0: np.ndarray) -> dict[str, dict[str, float]]:
    plant = loop.plant
    out = {"controller": {}, "plant": {}}
    for n, v in zip(loop.params.names, params):
        if n.startswith(plant.name + "."):
            out["plant"][n.split(".", 1)[1]] = float(v)
        else:
            out["controller"][n] = float(v)
    for s, v in zip(plant.states, x0[:plant.nx]):
        out["plant"][f"init_{s.name}"] = float(v)
    return out


def run_ssp(ssp: Path, loop: ClosedLoop, exo: np.ndarray, params: np.ndarray, x0: np.ndarray):
    """Run the SSP with fmpy.ssp (Jacobi master, FMI 2.0); returns (t, log in the SIL layout, wall s).

    The log row of step k holds the values after that step, i.e. at t = (k + 1) dt."""
    from fmpy.ssp.simulation import simulate_ssp
    pv = ssp_parameters(loop, params, x0)
    pset = _ParamSet([(f"{comp}.{n}", v) for comp, d in pv.items() for n, v in d.items()])
    n_ticks = exo.shape[0]
    cols = {n: exo[:, i] for i, n in enumerate(loop.exo.names)}
    inputs = {n: (lambda t, c=c: float(c[min(int(round(t / DT)), n_ticks - 1)])) for n, c in cols.items()}
    t0 = time.perf_counter()
    res = simulate_ssp(str(ssp), start_time=0.0, stop_time=n_ticks * DT - 0.5 * DT, step_size=DT,
                       parameter_set=pset, input=inputs)
    wall = time.perf_counter() - t0
    plant = loop.plant
    names = ([f"plant.{s.name}" for s in plant.states] + [f"plant.{s.name}" for s in plant.outputs]
             + [f"controller.{s.name}" for b in loop.blocks for s in b.outputs])
    log = np.column_stack([res[n] for n in names])[::loop.log_every]
    t = res["time"][::loop.log_every] + DT
    return t, log, wall


def run_cosim(out: Path = Path("results/cosim"), fmi_version: int = 2, ssp_scenario: str = "hover_gusts",
              echo=print) -> dict:
    """`make cosim`: every experiment with controller and plant FMUs, plus the SSP run of one."""
    import json

    from mbd.fmu import build_fmus
    from mbd.metrics import flight_metrics
    from mbd.runner import scenario_vehicle, simulator
    from mbd.scenario import load_scenario, signals
    from mbd.simulate import load_gains, load_vehicle
    from mbd.sil import run_sil
    echo(f"co-simulation: controller FMU + plant FMU (FMI {fmi_version}.0), our master, 0.5 ms steps")
    doc = run_sil(out=out, backend=f"fmi{fmi_version}", echo=echo)
    # the same system through fmpy.ssp: Jacobi master, one step of delay each way (FMI 2.0)
    echo(f"\nSSP ({ssp_scenario}, fmpy.ssp, FMI 2.0): one 0.5 ms delay in each direction of the loop")
    vehicle = load_vehicle()
    sc = load_scenario(ssp_scenario)
    rows = {}
    for ctrl in ("pid", "tde"):
        paths = build_fmus(versions=(2,), keys=(ctrl, "truth"), echo=lambda *a: None)
        sim = simulator("truth", ctrl)
        veh = scenario_vehicle(sc, vehicle)
        exo = signals(sc, sim.loop.exo.names, sim.loop.dt)
        params = sim.param_vector(veh, load_gains(ctrl))
        x0 = sim.initial_state(veh, sc.start_position, sc.start_yaw)
        ssp = out / f"{ssp_scenario}_{ctrl}.ssp"
        write_ssp(ssp, paths[(ctrl, 2)], paths[("truth", 2)], sim.loop, ssp_parameters(sim.loop, params, x0))
        t, log, wall = run_ssp(ssp, sim.loop, exo, params, x0)
        from mbd.simulate import SimResult
        m_ssp = flight_metrics(SimResult(t, log, sim.loop.log.names, sim.loop.log.units, np.zeros(0), wall), sc)
        m_sil = doc["experiments"][ssp_scenario][ctrl]
        rows[ctrl] = {"ssp": m_ssp, "master": m_sil, "ssp_wall_s": wall}
        echo(f"  {ctrl}: RMSE x/y/z master {m_sil['rmse_x']:.4f}/{m_sil['rmse_y']:.4f}/{m_sil['rmse_z']:.4f} m, "
             f"SSP {m_ssp['rmse_x']:.4f}/{m_ssp['rmse_y']:.4f}/{m_ssp['rmse_z']:.4f} m; roll RMSE "
             f"{m_sil['rmse_roll']:.3f} vs {m_ssp['rmse_roll']:.3f} deg ({sc.duration_s:g} s in {wall:.1f} s)")
    from mbd.sil import _jsonable
    (out / "ssp.json").write_text(json.dumps(_jsonable(rows), indent=1, sort_keys=True) + "\n")
    echo(f"wrote {out}/ssp.json and {out}/*.ssp")
    return {"sil": doc, "ssp": rows}
