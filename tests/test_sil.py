"""`make sil` end to end: experiments, the table beside the paper's, outputs."""
import json
import subprocess
import sys

import numpy as np
import pytest

from mbd.app.sil import run_sil
from mbd.app.writers.report import compare
from mbd.models.controllers import CONTROLLERS
from mbd.models.paper_results import HIGHER_IS_BETTER, NOT_RANKED, ROWS
from mbd.sim.scenario import PAPER_EXPERIMENTS


@pytest.fixture(scope="module")
def sil_out(sil_paper):
    return sil_paper     # `make sil` once per session (conftest), shared with the ULog tests


def test_summary_has_every_experiment_and_controller(sil_out):
    out, doc = sil_out
    data = json.loads((out / "summary.json").read_text())
    for name in PAPER_EXPERIMENTS:
        assert set(data["experiments"][name]) == set(CONTROLLERS)
    assert data["meta"]["variant"] == "refined" and data["meta"]["baseline"] == "pid"
    assert data["meta"]["controllers"][0] == "pid"        # the baseline flies and reports first
    run = data["meta"]["run_info"]                        # who made it, where and when (the docs show it)
    assert run["date"].startswith("20") and run["machine"] and run["commit"]


def test_table_has_a_row_for_each_paper_figure(sil_out):
    out, doc = sil_out
    keys = {(r["experiment"], r["metric"]) for r in doc["table"]}
    for _, experiment, metric, *_ in ROWS:
        assert (experiment, metric) in keys
    for r in doc["table"]:   # each verdict follows from the two figures in its row
        a, b = r["ours_pid"], r["ours_tde"]
        if r["metric"] in NOT_RANKED:
            assert r["better_ours_tde"] == "-"
        elif isinstance(a, float) and isinstance(b, float) and a != b:
            better = b > a if r["metric"] in HIGHER_IS_BETTER else b < a
            assert r["better_ours_tde"] == ("yes" if better else "no"), r
    md = (out / "table.md").read_text()
    assert "HIL crash recovery (4.1.2)" in md and "Motor-off sweep" in md


def test_outputs_are_written(sil_out):
    out, _ = sil_out
    for name in ("hover_gusts", "crash_recovery", "spiral", "motor_off_sweep", "spiral_path"):
        png = out / "plots" / f"{name}.png"
        assert png.stat().st_size > 10_000
    npz = np.load(out / "spiral_tde.npz")
    names = list(npz["names"])
    assert npz["log"].shape == (len(npz["t"]), len(names))
    assert npz["t"][-1] == pytest.approx(100.0 - 0.0025)
    assert not list(out.parent.glob(".results.*")), "temporary folders left behind"


def test_every_flight_stays_finite_and_hover_holds(sil_out):
    _, doc = sil_out
    exp = doc["experiments"]
    for ctrl in ("pid", "tde"):
        assert exp["hover_gusts"][ctrl]["finite"]
        assert exp["hover_gusts"][ctrl]["max_error"] < 1.0
        assert exp["crash_recovery"][ctrl]["recovered"]
        # 0.5 s of free fall gives 4.9 m/s; the motors spin down and up with their lag
        assert 4.0 < exp["crash_recovery"][ctrl]["peak_down_speed"] < 6.0


def test_sweep_finds_the_limit_of_recovery(sil_out):
    _, doc = sil_out
    for ctrl in ("pid", "tde"):
        sweep = doc["experiments"]["motor_off_sweep"][ctrl]
        runs = sweep["runs"]
        assert runs["0.25"]["recovered"]
        # from 5 m, 1.25 s of free fall (7.7 m) cannot be survived
        assert not runs["1.25"]["recovered"] and runs["1.25"]["ground_contact"]
        assert 0.25 <= sweep["longest_recovered_off_s"] < 1.25


def test_cli_help_documents_the_choices():
    res = subprocess.run([sys.executable, "-m", "mbd", "sil", "--help"], capture_output=True, text=True, check=True)
    for word in ("--scenario", "--controller", "--plant", "--variant", "--seed", "--out", "literal", "euler"):
        assert word in res.stdout


def test_compare_ranks_lower_and_higher_is_better_and_a_kept_track():
    assert compare(0.2, 0.1, "rmse_x") == "yes" and compare(0.1, 0.2, "rmse_x") == "no"
    assert compare(0.1, 0.1, "rmse_x") == "tie"
    assert compare(1.0, 2.0, "longest_recovered_off_s") == "yes"
    assert compare(50.0, None, "track_loss_s") == "yes" and compare(None, 50.0, "track_loss_s") == "no"
    assert compare(None, 0.1, "rmse_x") == "n/a"


@pytest.mark.parametrize("setting, names", [
    ("fpid_tde.no_such_gain=1", ("'fpid_tde.no_such_gain'",)),
    ("fpid_tdee.m_bar=0.5", ("'fpid_tdee.m_bar'", "fpid_tde.m_bar")),
    ("m_bar=0.5", ("'m_bar'", "fpid_tde.m_bar")),
    ("fntsm_tde.att_form=1.5", ("att_form", "euler_axis (0) | euler_vector (1) | body_rates (2)")),
    ("fpid_tde.mem_mode=0.5", ("mem_mode", "requested (0) | measured_axis (1)")),
    ("fpid_tde.F_max=6", ("nominal-model value", "nominal.F_max")),
    ("truth.mass=1", ("'truth.mass'", "truth.m")),
])
def test_cli_bad_setting_exits_2_with_one_line_and_no_output(tmp_path, setting, names):
    out = tmp_path / "o"
    res = subprocess.run([sys.executable, "-m", "mbd", "sil", "--scenario", "hover_gusts", "--out", str(out),
                          "--set", setting], capture_output=True, text=True)
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    for n in names:
        assert n in res.stderr, res.stderr
    assert not out.exists() and not list(tmp_path.iterdir())


def test_literal_variant_runs_and_differs(tmp_path):
    kw = dict(scenarios=("crash_recovery",), controllers=("tde",), make_plots=False, echo=lambda *a: None)
    a = run_sil(out=tmp_path / "a", variant="refined", **kw)
    b = run_sil(out=tmp_path / "b", variant="literal", **kw)
    assert a["experiments"]["crash_recovery"]["tde"] != b["experiments"]["crash_recovery"]["tde"]
    assert b["meta"]["variant"] == "literal"


def test_euler_plant_option_flies(tmp_path):
    doc = run_sil(scenarios=("hover_gusts",), plant="euler", out=tmp_path / "e", make_plots=False,
                  echo=lambda *a: None)
    for ctrl in ("pid", "tde"):
        assert doc["experiments"]["hover_gusts"][ctrl]["max_error"] < 1.0
