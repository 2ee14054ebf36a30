"""FMUs (FMI 2.0 and 3.0 Co-Simulation) of the controllers and the plant: valid, complete,
co-simulated equal to the simulation, rebuilt from sources, and robust to misuse."""
from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import max_rel_diff, until_ground_contact
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from mbd.fmu import FMU_MODELS, build_fmus
from mbd.runner import scenario_vehicle, simulator
from mbd.scenario import load_scenario, signals
from mbd.simulate import load_gains, load_vehicle

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_fmus(tmp_path_factory.mktemp("fmu"), echo=lambda *a: None)


def test_six_fmus_are_built(fmus):
    assert sorted(p.name for p in fmus.values()) == sorted(
        f"mbd_{k}_fmi{v}.fmu" for k in FMU_MODELS for v in (2, 3))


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
        if version == 3:
            assert "sources/buildDescription.xml" in names
        md = read_model_description(str(path))
        assert md.coSimulation.modelIdentifier == f"mbd_{key}"
        units = {v.name: v.unit for v in md.modelVariables}
        if key == "tde":
            assert units["meas_gyro_x"] == "rad/s" and units["cmd_F_1"] == "N"
            kp = next(v for v in md.modelVariables if v.name == "fpid_tde.KP_xy")
            assert kp.causality == "parameter" and kp.variability == "tunable" and kp.unit == "1/s"
            flag = next(v for v in md.modelVariables if v.name == "fpid_tde.mem_mode")
            assert flag.variability == "fixed"
        if key == "truth":
            assert units["p_z"] == "m" and units["gust_x"] == "N"
        vrs = [v.valueReference for v in md.modelVariables]
        assert vrs == list(range(len(vrs)))


def _flights():
    out = [(load_scenario("hover_gusts"), 10.0), (load_scenario("crash_recovery"), None),
           (load_scenario("spiral"), 20.0)]
    sweep = load_scenario("motor_off_sweep")
    out += [(sweep.with_fault_duration(0.5), None), (sweep.with_fault_duration(1.0), None)]
    return out


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("controller", ["tde", "pid"])
def test_cosimulation_reproduces_the_simulation(controller, version):
    """Our master with the two FMUs computes the SIL flights bit for bit (checked to 1e-9 relative;
    the 1 s shutdown up to its ground impact, where the controller refuses the accelerometer by design)."""
    vehicle, gains = load_vehicle(), load_gains(controller)
    ref, co = simulator("truth", controller), simulator("truth", controller, f"fmi{version}")
    for sc, seconds in _flights():
        veh = scenario_vehicle(sc, vehicle)
        exo = signals(sc, ref.loop.exo.names, ref.loop.dt)
        if seconds:
            exo = exo[:round(seconds / ref.loop.dt)]
        p = ref.param_vector(veh, gains)
        x0 = ref.initial_state(veh, sc.start_position, sc.start_yaw)
        ra = ref.run(exo, p, x0)
        a, b = until_ground_contact(ra, ra.log, co.run(exo, p, x0).log)
        rel, worst = max_rel_diff(a, b)
        assert rel <= 1e-9, (sc.name, ref.loop.log.names[worst], rel)


@pytest.mark.parametrize("version", [2, 3])
def test_source_only_fmus_rebuilt_by_fmpy_simulate_the_same(fmus, tmp_path, version):
    if not shutil.which("cmake"):
        pytest.skip("fmpy compile needs cmake (apt-get install cmake)")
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
    from mbd.cosim import run_master
    sim = simulator("truth", "tde")
    sc = load_scenario("crash_recovery")
    veh = scenario_vehicle(sc, load_vehicle())
    exo = signals(sc, sim.loop.exo.names, sim.loop.dt)[:14000]
    p, x0 = sim.param_vector(veh, load_gains("tde")), sim.initial_state(veh, sc.start_position)
    log, _, _ = run_master(sim.loop, rebuilt["tde"], rebuilt["truth"], version, exo, p, x0)
    assert max_rel_diff(sim.run(exo, p, x0).log, log)[0] <= 1e-9


@pytest.mark.parametrize("version", [2, 3])
def test_misuse_is_answered_with_an_error_and_a_message(fmus, tmp_path, version):
    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    path = fmus[("tde", version)]
    md = read_model_description(str(path))
    unzip = extract(str(path), str(tmp_path / "u"))
    messages = []

    def logger(*args):
        messages.append(args)
    cls = FMU2Slave if version == 2 else FMU3Slave
    fmu = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier="mbd_tde", instanceName="misuse")
    fmu.instantiate(loggingOn=True, logMessage=logger) if version == 3 else fmu.instantiate(loggingOn=True)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    if version == 2:
        setr, getr = fmu.setReal, fmu.getReal
    else:
        setr, getr = fmu.setFloat64, fmu.getFloat64
    with pytest.raises(FMICallException):
        getr([len(md.modelVariables) + 3])                     # unknown value reference
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 0.0005)                                 # before initialization
    with pytest.raises(FMICallException):
        setr([vr["meas_pos_x"]], [float("nan")])               # NaN input
    with pytest.raises(FMICallException):
        setr([vr["cmd_F_1"]], [1.0])                           # an output
    if version == 3:
        vals = (ctypes.c_double * 1)(0.0)
        refs = (ctypes.c_uint32 * 2)(vr["meas_pos_x"], vr["meas_pos_y"])
        with pytest.raises(FMICallException):                 # wrong number of values
            fmu.fmi3SetFloat64(fmu.component, refs, 2, vals, 1)
    if version == 2:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    else:
        fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        setr([vr["fpid_tde.mem_mode"]], [0.0])                 # fixed parameter after initialization
    setr([vr["fpid_tde.KP_xy"]], [3.0])                        # tunable: accepted
    assert getr([vr["fpid_tde.KP_xy"]])[0] == 3.0
    fmu.doStep(0.0, 0.0005)
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    if version == 3:  # every refused call above was explained through the importer's callback
        text = " ".join(str(m) for m in messages)
        for expected in ("unknown value reference", "not allowed in state", "not finite", "not settable",
                         "1 values for 2 value references", "fixed parameter"):
            assert expected in text, expected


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
    assert calls > 50_000 and n_fail == 0 and n_pass >= 16
    print(f"{key} FMI {version}: {res.stdout.strip()}")


def test_ssp_runs_the_loop_with_one_step_of_delay(tmp_path):
    """fmpy.ssp's Jacobi master: same system, 0.5 ms delay each way; figures close, not equal."""
    from mbd.cosim import run_ssp, ssp_parameters, write_ssp
    sim = simulator("truth", "tde")
    sc = load_scenario("hover_gusts")
    veh = scenario_vehicle(sc, load_vehicle())
    exo = signals(sc, sim.loop.exo.names, sim.loop.dt)[:4000]
    p, x0 = sim.param_vector(veh, load_gains("tde")), sim.initial_state(veh, sc.start_position)
    paths = build_fmus(tmp_path, versions=(2,), keys=("tde", "truth"), echo=lambda *a: None)
    ssp = tmp_path / "loop.ssp"
    write_ssp(ssp, paths[("tde", 2)], paths[("truth", 2)], sim.loop, ssp_parameters(sim.loop, p, x0))
    t, log, _ = run_ssp(ssp, sim.loop, exo, p, x0)
    ref = sim.run(exo, p, x0)
    assert log.shape == ref.log.shape
    i = sim.loop.log.names.index("p_x")
    diff = np.max(np.abs(log[:, i] - ref.log[:, i]))
    assert 0 < diff < 0.05, diff   # the delay changes the flight, but only a little
