"""The registry is the only list of laws: the contract checked at registration, projects and their tables,
laws from an installed package (entry points), and what every command derives from the registry."""
from __future__ import annotations

import importlib
import re
from pathlib import Path

import casadi as ca
import pytest
from helpers import mbd, one_line_exit_2

from mbd.app.writers import plots, report
from mbd.core import paths
from mbd.core import project as project_file
from mbd.core.blocks import DiscreteBlock, Signal, Symbols
from mbd.core.errors import ModelError
from mbd.models.common import counter_state, nominal
from mbd.models.controllers import CONTROLLERS, SETPOINT, motor_commands, Law, check, registry, run_order
from mbd.models.paper import PARAMS

ROOT = Path(__file__).resolve().parents[1]
MOTOR_COMMANDS = motor_commands()
REQUIRED = MOTOR_COMMANDS + SETPOINT


def block(name: str, outputs, period_s: float = 0.0025, limit: bool = True) -> DiscreteBlock:
    """A small discrete block with these outputs (all zero), reading the measured attitude."""
    U = Symbols("u", (Signal("meas_q_w", "1"),))
    X = Symbols("x", (counter_state(),))
    params = nominal("F_max") if limit else ()
    P = Symbols("p", params)
    y = ca.vertcat(*[0 * U.vec[0] for _ in outputs])
    step = ca.Function(f"{name}_step", [X.vec, U.vec, P.vec], [X.vec + 1, y], ["x", "u", "p"], ["x_next", "y"])
    return DiscreteBlock(name, U.table, tuple(Signal(n, "1") for n in outputs), X.table, params, period_s=period_s,
                         step=step)


def law(*blocks, **kw) -> Law:
    return Law(kw.pop("name", "mine"), "a test law", tuple((lambda b=b: b) for b in blocks),
               kw.pop("gains", PARAMS / "gains_pid.toml"), source="models/mine.py", **kw)


def test_a_law_of_one_block_meeting_the_contract_registers():
    checked = check(law(block("only", REQUIRED + ("extra_signal",))))
    assert [b.name for b in checked.blocks()] == ["only"] and checked.motor == "only"


@pytest.mark.parametrize("missing", REQUIRED)
def test_a_law_lacking_a_required_signal_is_refused_naming_it(missing):
    """The motor commands (the vehicle's cmd_F_1..N) from the motor block, the attitude set-point as a
    quaternion and the collective thrust from any block: one line naming the law and the signal."""
    att = block("att", [s for s in MOTOR_COMMANDS if s != missing] + ["mix_sat"])
    pos = block("pos", [s for s in SETPOINT if s != missing], period_s=0.004, limit=False)
    with pytest.raises(ModelError) as exc:
        check(law(pos, att))
    msg = str(exc.value)
    assert f"'{missing}'" in msg and "law 'mine'" in msg and "models/mine.py" in msg and "\n" not in msg
    assert ("motor command" if missing in MOTOR_COMMANDS else "attitude set-point") in msg


def test_the_motor_commands_come_from_the_motor_block():
    """By default the last block commands the motors; ``motor_block`` names another, which must read F_max."""
    pos = block("pos", SETPOINT + MOTOR_COMMANDS, period_s=0.004, limit=False)
    att = block("att", ("mix_sat",))
    with pytest.raises(ModelError, match="the motor block 'att' lacks the motor command 'cmd_F_1'"):
        check(law(pos, att))
    with pytest.raises(ModelError, match="the motor block 'pos' has no model parameter 'F_max'"):
        check(law(pos, att, motor_block="pos"))
    assert check(law(block("pos", SETPOINT + MOTOR_COMMANDS, period_s=0.004), att, motor_block="pos")).motor == "pos"


@pytest.mark.parametrize("kw, message", [
    (dict(name="Bad-Name"), "not an allowed name"),
    (dict(name="plant"), "not an allowed name"),
    (dict(name="truth"), "not an allowed name"),
    (dict(motor_block="nope"), "motor_block 'nope' is not one of its blocks"),
    (dict(gains=Path("/no/such/gains.toml")), "gains file /no/such/gains.toml: not found"),
])
def test_bad_registrations_are_refused_with_one_line(kw, message):
    with pytest.raises(ModelError, match=re.escape(message)):
        check(law(block("only", REQUIRED), **kw))


