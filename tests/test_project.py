"""A project made by `mbd init`: what it holds, that every stage runs in it and writes only there, and the
back-to-back checks of each of its laws (its example law above all): CasADi = C = FMU, C float within its
tolerances. (tests/test_wheel.py runs every command of such a project from an installed wheel.)"""
from __future__ import annotations

import filecmp
import hashlib

import pytest
from helpers import c_equals_casadi, float_within_tolerance, mbd, one_line_exit_2

from mbd.app.init import EXAMPLE, run_init
from mbd.core import paths
from mbd.models.controllers import CONTROLLERS, registry

# the repository's own generated tree, as it was before the example project generated its own
SOURCE_TREE: dict[str, str] = {}


def _tree_digest(folder) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """A new project from `mbd init`, made the current one, with its generated tree (`mbd codegen`)."""
    from mbd.codegen.generate import run_codegen
    folder = tmp_path_factory.mktemp("example") / "my_project"
    run_init(folder, echo=lambda *a: None)
    mp = pytest.MonkeyPatch()
    mp.setenv(paths.ENV, str(folder))
    paths.forget()
    SOURCE_TREE.update(_tree_digest(paths.SOURCE_ROOT / "generated"))
    try:
        run_codegen(echo=lambda *a: None)
        yield folder
    finally:
        mp.undo()
        paths.forget()


def test_init_writes_a_small_working_project(example):
    law_file, gains, law = EXAMPLE
    files = sorted(str(p.relative_to(example)) for p in example.rglob("*") if p.is_file()
                   and p.relative_to(example).parts[0] not in ("generated", "build"))
    assert files == sorted([".gitignore", "README.md", "pyproject.toml", f"models/{law_file}",
                            f"models/params/{gains}", "models/params/vehicle.toml",
                            "models/scenarios/hover_step.toml", "models/campaigns/example.toml"])
    proj = paths.project()
    assert proj.root == example and proj.file == example / "pyproject.toml"
    assert proj.experiments == ("hover_step",) and proj.baseline == "pid"
    reg = registry()
    assert list(reg.laws)[:2] == ["tde", "pid"] and list(reg.laws)[-1] == law      # mbd.models.paper, then its own
    assert reg.laws[law].source == f"models/{law_file}"
    # the law is the project's own copy of the toolchain's example, registered from the project's file
    assert filecmp.cmp(example / "models" / law_file, paths.package_dir("mbd.models") / law_file, shallow=False)
    assert reg.laws[law].gains_file == example / "models" / "params" / gains
    assert (example / "generated" / law / f"{law}_f32.h").exists()
    assert (example / "build" / "cache").is_dir()
    assert SOURCE_TREE and _tree_digest(paths.SOURCE_ROOT / "generated") == SOURCE_TREE    # wrote only there


def test_the_example_law_reads_no_euler_angle(example):
    """The contract needs the set-point as a quaternion only: the law's attitude loop takes no Euler angle (the
    INDI feeds the set-point's Euler rates forward, sp_phid .. sp_psid, optional outputs of the position loop)."""
    from mbd.codegen.generate import committed
    law = EXAMPLE[2]
    d = committed().desc.controller(law)
    motor = d.step(CONTROLLERS[law].motor)
    names = [n for n, _ in motor.inputs]
    assert {"sp_q_w", "sp_q_x", "sp_q_y", "sp_q_z", "sp_thrust", "meas_q_w"} <= set(names)
    assert not {"sp_phi", "sp_theta", "sp_psi", "meas_phi", "meas_theta", "meas_psi"} & set(names)
    assert d.motor_outputs == ("cmd_F_1", "cmd_F_2", "cmd_F_3", "cmd_F_4")


def test_every_law_of_the_project_flies_back_to_back(example):
    """CasADi = generated C = FMU pair (FMI 2.0, our master) bit for bit, the float C within its tolerances."""
    from mbd.sim.scenario import load_scenario
    from mbd.sim.values import controller_values
    sc = load_scenario("hover_step")
    assert sc.path.parent == example / "models" / "scenarios"
    values = controller_values(tuple(CONTROLLERS))
    for law in CONTROLLERS:
        c_equals_casadi(sc, law, values[law])
        c_equals_casadi(sc, law, values[law], backend="fmi2")
        float_within_tolerance(sc, law, values[law])


def test_sil_in_the_project_writes_there_and_compares_with_its_baseline(example):
    from mbd.app.sil import run_sil
    doc = run_sil(echo=lambda *a: None)
    out = example / "results" / "sil"
    law = EXAMPLE[2]
    assert sorted(doc["experiments"]) == ["hover_step"] and doc["meta"]["controllers"] == ["pid", "tde", law]
    assert (out / f"hover_step_{law}.npz").exists() and (out / "plots" / "hover_step.png").exists()
    head = (out / "table.md").read_text().splitlines()[2]
    assert head.startswith("| experiment (paper) | metric | unit | PID ours |") and "INDI better: ours" in head
    m = doc["experiments"]["hover_step"][law]
    assert m["finite"] and not m["crashed"] and m["max_error"] < 2.0


def test_init_refuses_a_folder_that_is_not_empty(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "mine.txt").write_text("keep")
    one_line_exit_2(mbd("init", str(tmp_path / "full")), "exists and is not an empty folder")
    (tmp_path / "file").write_text("x")
    one_line_exit_2(mbd("init", str(tmp_path / "file")), "not an empty folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "full"]
    assert [p.name for p in (tmp_path / "full").iterdir()] == ["mine.txt"]
    res = mbd("init", str(tmp_path / "new"))
    assert res.returncode == 0 and (tmp_path / "new" / "pyproject.toml").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "full", "new"]     # no temporary left
