"""The hexa X through the whole pipeline, as a user brings it: in a copy of the project (tests/project.py),
`mbd codegen --airframe hexa_x` and `mbd fmu --airframe hexa_x` (six motor commands), then the motor-loss
hover cut short, flown by every registered law through CasADi, the generated C and the FMI 2.0 and 3.0
FMUs, and closed loop with the firmware on QEMU over MAVLink (`mbd hil`): the same bits everywhere. (The
PIL with the hexa: docs/airframes.md.)"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_same_bits
from project import copy_project

from mbd.core.cbuild import cache_dir
from mbd.models.controllers import CONTROLLERS
from mbd.sim.scenario import SCENARIO_DIR

BACKENDS = ("c", "fmi2", "fmi3")
SCENARIO = "hover_gusts_motor_loss"


def _mbd(root: Path, env, *args) -> subprocess.CompletedProcess:
    res = subprocess.run([sys.executable, "-m", "mbd", *args, "--airframe", "hexa_x"], cwd=root, env=env,
                         capture_output=True, text=True, timeout=1800)
    assert res.returncode == 0, (args, res.stderr[-3000:])
    return res


@pytest.fixture(scope="module")
def hexa(tmp_path_factory):
    root = tmp_path_factory.mktemp("hexa") / "project"
    env = {**os.environ, **copy_project(root, cache=cache_dir())}
    env.pop("MBD_AIRFRAME", None)
    path = root / SCENARIO_DIR.relative_to(SCENARIO_DIR.parents[1]) / f"{SCENARIO}.toml"
    text = path.read_text()
    data = tomllib.loads(text)
    assert data["duration_s"] == 30.0 and data["motor_fault"][0]["start_s"] == 10.0
    # the motor lost at 1 s, the flight 3 s long (the rest of the scenario as it is)
    text = (text.replace("duration_s = 30.0", "duration_s = 3.0").replace("start_s = 10.0", "start_s = 1.0")
            .replace("window_s = [0.0, 30.0]", "window_s = [0.0, 3.0]"))
    path.write_text(text)
    _mbd(root, env, "codegen")
    _mbd(root, env, "fmu")
    for b in ("casadi",) + BACKENDS:
        _mbd(root, env, "sil", "--scenario", SCENARIO, "--backend", b, "--no-plots", "--out", f"results/{b}")
    _mbd(root, env, "hil", "--scenario", SCENARIO, "--seconds", "1.5", "--no-plots", "--out", "results/hil")
    return root


def test_the_hexa_codegen_has_six_motor_commands(hexa):
    desc = json.loads((hexa / "generated" / "description.json").read_text())
    text = json.dumps(desc)
    assert all(f'"cmd_F_{i}"' in text for i in range(1, 7)) and '"cmd_F_7"' not in text


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_hexa_flies_the_motor_loss_with_the_same_bits_in_every_backend(hexa, backend):
    for law in CONTROLLERS:
        npz = f"{SCENARIO}_{law}.npz"
        with np.load(hexa / "results" / "casadi" / npz) as ref, np.load(hexa / "results" / backend / npz) as got:
            names = list(ref["names"])
            assert [n for n in names if n.startswith("cmd_F_")] == [f"cmd_F_{i}" for i in range(1, 7)]
            assert list(got["names"]) == names and json.loads(str(got["meta"]))["backend"] == backend
            assert_same_bits(got["log"], ref["log"], names, f"{law} {backend}")
            assert ref["log"][:, names.index("cmd_F_1")][-1] == 0.0       # the lost motor is commanded 0


def test_the_hexa_firmware_flies_the_motor_loss_over_mavlink_with_the_sils_bits(hexa):
    summary = json.loads((hexa / "results" / "hil" / "summary.json").read_text())
    flights = summary["flights"][SCENARIO]
    assert set(flights) == set(CONTROLLERS)
    for law, f in flights.items():
        assert f["vs_reference"]["bit_identical"] and f["link_counts_agree"], (law, f["vs_reference"])
        assert f["safety"]["commands_finite"] and f["safety"]["commands_in_range"], law
        with np.load(hexa / "results" / "hil" / f"{SCENARIO}_{law}.npz") as z:
            assert [n for n in z["names"] if n.startswith("cmd_F_")] == [f"cmd_F_{i}" for i in range(1, 7)]