def test_a_period_that_is_not_whole_ticks_repeated_blocks_and_empty_structs_are_refused():
    with pytest.raises(ModelError, match="not a whole number"):
        check(law(block("only", REQUIRED, period_s=0.0013)))
    with pytest.raises(ModelError, match="block names repeat"):
        check(law(block("a", SETPOINT, limit=False), block("a", MOTOR_COMMANDS)))
    with pytest.raises(ModelError, match="block 'pos' has no state or no parameter"):
        check(law(block("pos", SETPOINT, period_s=0.004, limit=False), block("att", MOTOR_COMMANDS)))


def test_this_repository_is_the_project_of_the_papers_laws_and_the_worked_example():
    proj = paths.project()
    assert proj.root == ROOT and proj.file == ROOT / "pyproject.toml"
    assert proj.models == ("mbd.models.paper", "mbd.models.indi")
    reg = registry()
    assert list(reg.laws)[:3] == ["tde", "pid", "indi"] and reg.baseline == "pid"
    assert run_order() == ("pid", "tde", *[k for k in CONTROLLERS if k not in ("pid", "tde")])
    assert run_order(["tde", "pid"]) == ("pid", "tde")      # the baseline first
    with pytest.raises(ModelError, match="--controller: unknown key 'nope'"):
        run_order(["nope"])


def _project(folder: Path, table: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "pyproject.toml").write_text("[tool.mbd]\n" + table)
    return folder


@pytest.mark.parametrize("table, message", [
    ('modles = ["mbd.models.paper"]\n', "unknown key 'modles' (nearest: models)"),
    ('models = ["models/none.py"]\n', "models: models/none.py: no such file"),
    ('models = "mbd.models.paper"\n', "models = 'mbd.models.paper'; allowed: a list"),
    ('vehicle = "nope.toml"\n', "vehicle = 'nope.toml': not found"),
    ('scenarios = "nope"\n', "scenarios = 'nope': not found"),
    ('baseline = 3\n', "baseline = 3; allowed: the name of a registered law"),
])
def test_a_bad_project_table_is_one_line_naming_the_file_and_key(tmp_path, table, message):
    proj = _project(tmp_path / "p", table)
    with pytest.raises(ModelError, match=re.escape(message)) as exc:
        project_file.load(proj)
    assert str(proj / "pyproject.toml") in str(exc.value)
    res = mbd("scenarios", "--project", str(proj))
    one_line_exit_2(res, message)


def test_the_project_is_found_from_a_subfolder_and_defaults_without_one(tmp_path):
    proj = _project(tmp_path / "p", 'models = ["mbd.models.paper"]\nbaseline = "tde"\n')
    (proj / "deep" / "er").mkdir(parents=True)
    found = project_file.find(proj / "deep" / "er")
    assert found.root == proj.resolve() and found.baseline == "tde"
    none = project_file.find(tmp_path / "elsewhere")
    assert none.file is None and none.models == ("mbd.models.paper",) and none.root == (tmp_path / "elsewhere")


def test_commands_run_in_the_project_of_the_current_folder_and_of_project(tmp_path):
    """No MBD_PROJECT: the folder a command runs in names the project; --project another; none: the defaults."""
    proj = _project(tmp_path / "p", 'models = ["mbd.models.paper"]\nbaseline = "tde"\n')
    env = {"MBD_PROJECT": ""}
    res = mbd("sil", "--help", cwd=proj, env=env)
    assert res.returncode == 0 and "laws (tde, pid)" in " ".join(res.stdout.split())
    bad = mbd("sil", "--project", str(tmp_path / "none"), "--scenario", "hover_gusts", env=env)
    one_line_exit_2(bad, "no pyproject.toml with a [tool.mbd] table", "mbd init")
    out = mbd("scenarios", cwd=tmp_path, env=env)       # no project: the defaults, the built-in scenarios
    assert out.returncode == 0 and "hover_gusts" in out.stdout


def test_a_project_law_lacking_its_set_point_is_refused_by_every_command(tmp_path):
    proj = _project(tmp_path / "p", 'models = ["mbd.models.paper", "models/bad.py"]\n')
    (proj / "models").mkdir()
    (proj / "models" / "bad.py").write_text(
        "from mbd.models.controllers import Law\nfrom mbd.models.paper import PARAMS\n"
        "from mbd.models.pid import pid_attitude, pid_position\n"
        "import dataclasses\n"
        "def position():\n"
        "    b = pid_position()\n"
        "    return dataclasses.replace(b, outputs=tuple(s if s.name != 'sp_q_x' else dataclasses.replace(s, name="
        "'sp_qx') for s in b.outputs))\n"
        "LAWS = (Law('bad', 'no sp_q_x', (position, pid_attitude), PARAMS / 'gains_pid.toml'),)\n")
    for args in (("sil", "--scenario", "hover_gusts"), ("codegen", "--no-build"), ("fmu",)):
        res = mbd(*args, "--project", str(proj), cwd=tmp_path)
        one_line_exit_2(res, "models/bad.py: law 'bad'", "'sp_q_x'")
    assert sorted(p.name for p in proj.iterdir()) == ["models", "pyproject.toml"]      # nothing written


