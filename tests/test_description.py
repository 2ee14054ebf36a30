"""generated/description.json is the interface between the stages: the C, the FMUs, the PIL program and
the simulator's loops are what it says (schedule, tick, signal tables, parameter order and kinds)."""
from __future__ import annotations

import json
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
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


_PROBE = r"""#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include "@P@.h"
typedef @P@_real real_t;
static const real_t LO[@N@] = {@LO@}, HI[@N@] = {@HI@};
static real_t base[@N@];

static void fresh(@P@_t* fc, @P@_inputs_t* in)
{
    @P@_params_t prm;
    @P@_default_params(&prm);
    @P@_init(fc, &prm);
    memcpy(in, base, sizeof *in);
}

/* the status of the first tick of a fresh controller on the base inputs with input i at v */
static int status_with(int i, real_t v)
{
    @P@_t fc;
    @P@_inputs_t in;
    @P@_outputs_t out;
    fresh(&fc, &in);
    if (i >= 0) ((real_t*)(void*)&in)[i] = v;
    return @P@_tick(&fc, &in, &out);
}

/* the public check of a whole input frame, with input i at v */
static int valid_with(int i, real_t v)
{
    @P@_t fc;
    @P@_inputs_t in;
    fresh(&fc, &in);
    ((real_t*)(void*)&in)[i] = v;
    return @P@_inputs_valid(&in);
}

int main(void)
{
    @P@_params_t prm;
    int i, k;
    printf("sizes %d %d\n", (int)(sizeof(@P@_inputs_t) / sizeof(real_t)), (int)(sizeof(@P@_outputs_t) / sizeof(real_t)));
@OFFSETS@
    for (i = 0; i < @N@; ++i) base[i] = (LO[i] <= 0 && HI[i] >= 0) ? 0 : (LO[i] + HI[i]) / 2;
    printf("base %d\n", status_with(-1, 0));
    for (i = 0; i < @N@; ++i)
        printf("range %d %d %d %d %d %d %d %d %d %d\n", i, status_with(i, LO[i]), status_with(i, HI[i]),
               status_with(i, nextafterf(LO[i], -INFINITY)), status_with(i, nextafterf(HI[i], INFINITY)),
               valid_with(i, LO[i]), valid_with(i, HI[i]), valid_with(i, nextafterf(LO[i], -INFINITY)),
               valid_with(i, nextafterf(HI[i], INFINITY)), valid_with(i, NAN));
    for (i = 0; i < @N@; ++i) {   /* the ticks of two frames on which a NaN in input i is refused */
        @P@_t fc;
        @P@_inputs_t in;
        @P@_outputs_t out;
        fresh(&fc, &in);
        ((real_t*)(void*)&in)[i] = NAN;
        printf("refused %d", i);
        for (k = 0; k < 2 * @UP@_FRAME_TICKS; ++k)
            if (@P@_tick(&fc, &in, &out) & @BIT@) printf(" %d", k);
        printf("\n");
    }
    printf("frame %d\n", (int)@UP@_FRAME_TICKS);
    @P@_default_params(&prm);
    printf("f_max %a\n", (double)prm.@LIMIT@);
    return 0;
}
"""


