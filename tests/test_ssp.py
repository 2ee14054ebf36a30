"""The loop as an SSP: OMSimulator's annotations, the SSP 1.0 schema, and what fmpy.ssp's master does with it
(the docs' statement of the delay, docs/guides/fmu.md, checked step by step against an emulation written from that statement)."""
from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import lxml.etree
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from helpers import assert_same_bits

from mbd.backends.ssp import run_ssp
from mbd.codegen.fmu.build import build_fmus
from mbd.codegen.fmu.ssp import OMS_NS, parameters, write_ssp
from mbd.codegen.generate import committed
from mbd.sim.flights import simulator
from mbd.sim.rollout import CASADI
from mbd.sim.scenario import load_scenario
from mbd.sim.signals import signals
from mbd.sim.values import controller_values, flight_values

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon", "oms": OMS_NS}
N_TICKS = 240     # 0.12 s: past the first position and attitude steps and a few log samples


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    """The hover of the proposed law as an SSP, with its inputs, parameters and FMUs."""
    tmp = tmp_path_factory.mktemp("ssp")
    sc = load_scenario("hover_gusts")
    vals = flight_values(controller_values(("tde",))["tde"], sc)
    sim = simulator("truth", "tde", CASADI, vals)
    exo = signals(sc, sim.loop.exo.names, sim.loop.dt)[:N_TICKS]
    p, x0 = sim.param_vector(vals), sim.initial_state(vals, sc.start_position, sc.start_yaw)
    desc = committed().desc
    plant, lp = desc.plant("truth"), desc.loop("truth", "tde")
    fmus = build_fmus(tmp, versions=(2,), prefixes=("tde", "truth"), echo=lambda *a: None)
    ssp = tmp / "loop.ssp"
    write_ssp(ssp, lp, plant, fmus[("tde", 2)], fmus[("truth", 2)], parameters(lp, plant, p, x0), stop_time_s=30.0)
    return dict(ssp=ssp, lp=lp, plant=plant, exo=exo, p=p, x0=x0, fmus=fmus, sim=sim)


def _ssd(ssp: Path):
    return ET.fromstring(zipfile.ZipFile(ssp).read("SystemStructure.ssd"))


def _oms_system_type(system) -> str:
    """OMSimulator's importer (Model::getSystemType for SSP 1.0): the first ssc:Annotation of the system's
    ssd:Annotations, of type org.openmodelica, holding oms:Annotations/oms:SimulationInformation; a
    FixedStepMaster there makes a weakly coupled system ("wc"), none of the masters or solvers no system."""
    ann = system.find("ssd:Annotations/ssc:Annotation", NS)
    if ann is None or ann.get("type") != "org.openmodelica":
        return "none"
    info = ann.find("oms:Annotations/oms:SimulationInformation", NS)
    if info is None:
        return "none"
    if info.find("oms:VariableStepSolver", NS) is not None:
        return "sc"
    master = info.find("oms:FixedStepMaster", NS)
    return "wc" if master is not None and master.get("description") else "none"


def test_the_ssp_carries_what_omsimulator_needs_to_import_it(loop):
    root = _ssd(loop["ssp"])
    raw = zipfile.ZipFile(loop["ssp"]).read("SystemStructure.ssd").decode()
    # OMSimulator compares element names with their prefixes (pugixml): the prefixes must be these
    for tag in ("<ssd:Annotations>", '<ssc:Annotation type="org.openmodelica">', "<oms:Annotations>",
                "<oms:SimulationInformation>", '<oms:FixedStepMaster description="oms-ma" stepSize="0.0005"'):
        assert tag in raw, tag
    assert f'xmlns:oms="{OMS_NS}"' in raw and root.get("version") == "1.0"
    (system,) = root.findall("ssd:System", NS)
    assert _oms_system_type(system) == "wc"
    master = system.find("ssd:Annotations/ssc:Annotation/oms:Annotations/oms:SimulationInformation/"
                         "oms:FixedStepMaster", NS)
    assert float(master.get("stepSize")) == loop["lp"].layout.schedule.tick_s
    exp = root.find("ssd:DefaultExperiment", NS)
    assert float(exp.get("startTime")) == 0.0 and float(exp.get("stopTime")) == 30.0
    info = exp.find("ssd:Annotations/ssc:Annotation/oms:Annotations/oms:SimulationInformation", NS)
    assert info.get("resultFile").endswith(".mat")
    # the components are FMUs inside the SSP, as OMSimulator resolves them
    names = set(zipfile.ZipFile(loop["ssp"]).namelist())
    for comp in system.findall("ssd:Elements/ssd:Component", NS):
        assert comp.get("type") == "application/x-fmu-sharedlibrary" and comp.get("source") in names