def test_laws_come_from_an_installed_package_through_entry_points(tmp_path, monkeypatch):
    """A distribution on the path with an entry point in the group mbd.controllers (as `pip install` leaves it):
    its laws are registered beside the project's, drawn in a colour of their own, listed by the commands."""
    site = tmp_path / "site"
    (site / "lab_laws-0.1.dist-info").mkdir(parents=True)
    (site / "lab_laws-0.1.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: lab-laws\nVersion: 0.1\n")
    (site / "lab_laws-0.1.dist-info" / "entry_points.txt").write_text("[mbd.controllers]\nlab = lab_laws:LAWS\n")
    (site / "lab_laws.py").write_text(
        "from dataclasses import replace\nfrom mbd.models.indi import LAWS as I\n"
        "LAWS = (replace(I[0], name='lab_indi', label='a lab law', short='LAB', color=None, setpoint_color=None),)\n")
    monkeypatch.syspath_prepend(str(site))
    importlib.invalidate_caches()
    paths.forget()
    try:
        reg = registry()
        assert list(reg.laws)[-1] == "lab_indi" and reg.laws["lab_indi"].source == "entry point lab = lab_laws:LAWS"
        assert run_order()[-1] == "lab_indi" and reg.laws["lab_indi"].blocks()[1].name == "indi"
        colours = {k: plots.law_color(k) for k in CONTROLLERS}
        assert colours["lab_indi"] not in [c for k, c in colours.items() if k != "lab_indi"] and colours["pid"] == "tab:orange"
        assert plots.setpoint_style("lab_indi")["label"] == "LAB set-point"
        res = mbd("sil", "--help", env={"PYTHONPATH": str(site)})
        assert "lab_indi" in res.stdout
    finally:
        monkeypatch.undo()
        importlib.invalidate_caches()
        paths.forget()
    assert "lab_indi" not in CONTROLLERS


def test_the_table_compares_every_law_with_the_baseline_and_keeps_the_papers_columns():
    m = {"rmse_x": 0.1, "rmse_y": 0.2, "rmse_z": 0.3}
    summary = {"hover_gusts": {"pid": m, "tde": dict(m, rmse_x=0.05), "geo": dict(m, rmse_x=0.2)},
               "my_step": {"pid": m, "tde": m, "geo": dict(m, rmse_y=0.1)}}
    rows = report.table_rows(summary, ["pid", "tde", "geo"], "pid")
    md = report.markdown_table(rows, ["pid", "tde", "geo"], "pid").splitlines()
    assert md[0] == ("| experiment (paper) | metric | unit | PID paper | PID ours | proposed paper | proposed ours "
                     "| proposed better: ours | paper | geo ours | geo better: ours |")
    hover_x = next(r for r in rows if r["scenario"] == "hover_gusts" and r["metric"] == "rmse_x")
    assert (hover_x["better_ours_tde"], hover_x["better_ours_geo"], hover_x["paper_pid"]) == ("yes", "no", 0.1431)
    mine = [r for r in rows if r["scenario"] == "my_step"]
    assert [r["metric"] for r in mine] == ["rmse_x", "rmse_y", "rmse_z"]
    assert next(r for r in mine if r["metric"] == "rmse_y")["better_ours_geo"] == "yes"
    own = report.markdown_table(mine, ["pid", "geo"], "pid").splitlines()[0]
    assert own == "| experiment (paper) | metric | unit | PID ours | geo ours | geo better: ours |"


def test_no_command_or_generator_lists_the_papers_laws():
    """`git grep -nE '"(pid|tde)", *"(pid|tde)"' -- mbd codegen` finds nothing: the registry is the only list."""
    pattern = re.compile(r'"(pid|tde)", *"(pid|tde)"')
    hits = [f"{p.relative_to(ROOT)}:{i}" for folder in ("mbd", "codegen") for p in sorted((ROOT / folder).rglob("*"))
            if p.is_file() and p.suffix in (".py", ".j2", ".c", ".h")
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not hits, hits
