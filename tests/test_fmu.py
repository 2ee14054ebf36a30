"""FMUs (FMI 2.0 and 3.0 Co-Simulation) of the controllers and the plant: valid, complete,
co-simulated equal to the simulation, rebuilt from sources, robust to misuse (sticky error
state), with declared output dependencies and a round-tripping FMU state."""
from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu
from helpers import assert_same_bits, missing_tool, until_ground_contact

from mbd import backends
from mbd.codegen.fmu.build import SHELL_HEADERS, SHELL_SOURCES, build_fmus, fmu_models
from mbd.codegen.generate import committed
from mbd.models.controllers import CONTROLLERS
from mbd.models.vehicle import truth_plant
from mbd.sim.flights import simulator
from mbd.sim.scenario import load_scenario
from mbd.sim.signals import signals
from mbd.sim.values import controller_values, flight_values


def _setup(controller, sc, backend="casadi"):
    """(simulator, exo, parameter vector, initial state) of ``sc`` flown by ``controller``."""
    vals = flight_values(controller_values((controller,))[controller], sc)
    sim = simulator("truth", controller, backends.get(backend), vals)
    exo = signals(sc, sim.loop.exo.names, sim.loop.dt)
    return sim, exo, sim.param_vector(vals), sim.initial_state(vals, sc.start_position, sc.start_yaw)

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_fmus(tmp_path_factory.mktemp("fmu"), echo=lambda *a: None)


def test_six_fmus_are_built(fmus):
    assert sorted(p.name for p in fmus.values()) == sorted(
        f"mbd_{k}_fmi{v}.fmu" for k in fmu_models() for v in (2, 3))


def test_fmpy_validate_finds_no_problems(fmus):
    for path in fmus.values():
        assert validate_fmu(str(path)) == [], path.name


def test_fmutool_check_finds_no_problems(fmus):
    exe = Path(sys.executable).parent / "fmutool"
    for (key, version), path in fmus.items():
        res = subprocess.run([str(exe), "-input", str(path), "-check"], capture_output=True, text=True, timeout=120)
        out = res.stdout + res.stderr
        assert res.returncode == 0, out
        assert f"compliant with FMI-{version}.0" in out, out
        assert f"No semantic error against the FMI-{version} standard" in out, out


def test_fmus_are_complete(fmus):
    for (key, version), path in fmus.items():
        names = zipfile.ZipFile(path).namelist()
        binary = "linux64" if version == 2 else "x86_64-linux"
        assert f"binaries/{binary}/mbd_{key}.so" in names
        assert "sources/model.c" in names and f"sources/fmi{version}_shell.c" in names
        for f in (*SHELL_SOURCES[version], *SHELL_HEADERS):   # shared core + adapter
            assert f"sources/{f}" in names, f
        if version == 3:
            assert "sources/buildDescription.xml" in names
        md = read_model_description(str(path))
        assert md.coSimulation.modelIdentifier == f"mbd_{key}"
        listed = md.buildConfigurations[0].sourceFileSets[0].sourceFiles   # SourceFiles / buildDescription
        assert set(SHELL_SOURCES[version]) <= set(listed) and "model.c" in listed
        assert all(f"sources/{f}" in names for f in listed)
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        units = {v.name: v.unit for v in md.modelVariables}
        if key == "tde":
            assert units["meas_gyro_x"] == "rad/s" and units["cmd_F_1"] == "N"
            kp = next(v for v in md.modelVariables if v.name == "fpid_tde.KP_xy")
            assert kp.causality == "parameter" and kp.variability == "tunable" and kp.unit == "1/s"
            model_value = next(v for v in md.modelVariables if v.name == "fpid_tde.F_max")
            assert model_value.variability == "fixed"      # the nominal model is not tuned in flight
            assert "fpid_tde.mem_mode" not in units        # switches are folded at generation
        if key == "truth":
            assert units["p_z"] == "m" and units["gust_x"] == "N"


def test_fmu_sources_compile_strictly(fmus, tmp_path):
    """The static core and adapters (and the rest of each FMU's sources) are clean C99."""
    for (key, version), path in fmus.items():
        src = tmp_path / f"{key}{version}"
        with zipfile.ZipFile(path) as z:
            z.extractall(src)
        listed = read_model_description(str(path)).buildConfigurations[0].sourceFileSets[0].sourceFiles
        res = subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-fsyntax-only",
                              f"-I{src / 'sources'}", *[str(src / "sources" / f) for f in listed]],
                             capture_output=True, text=True)
        assert res.returncode == 0, (path.name, res.stderr[-3000:])


