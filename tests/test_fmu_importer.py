"""The FMI 2.0 FMUs in an importer that shares no code with fmpy: tests/c/fmi2_importer.c loads each binary with
dlopen and calls the FMI 2.0 functions by their standard names. The FMUs are unzipped with zipfile and their
value references read from modelDescription.xml with ElementTree (no fmpy on the runtime path). The closed loop
flown that way equals our master (fmpy) and the SIL bit for bit.

Why not FMI++ or OMSimulator: `pip install fmipp` (2.1.0, an sdist) needs swig, Boost and SUNDIALS headers from
the system and compiles for minutes, and OMSimulator's PyPI package installs no simulator offline; see the
docs (docs/guides/fmu.md)."""
from __future__ import annotations

import platform
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_same_bits, missing_tool, until_ground_contact

from mbd import backends
from mbd.codegen.fmu.build import build_fmus
from mbd.codegen.generate import committed
from mbd.models.controllers import CONTROLLERS
from mbd.sim.flights import simulator
from mbd.sim.rollout import CASADI
from mbd.sim.scenario import load_scenario
from mbd.sim.signals import signals
from mbd.sim.values import controller_values, flight_values

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def importer(tmp_path_factory):
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        missing_tool("the FMI 2.0 importer loads binaries/linux64: Linux on x86_64 only")
    tmp = tmp_path_factory.mktemp("importer")
    exe = tmp / "fmi2_importer"
    cc = shutil.which("cc") or shutil.which("gcc")
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", str(ROOT / "tests" / "c" / "fmi2_importer.c"),
                    "-ldl", "-o", str(exe)], check=True, capture_output=True, text=True)
    fmus = build_fmus(tmp / "fmu", versions=(2,), echo=lambda *a: None)       # every registered law, the plant
    return exe, fmus, tmp


def _unpack(fmu: Path, where: Path):
    """(binary, modelIdentifier, guid, resource URI, name -> value reference) of an FMI 2.0 FMU."""
    with zipfile.ZipFile(fmu) as z:
        z.extractall(where)
    md = ET.parse(where / "modelDescription.xml").getroot()
    assert md.get("fmiVersion") == "2.0"
    ident = md.find("CoSimulation").get("modelIdentifier")
    vr = {v.get("name"): int(v.get("valueReference")) for v in md.iter("ScalarVariable")}
    return where / "binaries" / "linux64" / f"{ident}.so", ident, md.get("guid"), (where / "resources").as_uri() + "/", vr