def _pil_probe(tmp_path: Path, c: Controller) -> dict:
    """Compile a probe against the generated float controller that the PIL program links (its header and C)
    and ask the code itself what the PIL's Controller believes: the input and output count and order (field
    offsets), each input's valid range (a tick with the bound is accepted, with the next float outward
    refused with the status bit ``input_invalid``; the public ``<prefix>_inputs_valid`` the same, NaN refused),
    on which ticks of a frame an invalid input is refused
    (the loops that read it and their periods), the frame length and the motor limit of the default
    parameters. Returns what the probe printed, by key."""
    p, folder = c.prefix, GENERATED / c.desc.key
    offsets = [f'    printf("in %s %d\\n", "{n}", (int)(offsetof({p}_inputs_t, {n}) / sizeof(real_t)));' for n in c.inputs]
    offsets += [f'    printf("out %s %d\\n", "{n}", (int)(offsetof({p}_outputs_t, {n}) / sizeof(real_t)));'
                for n in c.outputs]
    fill = {"@P@": p, "@UP@": p.upper(), "@N@": str(len(c.inputs)), "@BIT@": str(c.input_invalid),
            "@LO@": ", ".join(float(a).hex() + "f" for a, _ in c.ranges),
            "@HI@": ", ".join(float(b).hex() + "f" for _, b in c.ranges),
            "@LIMIT@": ".".join(c.desc.motor_limit_param), "@OFFSETS@": "\n".join(offsets)}
    src = _PROBE
    for k, v in fill.items():
        src = src.replace(k, v)
    (tmp_path / "probe.c").write_text(src)
    exe = tmp_path / "probe"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", f"-I{folder}", str(tmp_path / "probe.c"),
                    str(folder / f"{p}.c"), str(folder / f"{p}_math.c"), "-lm", "-o", str(exe)],
                   check=True, capture_output=True, text=True)
    out: dict = {"in": {}, "out": {}, "range": {}, "refused": {}}
    for line in subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines():
        key, *rest = line.split()
        if key in ("in", "out"):
            out[key][rest[0]] = int(rest[1])
        elif key == "range":
            out["range"][int(rest[0])] = tuple(int(x) for x in rest[1:])
        elif key == "refused":
            out["refused"][int(rest[0])] = {int(x) for x in rest[1:]}
        elif key == "f_max":
            out["f_max"] = float.fromhex(rest[0])
        else:
            out[key] = tuple(int(x) for x in rest)
    return out


@pytest.mark.parametrize("name", tuple(CONTROLLERS))
def test_the_pil_programs_interface_is_what_the_compiled_controller_does(tmp_path, name):
    """What the PIL's Controller (mbd.app.pil.records, read from the description) says against the compiled
    float controller itself, through a probe: not the description compared with itself."""
    c = Controller.of(committed(), name)
    got = _pil_probe(tmp_path, c)
    assert got["sizes"] == (len(c.inputs), len(c.outputs))
    assert got["in"] == {n: i for i, n in enumerate(c.inputs)}          # the order the records are written in
    assert got["out"] == {n: i for i, n in enumerate(c.outputs)}        # the order the outputs are read in
    bit = c.input_invalid
    assert not got["base"][0] & bit
    for i, (at_lo, at_hi, below, above, *public) in got["range"].items():
        assert not at_lo & bit and not at_hi & bit, (c.inputs[i], "a bound of the range is refused")
        assert below & bit and above & bit, (c.inputs[i], "a value outside the range is accepted")
        assert public == [1, 1, 0, 0, 0], (c.inputs[i], "<prefix>_inputs_valid: bounds, outside, NaN", public)
    assert got["frame"] == (c.frame,)
    due = {b: {k for k in range(2 * c.frame) if k % every == 0} for b, every in c.loops.items()}
    readers = set()
    for i, ticks in got["refused"].items():   # refused exactly on the ticks of the loops that read the input
        loops = [b for b in c.loops if due[b] <= ticks]
        assert loops and ticks == set().union(*(due[b] for b in loops)), (c.inputs[i], sorted(ticks))
        readers.update(loops)
    assert readers == set(c.loops)                                      # every loop reads some input
    assert set(c.loops) == {c.attitude, c.position} and c.loops[c.attitude] < c.loops[c.position]
    assert got["f_max"] == float(np.float32(c.f_max))                   # the float controller's limit


def test_every_loop_of_the_description_is_the_simulators(desc):
    for lp in desc.loops.values():
        c = desc.controllers[lp.controller]
        sim = simulator(desc.plants[lp.plant].key, c.key, CASADI)
        assert sim.loop.layout == lp.layout, lp.name