def _flights():
    out = [(load_scenario("hover_gusts"), 10.0), (load_scenario("crash_recovery"), None),
           (load_scenario("spiral"), 20.0)]
    sweep = load_scenario("motor_off_sweep")
    out += [(sweep.with_fault_duration(0.5), None), (sweep.with_fault_duration(1.0), None)]
    return out


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("controller", tuple(CONTROLLERS))     # every registered law
def test_cosimulation_equals_the_simulation_bit_for_bit(controller, version):
    """Our master with the two FMUs computes the SIL flights with the same bits in every logged signal (the
    1 s shutdown up to its ground impact, where the controller refuses the accelerometer by design)."""
    for sc, seconds in _flights():
        ref, exo, p, x0 = _setup(controller, sc)
        co = _setup(controller, sc, f"fmi{version}")[0]
        if seconds:
            exo = exo[:round(seconds / ref.loop.dt)]
        ra = ref.run(exo, p, x0)
        a, b = until_ground_contact(ra, ra.log, co.run(exo, p, x0).log)
        assert len(a) > 1000, sc.name
        assert_same_bits(a, b, ref.loop.log.names, sc.name)


@pytest.mark.parametrize("version", [2, 3])
def test_source_only_fmus_rebuilt_by_fmpy_simulate_the_same(fmus, tmp_path, version):
    if not shutil.which("cmake"):
        missing_tool("fmpy compile needs cmake (apt-get install cmake)")
    rebuilt = {}
    for key in ("tde", "truth"):
        src = tmp_path / f"{key}{version}"
        with zipfile.ZipFile(fmus[(key, version)]) as z:
            z.extractall(src)
        shutil.rmtree(src / "binaries")
        target = tmp_path / f"mbd_{key}_fmi{version}.fmu"
        with zipfile.ZipFile(target, "w") as z:
            for p in sorted(src.rglob("*")):
                if p.is_file():
                    z.write(p, p.relative_to(src).as_posix())
        res = subprocess.run([str(Path(sys.executable).parent / "fmpy"), "compile", str(target)],
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
        assert any(n.startswith("binaries/") for n in zipfile.ZipFile(target).namelist())
        rebuilt[key] = target
    from mbd.backends.fmi import run_master
    sim, exo, p, x0 = _setup("tde", load_scenario("crash_recovery"))
    exo = exo[:14000]
    plant = committed().desc.plant("truth")
    log, _, _ = run_master(sim.loop.layout, [s.name for s in plant.states], [s.name for s in plant.outputs],
                           rebuilt["tde"], rebuilt["truth"], version, exo, p, x0)
    assert_same_bits(sim.run(exo, p, x0).log, log, sim.loop.log.names, f"rebuilt FMI {version}")


class _Instance:
    """One FMU instance through fmpy, with its variables and the messages it logged."""

    def __init__(self, path: Path, version: int, unzip_to: Path, name: str = "test"):
        from fmpy import extract
        self.md = read_model_description(str(path))
        self.version = version
        self.unzip = extract(str(path), str(unzip_to))
        self.messages = []
        cls = FMU2Slave if version == 2 else FMU3Slave
        self.fmu = cls(guid=self.md.guid, unzipDirectory=self.unzip,
                       modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        if version == 3:
            self.fmu.instantiate(loggingOn=True, logMessage=lambda *a: self.messages.append(str(a)))
        else:   # fmpy's FMI 2.0 logger prints: read with capsys
            self.fmu.instantiate(loggingOn=True)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.causality = {v.name: v.causality for v in self.md.modelVariables}
        self.variability = {v.name: v.variability for v in self.md.modelVariables}

    def names(self, causality):
        return [n for n, c in self.causality.items() if c == causality]

    def set(self, names, values):
        f = self.fmu.setReal if self.version == 2 else self.fmu.setFloat64
        f([self.vr[n] for n in names], list(values))

    def get(self, names):
        f = self.fmu.getReal if self.version == 2 else self.fmu.getFloat64
        return f([self.vr[n] for n in names])

    def get_vr(self, vrs):
        f = self.fmu.getReal if self.version == 2 else self.fmu.getFloat64
        return f(vrs)

    def initialize(self):
        if self.version == 2:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()

    def get_state(self):
        return self.fmu.getFMUstate() if self.version == 2 else self.fmu.getFMUState()

    def set_state(self, state):
        self.fmu.setFMUstate(state) if self.version == 2 else self.fmu.setFMUState(state)

    def free_state(self, state):
        self.fmu.freeFMUstate(state) if self.version == 2 else self.fmu.freeFMUState(state)

    def serialize(self, state) -> bytes:
        return self.fmu.serializeFMUstate(state) if self.version == 2 else self.fmu.serializeFMUState(state)

    def deserialize(self, blob: bytes):
        return self.fmu.deSerializeFMUstate(blob) if self.version == 2 else self.fmu.deserializeFMUState(blob)

    def close(self):
        self.fmu.freeInstance()
        shutil.rmtree(self.unzip, ignore_errors=True)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("key", ["tde", "truth"])
def test_each_value_reference_reaches_its_own_variable(fmus, tmp_path, key, version):
    """Every parameter and input starts at its declared start value, and a distinct value set through
    each value reference comes back through that reference only (no two share a C field)."""
    f = _Instance(fmus[(key, version)], version, tmp_path / "u")
    starts = {v.name: float(v.start) for v in f.md.modelVariables if v.start is not None}
    names = f.names("parameter") + f.names("input")
    assert f.get(names) == [starts[n] for n in names]
    lo_hi = {v.name: (float(v.min) if v.min is not None else -1e3, float(v.max) if v.max is not None else 1e3)
             for v in f.md.modelVariables}
    values = [lo + (hi - lo) * (i + 1) / (len(names) + 2) for i, (lo, hi) in enumerate(lo_hi[n] for n in names)]
    f.set(names, values)
    assert f.get(names) == values
    f.close()


@pytest.mark.parametrize("version", [2, 3])
def test_misuse_is_answered_with_an_error_and_a_message(fmus, tmp_path, capsys, version):
    f = _Instance(fmus[("tde", version)], version, tmp_path / "u", "misuse")
    fmu, vr = f.fmu, f.vr
    misuse = [lambda: f.get_vr([len(f.md.modelVariables) + 3]),      # unknown value reference
              lambda: fmu.doStep(0.0, 0.0005),                         # before initialization
              lambda: f.set(["meas_pos_x"], [float("nan")]),           # NaN input
              lambda: f.set(["cmd_F_1"], [1.0])]                       # an output
    if version == 3:
        def wrong_count():
            vals = (ctypes.c_double * 1)(0.0)
            refs = (ctypes.c_uint32 * 2)(vr["meas_pos_x"], vr["meas_pos_y"])
            fmu.fmi3SetFloat64(fmu.component, refs, 2, vals, 1)
        misuse.append(wrong_count)                                      # wrong number of values
    for call in misuse:
        with pytest.raises(FMICallException):
            call()
        fmu.reset()                                                     # out of the error state
    f.initialize()
    with pytest.raises(FMICallException):
        f.set(["fpid_tde.F_max"], [6.0])                                # fixed parameter after initialization
    fmu.reset()
    f.initialize()
    f.set(["fpid_tde.KP_xy"], [3.0])                                    # tunable: accepted
    assert f.get(["fpid_tde.KP_xy"])[0] == 3.0
    fmu.doStep(0.0, 0.0005)
    fmu.terminate()
    f.close()
    text = " ".join(f.messages) + capsys.readouterr().out   # every refusal explained through the logger
    expected = ["unknown value reference", "not allowed in state", "not finite", "not settable", "fixed parameter"]
    if version == 3:
        expected.append("1 values for 2 value references")
    for e in expected:
        assert e in text, e


def _misuses(f: _Instance, key: str):
    """Calls each refused with an error in step mode at t = 0.001 (name, call)."""
    fixed = next(n for n in f.names("parameter") if f.variability[n] == "fixed")
    first_in, first_out = f.names("input")[0], f.names("output")[0]
    cases = [("unknown value reference", lambda: f.get_vr([len(f.md.modelVariables) + 3])),
             ("NaN input", lambda: f.set([first_in], [float("nan")])),
             ("infinite input", lambda: f.set([first_in], [float("inf")])),
             ("output set", lambda: f.set([first_out], [0.0])),
             ("fixed parameter after initialization", lambda: f.set([fixed], [f.get([fixed])[0]])),
             ("wrong communication point", lambda: f.fmu.doStep(0.5, 0.0005)),
             ("step not a multiple of the tick", lambda: f.fmu.doStep(0.001, 0.0003))]
    if f.version == 3:
        def wrong_count():
            refs = (ctypes.c_uint32 * 2)(f.vr[first_in], f.vr[first_in])
            f.fmu.fmi3SetFloat64(f.fmu.component, refs, 2, (ctypes.c_double * 1)(0.0), 1)
        cases.append(("wrong number of values", wrong_count))
    else:
        cases.append(("Integer get of an unknown reference", lambda: f.fmu.getInteger([0])))
    return cases


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("key", ["tde", "truth"])
def test_after_a_misuse_every_call_is_refused_until_reset(fmus, tmp_path, key, version):
    """The error state is sticky: after one misuse doStep and get/set answer fmi2Error / fmi3Error
    on every later call (terminate is accepted and changes nothing); reset recovers."""
    f = _Instance(fmus[(key, version)], version, tmp_path / "u", "sticky")
    first_in, first_out = f.names("input")[0], f.names("output")[0]
    for name, misuse in _misuses(f, key):
        f.initialize()
        f.fmu.doStep(0.0, 0.0005)
        f.fmu.doStep(0.0005, 0.0005)
        f.get([first_out])                                   # all well before the misuse
        with pytest.raises(FMICallException):
            misuse()
        for _ in range(3):
            for later in (lambda: f.fmu.doStep(0.001, 0.0005), lambda: f.get([first_out]),
                          lambda: f.set([first_in], [0.0]), f.get_state):
                with pytest.raises(FMICallException):
                    later()
        f.fmu.terminate()                                    # accepted from the error state ...
        with pytest.raises(FMICallException):                # ... which it does not leave
            f.fmu.doStep(0.001, 0.0005)
        f.fmu.reset()
        f.initialize()
        f.fmu.doStep(0.0, 0.0005)
        assert np.isfinite(f.get([first_out])[0]), name
        f.fmu.reset()
    f.close()


def _inputs(f: _Instance, key: str, n: int, seed: int) -> tuple[list[str], np.ndarray]:
    """A deterministic input sequence near hover (plant) or near a hover measurement (controller)."""
    rng = np.random.default_rng(seed)
    names = f.names("input")
    u = rng.uniform(-0.05, 0.05, (n, len(names)))
    for j, name in enumerate(names):
        if name.startswith("cmd_F_"):
            u[:, j] += 1.9
        elif name.startswith("motor_on_"):
            u[:, j] = 1.0
        elif name == "payload_dm":
            u[:, j] = 0.0
        elif name.startswith("gust_"):
            u[:, j] *= 10.0
        elif name == "meas_acc_z":
            u[:, j] += 9.8
        elif name == "ref_pos_z" or name == "meas_pos_z":
            u[:, j] += 1.0
    return names, u


def _fly(f: _Instance, names, u: np.ndarray, t0: float, outputs) -> np.ndarray:
    y = np.empty((len(u), len(outputs)))
    for k in range(len(u)):
        f.set(names, u[k])
        f.fmu.doStep(t0 + k * 0.0005, 0.0005)
        y[k] = f.get(outputs)
    return y


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("key", ["tde", "truth"])
def test_fmu_state_round_trip_is_bit_exact(fmus, tmp_path, key, version):
    """N steps, get (and serialize, deserialize) the FMU state, M steps; back to the state, the same
    M steps: bit-identical outputs, also in a second instance; corrupted buffers are refused."""
    n_steps, m_steps = 200, 300
    f = _Instance(fmus[(key, version)], version, tmp_path / "u", "state")
    outputs = f.names("output")
    names, u = _inputs(f, key, n_steps + m_steps, seed=7)
    f.initialize()
    _fly(f, names, u[:n_steps], 0.0, outputs)
    t1 = n_steps * 0.0005
    s1 = f.get_state()
    blob = f.serialize(s1)
    s2 = f.deserialize(blob)
    assert f.serialize(s2) == blob
    ya = _fly(f, names, u[n_steps:], t1, outputs)
    assert np.ptp(ya, axis=0).max() > 0                       # the outputs do move
    f.set_state(s2)
    yb = _fly(f, names, u[n_steps:], t1, outputs)
    f.set_state(s1)
    yc = _fly(f, names, u[n_steps:], t1, outputs)
    assert ya.tobytes() == yb.tobytes() == yc.tobytes()
    with pytest.raises(FMICallException):                    # the time is the restored one
        f.set_state(s1) or f.fmu.doStep(t1 + m_steps * 0.0005, 0.0005)
    f.set_state(s1)

    # corrupted, truncated, foreign: refused (the instance then is in the error state; a saved state restores it)
    bad = [bytes([blob[0] ^ 0xFF]) + blob[1:], blob[:len(blob) // 2] + bytes([blob[len(blob) // 2] ^ 1])
           + blob[len(blob) // 2 + 1:], blob[:-1], blob + b"\0", blob[:-8] + bytes(8)]
    for b in bad:
        with pytest.raises(FMICallException):
            f.deserialize(b)
        with pytest.raises(FMICallException):
            f.fmu.doStep(t1, 0.0005)
        f.set_state(s1)
    assert _fly(f, names, u[n_steps:], t1, outputs).tobytes() == ya.tobytes()

    # the serialized state carries everything: a second instance continues the same way
    g = _Instance(fmus[(key, version)], version, tmp_path / "v", "state2")
    g.initialize()
    s3 = g.deserialize(blob)
    g.set_state(s3)
    assert _fly(g, names, u[n_steps:], t1, outputs).tobytes() == ya.tobytes()
    if key == "truth":   # a state of another model is refused
        h = _Instance(fmus[("tde", version)], version, tmp_path / "w", "other")
        with pytest.raises(FMICallException):
            h.deserialize(blob)
        h.close()
    for st in (s1, s2):
        f.free_state(st)
    g.free_state(s3)
    f.close()
    g.close()


def _structure(path: Path) -> dict[tuple[str, str], list[str] | None]:
    """ModelStructure read from the modelDescription.xml itself: (list, output) -> dependency names
    (None where the attribute is missing)."""
    root = ET.fromstring(zipfile.ZipFile(path).read("modelDescription.xml"))
    variables = list(root.find("ModelVariables"))
    if root.get("fmiVersion") == "2.0":
        name = {str(i + 1): v.get("name") for i, v in enumerate(variables)}
        lists = {k: (root.findall(f"ModelStructure/{k}/Unknown"), "index") for k in ("Outputs", "InitialUnknowns")}
    else:
        name = {v.get("valueReference"): v.get("name") for v in variables}
        lists = {k: (root.findall(f"ModelStructure/{k}"), "valueReference") for k in ("Output", "InitialUnknown")}
    out = {}
    for k, (elements, ref) in lists.items():
        for e in elements:
            deps = e.get("dependencies")
            out[(k, name[e.get(ref)])] = None if deps is None else [name[d] for d in deps.split()]
    return out


def test_model_structure_declares_the_dependencies(fmus):
    """Every output declares its dependencies (Outputs and InitialUnknowns): none for the controllers
    (sampled, outputs held); for the plant the inputs that enter its output function, from the CasADi
    sparsity: meas_acc_* depend on gusts, payload and their own noise, meas_pos_x on noise_pos_x only,
    the state outputs on no input. (OMSimulator reported an algebraic loop when none were declared.)"""
    plant = truth_plant()
    states = {s.name for s in plant.states}
    for (key, version), path in fmus.items():
        md = read_model_description(str(path))
        causality = {v.name: v.causality for v in md.modelVariables}
        outputs = {n for n, c in causality.items() if c == "output"}
        st = _structure(path)
        for lst in {k for k, _ in st}:
            assert {n for k, n in st if k == lst} == outputs, (path.name, lst)
        for (lst, out), deps in st.items():
            assert deps is not None, (path.name, lst, out)
            assert all(causality[d] == "input" for d in deps), (path.name, out, deps)
            if key != "truth":
                assert deps == [], (path.name, out, deps)
        if key == "truth":
            for lst in {k for k, _ in st}:
                deps = {out: set(d) for (k, out), d in st.items() if k == lst}
                for a in "xyz":
                    assert deps[f"meas_acc_{a}"] == {"gust_x", "gust_y", "gust_z", "payload_dm", f"noise_acc_{a}"}
                assert deps["meas_pos_x"] == {"noise_pos_x"}
                assert all(deps[s] == set() for s in states)
                for s in plant.outputs:   # every sensor sees its own noise; commands only through the state
                    attitude = s.name in ("meas_phi", "meas_theta", "meas_psi") or s.name.startswith("meas_q_")
                    own = ({"noise_att_x", "noise_att_y", "noise_att_z"} if attitude
                           else {f"noise_{s.name[len('meas_'):]}"})
                    assert own <= deps[s.name], (s.name, deps[s.name])
                    assert not any(d.startswith(("cmd_F_", "motor_on_")) for d in deps[s.name])


def test_units_are_declared_and_the_ssp_connections_agree(fmus, tmp_path):
    from mbd.codegen.fmu.ssp import parameters, write_ssp
    for path in fmus.values():
        md = read_model_description(str(path))
        declared = {u.name for u in md.unitDefinitions}
        used = {v.unit for v in md.modelVariables if v.unit}
        assert used <= declared, (path.name, used - declared)
    _, _, p, x0 = _setup("tde", load_scenario("hover_gusts"))
    desc = committed().desc
    plant, lp = desc.plant("truth"), desc.loop("truth", "tde")
    for version in (2, 3):
        ssp = tmp_path / f"loop{version}.ssp"
        write_ssp(ssp, lp, plant, fmus[("tde", version)], fmus[("truth", version)], parameters(lp, plant, p, x0))
        units = {comp: {v.name: v.unit for v in read_model_description(str(fmus[(key, version)])).modelVariables}
                 for comp, key in (("controller", "tde"), ("plant", "truth"))}
        ssd = ET.fromstring(zipfile.ZipFile(ssp).read("SystemStructure.ssd"))
        ns = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"
        n = 0
        for c in ssd.iter(f"{ns}Connection"):
            if c.get("startElement") and c.get("endElement"):
                a = units[c.get("startElement")][c.get("startConnector")]
                b = units[c.get("endElement")][c.get("endConnector")]
                assert a == b and a, (c.attrib, a, b)
                n += 1
        assert n >= 19   # 15 sensors to the controller, 4 motor commands to the plant


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("key", ["tde", "truth"])
def test_random_call_sequences_under_sanitizers(fmus, tmp_path, key, version):
    """Thousands of random FMI calls (and the named misuse cases) under ASan/UBSan: no crash, no leak."""
    with zipfile.ZipFile(fmus[(key, version)]) as z:
        z.extractall(tmp_path)
    src = tmp_path / "sources"
    shell = src / f"fmi{version}_shell.c"
    others = [p for p in src.glob("*.c") if "shell" not in p.name]
    exe = tmp_path / "fuzz"
    subprocess.run(["cc", "-std=c99", "-g", "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                    f"-DFMI_VERSION={version}", f"-I{src}", str(ROOT / "tests" / "c" / "fmu_fuzz.c"), str(shell),
                    *map(str, others), "-lm", "-o", str(exe)], check=True, capture_output=True, text=True)
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr[-3000:]
    calls = int(re.search(r"calls (\d+)", res.stdout).group(1))
    n_pass, n_fail = map(int, re.search(r"(\d+) passed, (\d+) failed", res.stdout).groups())
    assert calls > 50_000 and n_fail == 0 and n_pass >= 100   # the named checks ran (about 150)
    print(f"{key} FMI {version}: {res.stdout.strip()}")


def test_ssp_runs_the_loop_with_one_step_of_delay(tmp_path):
    """fmpy.ssp's Jacobi master: the same system with one 0.5 ms step of delay in the loop, outside inputs a
    step late and a first step on zero inputs (tests/test_ssp.py); figures close, not equal."""
    from mbd.backends.ssp import run_ssp
    from mbd.codegen.fmu.ssp import parameters, write_ssp
    sim, exo, p, x0 = _setup("tde", load_scenario("hover_gusts"))
    exo = exo[:4000]
    desc = committed().desc
    plant, lp = desc.plant("truth"), desc.loop("truth", "tde")
    paths = build_fmus(tmp_path, versions=(2,), prefixes=("tde", "truth"), echo=lambda *a: None)
    ssp = tmp_path / "loop.ssp"
    write_ssp(ssp, lp, plant, paths[("tde", 2)], paths[("truth", 2)], parameters(lp, plant, p, x0))
    t, log, _ = run_ssp(ssp, lp, plant, exo, p, x0)
    ref = sim.run(exo, p, x0)
    assert log.shape == ref.log.shape
    i = sim.loop.log.names.index("p_x")
    diff = np.max(np.abs(log[:, i] - ref.log[:, i]))
    assert 0 < diff < 0.05, diff   # the delay changes the flight, but only a little