def test_the_ssp_is_valid_ssp_1_0(loop):
    """Against the standard's schema (the copy fmpy ships, which fmpy.ssp validates with as well)."""
    from fmpy.ssp import ssd
    root = lxml.etree.fromstring(zipfile.ZipFile(loop["ssp"]).read("SystemStructure.ssd"))
    ssd.validate_tree(root, "SystemStructureDescription.xsd")     # raises on any violation


def _emulate_fmpy_ssp(loop) -> np.ndarray:
    """The docs' statement of fmpy.ssp's master, step by step: every connector starts at 0; in step k
    each FMU steps on what the connections copied after step k-1 (its outside inputs: the system inputs of
    step k-1; the controller: the plant's outputs after step k-1; the plant: the controller's outputs of
    step k-1), then all connections are copied. So the loop has one 0.5 ms step of delay in total (the
    controller's commands reach the plant one step late; the plant's outputs reach the controller as our
    master passes them), outside inputs are one step late, and the first step runs on zero inputs."""
    lay, plant = loop["lp"].layout, loop["plant"]
    dt = lay.schedule.tick_s
    pv = parameters(loop["lp"], plant, loop["p"], loop["x0"])
    comps = {}
    for name, path in (("controller", loop["fmus"][("tde", 2)]), ("plant", loop["fmus"][("truth", 2)])):
        md = read_model_description(str(path))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.setReal([vr[n] for n in pv[name]], list(pv[name].values()))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        comps[name] = (fmu, vr)
    ctrl_in = [n for n, _ in lay.ctrl_inputs]
    plant_in = [s.name for s in plant.inputs]
    plant_out = [s.name for s in plant.states] + [s.name for s in plant.outputs]
    ctrl_out = list(lay.ctrl_outputs)
    src_ctrl = dict(lay.ctrl_inputs)
    exo_names = list(lay.exo.names)
    seen = {("controller", n): 0.0 for n in ctrl_in} | {("plant", n): 0.0 for n in plant_in}
    rows = []
    try:
        for k in range(loop["exo"].shape[0]):
            outs = {}
            for name, inputs, outputs in (("controller", ctrl_in, ctrl_out), ("plant", plant_in, plant_out)):
                fmu, vr = comps[name]
                fmu.setReal([vr[n] for n in inputs], [seen[(name, n)] for n in inputs])
                fmu.doStep(currentCommunicationPoint=k * dt, communicationStepSize=dt)
                outs[name] = dict(zip(outputs, fmu.getReal([vr[n] for n in outputs])))
            exo = dict(zip(exo_names, loop["exo"][k]))
            for n in ctrl_in:
                seen[("controller", n)] = exo[n] if src_ctrl[n] == "exo" else outs["plant"][n]
            for n in plant_in:
                seen[("plant", n)] = exo[n] if n in exo else outs["controller"][n]
            rows.append([outs["plant"][n] for n in plant_out] + [outs["controller"][n] for n in ctrl_out])
    finally:
        for fmu, _ in comps.values():
            fmu.terminate()
            fmu.freeInstance()
    return np.array(rows)[::lay.log_every]


def test_fmpy_ssp_runs_the_loop_as_the_readme_says(loop):
    t, log, _ = run_ssp(loop["ssp"], loop["lp"], loop["plant"], loop["exo"], loop["p"], loop["x0"])
    expected = _emulate_fmpy_ssp(loop)
    assert log.shape == expected.shape
    assert_same_bits(log, expected, None, "fmpy.ssp vs the emulation")   # fmpy.ssp does what the docs say
    # ... and that is not our master's flight: the first step on zero inputs and the delays change it
    ref = loop["sim"].run(loop["exo"], loop["p"], loop["x0"])
    i = loop["lp"].layout.log.names.index("cmd_F_1")
    assert not np.array_equal(log[:, i], ref.log[:, i])
