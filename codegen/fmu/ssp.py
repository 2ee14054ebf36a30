"""The closed loop of a controller FMU and a plant FMU as an SSP (System Structure and Parameterization).

Connectors and connections come from the loop's layout in the description:
the exogenous signals are system inputs, the controller's external inputs
are fed by the system inputs or the plant's outputs, the plant's commands by
the controller's outputs; the parameter values are bound per component.

OMSimulator (3.0) imports an SSP 1.0 only when its root system carries
OMSimulator's vendor annotation naming the kind of system: without one its
importer finds no system type and refuses to add the system. So the system
carries ``<ssc:Annotation type="org.openmodelica">`` with
``oms:SimulationInformation/oms:FixedStepMaster`` (a weakly coupled system,
master ``oms-ma``, step = the loop's 0.5 ms tick), and the default experiment
(start, stop) its ``oms:SimulationInformation`` with a result file. Both are
annotations of the standard's schema, which fmpy.ssp validates and ignores.
"""
from __future__ import annotations

import io
import zipfile
from pathlib import Path
from xml.sax.saxutils import escape

from mbd.codegen.description import LoopDesc, PlantDesc
from mbd.core.fsutil import atomic_write_bytes

OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
OMS_MASTER = "oms-ma"       # OMSimulator's fixed-step master of a weakly coupled (FMI co-simulation) system


def _oms_annotation(inner: str, indent: str) -> list[str]:
    return [f'{indent}<ssd:Annotations>', f'{indent}  <ssc:Annotation type="org.openmodelica">',
            f'{indent}    <oms:Annotations>', f'{indent}      {inner}', f'{indent}    </oms:Annotations>',
            f'{indent}  </ssc:Annotation>', f'{indent}</ssd:Annotations>']


def ssd_xml(lp: LoopDesc, plant: PlantDesc, controller_fmu: str, plant_fmu: str,
            params: dict[str, dict[str, float]], stop_time_s: float = 1.0) -> str:
    lay = lp.layout
    step = lay.schedule.tick_s
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
             'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
             f'xmlns:oms="{OMS_NS}" version="1.0" name="closed_loop">',
             '  <ssd:System name="closed_loop">', '    <ssd:Connectors>']
    for n in lay.exo.names:
        lines.append(f'      <ssd:Connector name="{n}" kind="input"><ssc:Real/></ssd:Connector>')
    lines += ['    </ssd:Connectors>', '    <ssd:Elements>']
    comps = [("controller", controller_fmu, [(n, "input") for n, _ in lay.ctrl_inputs]
              + [(n, "output") for n in lay.ctrl_outputs]),
             ("plant", plant_fmu, [(s.name, "input") for s in plant.inputs]
              + [(s.name, "output") for s in plant.outputs] + [(s.name, "output") for s in plant.states])]
    for name, fmu, conns in comps:
        lines.append(f'      <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
                     f'source="resources/{fmu}">')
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
    lines += ['    </ssd:Elements>', '    <ssd:Connections>']
    for n, src in lay.plant_inputs:
        if src == "exo":
            lines.append(f'      <ssd:Connection startConnector="{n}" endElement="plant" endConnector="{n}"/>')
    for n, src in lay.ctrl_inputs:
        if src == "exo":
            lines.append(f'      <ssd:Connection startConnector="{n}" endElement="controller" endConnector="{n}"/>')
        else:
            lines.append(f'      <ssd:Connection startElement="plant" startConnector="{n}" endElement="controller" '
                         f'endConnector="{n}"/>')
    for n, src in lay.plant_inputs:
        if src == "controller":
            lines.append(f'      <ssd:Connection startElement="controller" startConnector="{n}" '
                         f'endElement="plant" endConnector="{n}"/>')
    lines += ['    </ssd:Connections>']
    lines += _oms_annotation(f'<oms:SimulationInformation><oms:FixedStepMaster description="{OMS_MASTER}" '
                             f'stepSize="{step!r}" absoluteTolerance="0.0001" relativeTolerance="0.0001"/>'
                             '</oms:SimulationInformation>', '    ')
    lines += ['  </ssd:System>', f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{float(stop_time_s)!r}">']
    lines += _oms_annotation('<oms:SimulationInformation resultFile="closed_loop_res.mat" loggingInterval="0.0" '
                             'bufferSize="10"/>', '    ')
    lines += ['  </ssd:DefaultExperiment>', '</ssd:SystemStructureDescription>']
    return "\n".join(lines) + "\n"


def parameters(lp: LoopDesc, plant: PlantDesc, params, x0) -> dict[str, dict[str, float]]:
    """Parameter values per component from the loop's parameter vector and initial state."""
    out = {"controller": {}, "plant": {}}
    n_pp = len(plant.params)
    for i, (n, v) in enumerate(zip(lp.layout.params.names, params)):
        if i < n_pp:
            out["plant"][n.split(".", 1)[1]] = float(v)
        else:
            out["controller"][n] = float(v)
    for s, v in zip(plant.states, x0[:len(plant.states)]):
        out["plant"][f"init_{s.name}"] = float(v)
    return out


def write_ssp(path: Path, lp: LoopDesc, plant: PlantDesc, controller_fmu: Path, plant_fmu: Path,
              params: dict[str, dict[str, float]], stop_time_s: float = 1.0) -> None:
    """The SSP file (zip), written atomically; ``stop_time_s``: its default experiment's stop time."""
    path.parent.mkdir(parents=True, exist_ok=True)
    xml = ssd_xml(lp, plant, Path(controller_fmu).name, Path(plant_fmu).name, params, stop_time_s)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", xml)
        z.write(controller_fmu, f"resources/{Path(controller_fmu).name}")
        z.write(plant_fmu, f"resources/{Path(plant_fmu).name}")
    atomic_write_bytes(path, buf.getvalue())   # mode after the umask (mkstemp would give 0600)
