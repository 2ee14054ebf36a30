"""Installed as a package, the toolchain works anywhere, and a project's own law is one file away.

One test, as a new user would go: build the wheel (PyPA build) from the sources, install it into a fresh
virtual environment outside the repository, `mbd init` an empty folder, and there run `mbd sil`, `codegen`,
`fmu`, `cosim`, `cross` and `pil`; then add a law (one Python file, its gains file, one line of the project
file) and run every stage again: the new law is in sil's table, summary.json and plots, in generated/, the
FMUs and the PIL report. Nothing under site-packages changes (its file listing, with sizes, before and after).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import missing_tool

ROOT = Path(__file__).resolve().parents[1]

NEW_LAW = '''"""A quaternion PD attitude loop (rotation-vector error, gyro damping, scaled by the nominal inertia),
paired with the PID position loop: the law a user adds to a project in one file."""
from pathlib import Path

import casadi as ca

from mbd.core.blocks import DiscreteBlock, Symbols, pack, vec3
from mbd.core.params import gain
from mbd.models.allocation import allocate
from mbd.models.common import (MEAS_ATT_QUAT, SETPOINT_QUAT, counter_state, motor_commands, nominal,
                               nominal_effectiveness, nominal_geometry)
from mbd.models.controllers import Law
from mbd.models.math3d import quat_conj, quat_mul, quat_normalised, rotation_vector
from mbd.models.pid import pid_position

PARAMS = (gain("kp", "1/s^2", 0.0, 5000.0, "attitude gain", (10.0, 800.0, "log")),
          gain("kd", "1/s", 0.0, 500.0, "rate gain", (1.0, 80.0, "log")))
PARAMS += nominal("Jxx", "Jyy", "Jzz", "F_max")
STATES = (counter_state(),)


def qpd_attitude():
    OUTPUTS = motor_commands() + vec3("att_err", "rad", "rotation vector of the attitude error")
    X, U, P = Symbols("x", STATES), Symbols("u", SETPOINT_QUAT + MEAS_ATT_QUAT), Symbols("p", PARAMS + nominal_geometry())
    q = quat_normalised(U.v("meas_q_w", "meas_q_x", "meas_q_y", "meas_q_z"))
    q_d = quat_normalised(U.v("sp_q_w", "sp_q_x", "sp_q_y", "sp_q_z"))
    e = rotation_vector(quat_mul(quat_conj(q), q_d))
    w = U.v("meas_gyro_x", "meas_gyro_y", "meas_gyro_z")
    tau = ca.vertcat(P["Jxx"], P["Jyy"], P["Jzz"]) * (P["kp"] * e - P["kd"] * w)
    F, _, _ = allocate(U["sp_thrust"], tau, nominal_effectiveness(P), P["F_max"])
    y = pack(OUTPUTS, {**{f"cmd_F_{i + 1}": F[i] for i in range(F.shape[0])},
                       "att_err_x": e[0], "att_err_y": e[1], "att_err_z": e[2]}, "qpd outputs")
    x_next = pack(STATES, {"k": X["k"] + 1}, "qpd states")
    step = ca.Function("qpd_att_step", [X.vec, U.vec, P.vec], [x_next, y], ["x", "u", "p"], ["x_next", "y"])
    return DiscreteBlock("qpd_att", U.table, OUTPUTS, STATES, P.table, "quaternion PD", period_s=0.0025, step=step)


LAWS = (Law("quat_pd", "PID position + quaternion PD attitude", (pid_position, qpd_attitude),
            Path(__file__).resolve().parent / "params" / "gains_quat_pd.toml"),)
'''
NEW_GAINS = '''
[qpd_att.kp]
value = 150.0
unit = "1/s^2"
source = "hand"

[qpd_att.kd]
value = 20.0
unit = "1/s"
source = "hand"
'''


def _run(cmd, cwd, env, timeout=1800):
    res = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{' '.join(map(str, cmd))} (exit {res.returncode}):\n{res.stdout[-3000:]}\n" \
                                f"{res.stderr[-3000:]}"
    return res


def _sources(dst: Path) -> Path:
    """The repository's sources (the files git tracks or would track; without git: the tree less outputs)
    copied to ``dst``: a clean tree, as a user's clone is."""
    try:
        files = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                               capture_output=True, check=True).stdout.decode().split("\0")
    except (OSError, subprocess.CalledProcessError):
        files = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file() and not
                 set(p.relative_to(ROOT).parts[:1]) & {".venv", "build", "results", ".git"}]
    for f in filter(None, files):
        if (ROOT / f).is_file():
            (dst / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, dst / f)
    return dst


def _listing(site: Path) -> dict[str, int]:
    return {str(p.relative_to(site)): p.stat().st_size for p in site.rglob("*") if p.is_file()}