def _fly(importer, controller: str, sc, seconds=None):
    exe, fmus, tmp = importer
    vals = flight_values(controller_values((controller,))[controller], sc)
    sim = simulator("truth", controller, CASADI, vals)
    exo = signals(sc, sim.loop.exo.names, sim.loop.dt)
    if seconds:
        exo = exo[:round(seconds / sim.loop.dt)]
    p, x0 = sim.param_vector(vals), sim.initial_state(vals, sc.start_position, sc.start_yaw)
    desc = committed().desc
    plant = desc.plant("truth")
    lay = desc.loop("truth", controller).layout
    work = tmp / f"{controller}_{sc.name}"
    c_so, c_id, c_guid, c_uri, c_vr = _unpack(fmus[(controller, 2)], work / "controller")
    p_so, p_id, p_guid, p_uri, p_vr = _unpack(fmus[("truth", 2)], work / "plant")
    states, outputs = [s.name for s in plant.states], [s.name for s in plant.outputs]
    n_pp = sum(1 for n in lay.params.names if n.startswith("truth."))
    plant_params = [(p_vr[n.split(".", 1)[1]], v) for n, v in zip(lay.params.names[:n_pp], p[:n_pp])]
    plant_params += [(p_vr[f"init_{s}"], v) for s, v in zip(states, x0[:len(states)])]
    ctrl_params = [(c_vr[n], v) for n, v in zip(lay.params.names[n_pp:], p[n_pp:])]
    exo_names, ctrl_out = list(lay.exo.names), list(lay.ctrl_outputs)
    lists = {
        "plant_exo": [(p_vr[n], exo_names.index(n)) for n, src in lay.plant_inputs if src == "exo"],
        "ctrl_exo": [(c_vr[n], exo_names.index(n)) for n, src in lay.ctrl_inputs if src == "exo"],
        "plant_sens": [(p_vr[n], 0) for n in outputs],
        "ctrl_sens": [(c_vr[n], outputs.index(n)) for n, src in lay.ctrl_inputs if src == "plant"],
        "ctrl_out": [(c_vr[n], 0) for n in ctrl_out],
        "plant_cmd": [(p_vr[n], ctrl_out.index(n)) for n, src in lay.plant_inputs if src == "controller"],
        "plant_state": [(p_vr[n], 0) for n in states],
    }
    script = [f"ticks {exo.shape[0]}", f"dt {lay.schedule.tick_s.hex()}", f"log_every {lay.log_every}",
              f"fmu controller {c_so} {c_id} {c_guid} {c_uri}", f"fmu plant {p_so} {p_id} {p_guid} {p_uri}"]
    for who, params in (("controller", ctrl_params), ("plant", plant_params)):
        script.append(f"params {who} {len(params)} " + " ".join(f"{r} {float(v).hex()}" for r, v in params))
    for name, items in lists.items():
        script.append(f"list {name} {len(items)} " + " ".join(f"{r} {i}" for r, i in items))
    (work / "script.txt").write_text("\n".join(script) + "\n")
    np.ascontiguousarray(exo, dtype=np.float64).tofile(work / "inputs.f64")
    r = subprocess.run([str(exe), str(work / "script.txt"), str(work / "inputs.f64"), str(work / "log.f64")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and "status ok" in r.stdout, r.stderr[-2000:]
    n_rows = -(-exo.shape[0] // lay.log_every)
    log = np.fromfile(work / "log.f64").reshape(n_rows, len(lay.log))
    return sim, exo, p, x0, log


@pytest.mark.parametrize("controller", tuple(CONTROLLERS))     # every registered law
def test_an_importer_sharing_no_code_with_fmpy_flies_the_sil_bit_for_bit(importer, controller):
    """The crash recovery (motors off and on again) and the start of the spiral through dlopen and the FMI 2.0
    C API only: every logged signal the same bits as the SIL, as with our fmpy-based master."""
    for sc, seconds in ((load_scenario("crash_recovery"), None), (load_scenario("spiral"), 10.0)):
        sim, exo, p, x0, log = _fly(importer, controller, sc, seconds)
        ref = sim.run(exo, p, x0)
        a, b = until_ground_contact(ref, ref.log, log)
        assert a.shape[0] == ref.log.shape[0]      # no ground contact on these flights: every sample compared
        assert_same_bits(a, b, sim.loop.log.names, sc.name)


def test_the_importer_and_our_master_agree_bit_for_bit(importer):
    sc = load_scenario("hover_gusts")
    sim, exo, p, x0, log = _fly(importer, "tde", sc, 2.0)
    co = simulator("truth", "tde", backends.get("fmi2"), flight_values(controller_values(("tde",))["tde"], sc))
    assert_same_bits(log, co.run(exo, p, x0).log, sim.loop.log.names, "importer vs our master")


def test_the_importer_refuses_what_is_wrong(importer, tmp_path):
    """It is a real check: a wrong GUID is refused by the FMU (fmi2Instantiate returns NULL) and the importer
    names the failed call."""
    exe, fmus, _ = importer
    so, ident, guid, uri, _ = _unpack(fmus[("tde", 2)], tmp_path / "c")
    (tmp_path / "s.txt").write_text(f"ticks 1\ndt 0x1p-11\nfmu controller {so} {ident} {{not-the-guid}} {uri}\n")
    (tmp_path / "in.f64").write_bytes(b"\0" * 8)
    r = subprocess.run([str(exe), str(tmp_path / "s.txt"), str(tmp_path / "in.f64"), str(tmp_path / "o.f64")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "fmi2Instantiate returned NULL" in r.stderr
