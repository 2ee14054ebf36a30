"""generated/description.json is the interface between the stages: the C, the FMUs, the PIL program and
the simulator's loops are what it says (schedule, tick, signal tables, parameter order and kinds)."""
from __future__ import annotations

import json
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from mbd.app.pil.records import Controller
from mbd.codegen.description import SystemDesc
from mbd.codegen.fmu.build import build_fmus
from mbd.codegen.generate import committed
from mbd.core.errors import ModelError
from mbd.core.paths import generated
from mbd.models.controllers import CONTROLLERS
from mbd.sim.flights import simulator
from mbd.sim.rollout import CASADI

GENERATED = generated()
LAW = next(iter(CONTROLLERS))


@pytest.fixture(scope="module")
def desc() -> SystemDesc:
    return SystemDesc.load(GENERATED / "description.json")


def test_the_description_is_checked_against_its_hash(desc, tmp_path):
    data = json.loads((GENERATED / "description.json").read_text())
    assert data["description_hash"] == desc.hash
    data["controllers"][LAW]["schedule"]["every"][0] += 1        # a hand edit
    bad = tmp_path / "description.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(ModelError, match="does not match its hash"):
        SystemDesc.load(bad)


def _probe(tmp_path: Path, folder: Path, prefix: str, lines: list[str]) -> list[str]:
    """Compile and run a C program that prints ``lines`` (printf statements) against the generated header."""
    src = tmp_path / f"probe_{prefix}.c"
    src.write_text("#include <stddef.h>\n#include <stdio.h>\n" f'#include "{prefix}.h"\n'
                   "int main(void) {\n" + "\n".join(lines) + "\nreturn 0;\n}\n")
    exe = tmp_path / f"probe_{prefix}"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", f"-I{folder}", str(src), "-o", str(exe)], check=True,
                   capture_output=True, text=True)
    return subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()


def _offsets(p: str, struct: str, names) -> list[str]:
    """printf of each field's index in the struct (its offset over the size of one real)."""
    return [f'printf("%d\\n", (int)(offsetof({struct}, {n}) / sizeof({p}_real)));' for n in names]


def test_generated_c_has_the_descriptions_schedule_status_and_field_order(desc, tmp_path):
    for p, c in desc.controllers.items():
        P = p.upper()
        lines = [f'printf("%d %d\\n", (int){P}_FRAME_TICKS, (int)({P}_TICK_S * 1e6 + 0.5));']
        lines += [f'printf("%d\\n", (int){P}_{b.upper()}_EVERY);' for b in c.schedule.blocks]
        lines += [f'printf("%d\\n", (int){P}_{k});' for k in c.status]
        lines += _offsets(p, f"{p}_inputs_t", [s.name for s in c.inputs])
        lines += _offsets(p, f"{p}_outputs_t", [s.name for s in c.outputs])
        for st in c.steps:
            lines += _offsets(p, f"{p}_{st.block}_params_t", [q.name for q in st.params])
            lines += _offsets(p, f"{p}_{st.block}_state_t", [s.name for s in st.states])
            lines += [f'printf("%d\\n", (int)(sizeof({p}_{st.block}_params_t) / sizeof({p}_real)));']
        want = [str(c.frame_ticks), str(round(c.tick_s * 1e6))] + [str(n) for n in c.schedule.every]
        want += [str(v) for v in c.status.values()]
        want += [str(i) for i in range(len(c.inputs))] + [str(i) for i in range(len(c.outputs))]
        for st in c.steps:
            want += [str(i) for i in range(len(st.params))] + [str(i) for i in range(len(st.states))]
            want += [str(len(st.params))]
        assert _probe(tmp_path, GENERATED / c.key, p, lines) == want, p
    for p, pl in desc.plants.items():
        lines = (_offsets(p, f"{p}_inputs_t", [s.name for s in pl.inputs])
                 + _offsets(p, f"{p}_outputs_t", [s.name for s in pl.outputs])
                 + _offsets(p, f"{p}_state_t", [s.name for s in pl.states])
                 + _offsets(p, f"{p}_params_t", [q.name for q in pl.params]))
        want = [str(i) for t in (pl.inputs, pl.outputs, pl.states, pl.params) for i in range(len(t))]
        assert _probe(tmp_path, GENERATED / "plant", p, lines) == want, p


def test_fmu_model_descriptions_are_the_descriptions_tables(desc, tmp_path):
    fmus = build_fmus(tmp_path, versions=(2,), prefixes=(LAW, "truth"), echo=lambda *a: None)
    for prefix in (LAW, "truth"):
        root = ET.fromstring(zipfile.ZipFile(fmus[(prefix, 2)]).read("modelDescription.xml"))
        got = [(v.get("name"), v.get("causality"), v.get("variability"), v.find("Real").get("unit"))
               for v in root.find("ModelVariables")]
        m = desc.model(prefix)
        if m.kind == "controller":
            want = ([(s.name, "input", "continuous", s.unit) for s in m.inputs]
                    + [(s.name, "output", "discrete", s.unit) for s in m.outputs] + [("status", "output", "discrete", "1")]
                    + [(f"{st.block}.{q.name}", "parameter", "tunable" if q.kind in ("gain", "limit") else "fixed",
                        q.unit) for st in m.steps for q in st.params])
        else:
            want = ([(s.name, "input", "continuous", s.unit) for s in m.inputs]
                    + [(s.name, "output", "continuous", s.unit) for s in m.outputs + m.states]
                    + [(q.name, "parameter", "fixed", q.unit) for q in m.params]
                    + [(f"init_{s.name}", "parameter", "fixed", s.unit) for s in m.states])
        assert got == want + [("time", "independent", "continuous", "s")], prefix
        step = root.find("DefaultExperiment").get("stepSize")
        assert float(step) == (m.tick_s if m.kind == "controller" else m.dt_s)


def test_the_pil_program_reads_its_interface_from_the_description(desc):
    tree = committed()
    for name in CONTROLLERS:
        c = Controller.of(tree, name)
        d = desc.controller(name, "refined", "f32")
        assert c.inputs == [s.name for s in d.inputs] and c.outputs == [s.name for s in d.outputs]
        assert c.ranges == [(s.lo, s.hi) for s in d.inputs]
        assert c.loops == dict(zip(d.schedule.blocks, d.schedule.every)) and c.frame == d.frame_ticks
        assert (c.attitude, c.position) == (d.schedule.fastest, d.schedule.slowest)
        assert c.f_max == d.param_default(*d.motor_limit_param) == desc.plant("truth").params[
            [q.name for q in desc.plant("truth").params].index("F_max")].default


def test_every_loop_of_the_description_is_the_simulators(desc):
    for lp in desc.loops.values():
        c = desc.controllers[lp.controller]
        sim = simulator(desc.plants[lp.plant].key, c.key, CASADI)
        assert sim.loop.layout == lp.layout, lp.name