def _stages(mbd, proj, env, new_law=None):
    """Every stage in the project; with ``new_law`` the flights and the target runs of that law only."""
    only = ["--controller", new_law] if new_law else []
    for args in (["sil"], ["codegen"], ["fmu"], ["cosim", *only], ["cross"], ["pil", *only]):
        _run([mbd, *args], proj, env)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(the venv's mbd, its site-packages, the environment for it) with the wheel built from the sources."""
    tmp = tmp_path_factory.mktemp("wheel")
    env = {k: v for k, v in os.environ.items()
           if k not in ("MBD_PROJECT", "MBD_CACHE_DIR", "PYTHONPATH", "VIRTUAL_ENV")}
    src = _sources(tmp / "src")
    _run([sys.executable, "-m", "build", "--wheel", "--outdir", tmp / "dist", src], tmp, env)
    (wheel,) = (tmp / "dist").glob("mbd_multirotor-*.whl")
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", venv], tmp, env)
    _run([venv / "bin" / "python", "-m", "pip", "install", "--quiet", wheel], tmp, env)
    site = Path(_run([venv / "bin" / "python", "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     tmp, env).stdout.strip())
    where = _run([venv / "bin" / "python", "-c", "import mbd.models.paper as m; print(m.__file__)"], tmp, env)
    assert Path(where.stdout.strip()).is_relative_to(site), where.stdout      # the wheel's, not the repository's
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return venv / "bin" / "mbd", site, env, tmp


def test_the_wheel_runs_every_stage_in_a_new_project_and_takes_a_new_law(installed):
    from mbd.codegen.firmware.toolchain import missing_packages
    if missing_packages():
        missing_tool(f"`mbd cross` / `mbd pil` need {', '.join(missing_packages())}")
    mbd, site, env, tmp = installed
    before = _listing(site)
    proj = tmp / "my_project"
    proj.mkdir()
    _run([mbd, "init", proj], tmp, env)
    _stages(mbd, proj, env)
    summary = json.loads((proj / "results" / "sil" / "summary.json").read_text())
    laws = summary["meta"]["controllers"]
    assert laws[0] == "pid" and len(laws) >= 3 and (proj / "build" / "pil" / "REPORT.md").exists()
    first_plot = (proj / "results" / "sil" / "plots" / "hover_step.png").read_bytes()

    # a law of one's own: one Python file, its gains file, one line of the project file
    (proj / "models" / "quat_pd.py").write_text(NEW_LAW)
    gains = proj / "models" / "params"
    pos = [b for b in (gains / "gains_indi.toml").read_text().split("\n\n") if b.startswith("[pid_pos.")]
    assert pos          # the position loop's gains: the PID baseline's, as the example law has them
    (gains / "gains_quat_pd.toml").write_text("\n\n".join(pos) + "\n" + NEW_GAINS)
    table = (proj / "pyproject.toml").read_text().splitlines()
    edited = [line.replace('"]', '", "models/quat_pd.py"]') if line.startswith("models = ") else line
              for line in table]
    assert sum(a != b for a, b in zip(table, edited)) == 1
    (proj / "pyproject.toml").write_text("\n".join(edited) + "\n")
    _stages(mbd, proj, env, "quat_pd")

    summary = json.loads((proj / "results" / "sil" / "summary.json").read_text())
    assert summary["meta"]["controllers"] == [*laws, "quat_pd"]
    m = summary["experiments"]["hover_step"]["quat_pd"]
    assert m["finite"] and not m["crashed"]
    assert "quat_pd" in summary["meta"]["plots"]["hover_step.png"]
    assert (proj / "results" / "sil" / "plots" / "hover_step.png").read_bytes() != first_plot
    assert "QUAT_PD ours" in (proj / "results" / "sil" / "table.md").read_text()
    assert any("better_ours_quat_pd" in r for r in summary["table"])
    desc = json.loads((proj / "generated" / "description.json").read_text())
    assert {"quat_pd", "quat_pd_f32"} <= set(desc["controllers"])
    assert (proj / "generated" / "quat_pd" / "quat_pd.h").exists()
    assert {f"mbd_quat_pd_fmi{v}.fmu" for v in (2, 3)} <= {p.name for p in (proj / "build" / "fmu").iterdir()}
    assert (proj / "results" / "cosim" / "hover_step_quat_pd.npz").exists()
    assert (proj / "build" / "cross" / "libquat_pd_f32.a").exists()
    pil = json.loads((proj / "build" / "pil" / "report.json").read_text())
    assert list(pil["controllers"]) == ["quat_pd"]
    assert "## quat_pd_f32" in (proj / "build" / "pil" / "REPORT.md").read_text()
    assert _listing(site) == before, "the installed package changed"
    assert not (ROOT / "generated" / "quat_pd").exists()
