"""`mbd cosim` as a user runs it, on short experiments: in a copy of the project (tests/project.py) whose four
paper experiments are cut to a few seconds, the command flies them all through the FMI 2.0 FMUs and through
the SSP with fmpy.ssp (the FMI 3.0 master's flights: tests/test_fmu.py). Its flights are `mbd sil`'s of the same project bit for bit; its
summary, NPZ, table, plots, SSP files and ssp.json are written, readable by others, and the SSP files are
read back (zip, SSD, fmpy's SSP reader)."""
from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_same_bits
from project import copy_project

from mbd.core.cbuild import cache_dir
from mbd.models.controllers import CONTROLLERS
from mbd.sim.scenario import PAPER_EXPERIMENTS, SCENARIO_DIR

# the experiments cut short (seconds), each keeping what makes it that experiment: the crash recovery its
# shutdown at 5 s and the restart, the sweep a recovered and a failed shutdown (1.25 s hits the ground)
SHORT = {"hover_gusts": 2.0, "crash_recovery": 6.0, "spiral": 4.0, "motor_off_sweep": 5.0}
SWEEP = [0.5, 1.25]


def _toml(data: dict, prefix: str = "") -> str:
    """TOML text of a scenario document (tables, arrays of tables, scalars and lists of numbers)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)
    lines = [f"{k} = {value(v)}" for k, v in data.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict))]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{prefix}{k}]", _toml(v, f"{prefix}{k}.")]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for e in v:
                lines += ["", f"[[{prefix}{k}]]", _toml(e, f"{prefix}{k}.")]
    return "\n".join(lines).strip("\n") + "\n"


def _shorten(project: Path) -> None:
    folder = project / SCENARIO_DIR.relative_to(SCENARIO_DIR.parents[1])
    for name, seconds in SHORT.items():
        path = folder / f"{name}.toml"
        data = tomllib.loads(path.read_text())
        data["duration_s"] = seconds
        if "window_s" in data.get("metrics", {}):
            data["metrics"]["window_s"] = [0.0, seconds]
        if "sweep" in data:
            data["sweep"]["motor_off_s"] = SWEEP
        text = _toml(data)
        assert tomllib.loads(text) == data, name
        path.write_text(text)


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    """The short project, with `mbd cosim` and `mbd sil` run in it under umask 022."""
    root = tmp_path_factory.mktemp("cosim") / "project"
    env = {**os.environ, **copy_project(root, cache=cache_dir())}
    _shorten(root)
    runs = {}
    old = os.umask(0o022)
    try:
        for key, args in (("sil", ["sil", "--out", "results/sil"]), ("fmi2", ["cosim", "--out", "results/cosim"])):
            runs[key] = subprocess.run([sys.executable, "-m", "mbd", *args], cwd=root, env=env, capture_output=True,
                                       text=True, timeout=1200)
    finally:
        os.umask(old)
    return root, runs


def _flights():
    for name in PAPER_EXPERIMENTS:
        offs = [f"_off{v:g}" for v in SWEEP] if name == "motor_off_sweep" else [""]
        for ctrl in ("pid", "tde"):
            for off in offs:
                yield f"{name}_{ctrl}{off}.npz"


def test_mbd_cosim_flies_every_experiment_as_mbd_sil_bit_for_bit(project):
    root, runs = project
    fmi = "fmi2"
    for key in ("sil", fmi):
        assert runs[key].returncode == 0, (key, runs[key].stderr[-3000:])
    out = root / "results" / "cosim"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["meta"]["backend"] == fmi and summary["meta"]["complete"]
    assert set(summary["experiments"]) == set(PAPER_EXPERIMENTS)
    for npz in _flights():
        with np.load(out / npz) as co, np.load(root / "results" / "sil" / npz) as sil:
            assert list(co["names"]) == list(sil["names"]) and json.loads(str(co["meta"]))["backend"] == fmi
            names = list(sil["names"])
            z = sil["log"][:, names.index("p_z")]
            hit = np.nonzero(z <= 0.0)[0]        # at impact the generated controller refuses the accelerometer
            n = hit[0] if hit.size else len(z)
            assert n > 100 and (n == len(z) or "1.25" in npz), npz
            assert_same_bits(co["log"][:n], sil["log"][:n], names, npz)
            assert_same_bits(co["t"], sil["t"], None, f"{npz} t")
    assert (out / "table.md").read_text().startswith(f"# SIL results (truth plant, refined laws, {fmi} backend)")
    assert (out / "plots" / "hover_gusts.png").stat().st_size > 10_000


def test_mbd_cosim_writes_ssp_files_that_are_read_back(project):
    """The SSP of each controller's loop, as `mbd cosim` wrote it: a zip holding the SSD and both FMUs, the SSD
    read by fmpy's own SSP reader (two components, every connection between existing connectors), and the
    run's figures in ssp.json beside our master's for the same flight."""
    from fmpy.ssp.ssd import read_ssd

    root, runs = project
    assert runs["fmi2"].returncode == 0, runs["fmi2"].stderr[-3000:]
    out = root / "results" / "cosim"
    rows = json.loads((out / "ssp.json").read_text())
    master = json.loads((out / "summary.json").read_text())["experiments"]["hover_gusts"]
    assert set(rows) == set(CONTROLLERS)          # every registered law
    for ctrl, row in rows.items():
        assert row["master"] == master[ctrl] and row["ssp_wall_s"] > 0
        assert row["ssp"]["finite"] and abs(row["ssp"]["rmse_z"] - row["master"]["rmse_z"]) < 0.05
        ssp = out / f"hover_gusts_{ctrl}.ssp"
        with zipfile.ZipFile(ssp) as z:
            names = set(z.namelist())
            ssd = ET.fromstring(z.read("SystemStructure.ssd"))
            assert z.testzip() is None
        ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
        comps = {c.get("name"): c.get("source") for c in ssd.iterfind(".//ssd:Component", ns)}
        assert set(comps) == {"controller", "plant"} and set(comps.values()) <= names
        system = read_ssd(str(ssp)).system
        connectors = {(e.name, c.name) for e in system.elements for c in e.connectors} | \
                     {(None, c.name) for c in system.connectors}
        assert len(system.connections) >= 19
        for c in system.connections:
            assert (c.startElement, c.startConnector) in connectors and (c.endElement, c.endConnector) in connectors
        float_stop = float(ssd.find("ssd:DefaultExperiment", ns).get("stopTime"))
        assert float_stop == SHORT["hover_gusts"]


def test_cosim_outputs_and_their_ssp_files_are_readable_by_others(project):
    root, runs = project
    assert runs["fmi2"].returncode == 0
    out = root / "results" / "cosim"
    files = [out, *out.rglob("*")]
    assert any(p.suffix == ".ssp" for p in files) and any(p.suffix == ".npz" for p in files)
    for p in files:
        assert stat.S_IMODE(p.stat().st_mode) == (0o755 if p.is_dir() else 0o644), p
