"""The figures of `make sil`: set-points beside the true attitude, the proposed law's inside, the spiral's
tracking error, and a caption naming scenario, controller, variant and seed on every figure."""
from __future__ import annotations

import pytest

from mbd.app.writers import plots
from mbd.sim.flights import fly
from mbd.sim.scenario import load_scenario
from mbd.sim.values import controller_values


@pytest.fixture(scope="module")
def crash():
    sc = load_scenario("crash_recovery")
    values = controller_values(("pid", "tde"))
    runs = {}
    for c in ("pid", "tde"):
        runs[c] = fly(sc, c, values[c])
        runs[c].meta["variant"] = "refined"
    return sc, runs


@pytest.fixture
def drawn(monkeypatch):
    """The figures drawn instead of saved: path name -> figure."""
    figs = {}
    monkeypatch.setattr(plots, "_save", lambda fig, path: figs.__setitem__(path.name, fig))
    yield figs
    for fig in figs.values():
        plots.plt.close(fig)


def _caption(fig):
    (cap,) = [t.get_text() for t in fig.texts if t.get_text().startswith("scenario ")]
    return cap


def test_every_figure_of_make_sil_is_written(sil_paper):
    out, _ = sil_paper
    for name in ("hover_gusts", "crash_recovery", "spiral", "motor_off_sweep", "spiral_path", "spiral_error",
                 "hover_gusts_tde_law", "crash_recovery_tde_law", "spiral_tde_law"):
        assert (out / "plots" / f"{name}.png").stat().st_size > 10_000, name
    assert not (out / "plots" / "crash_recovery_pid_law.png").exists()   # PID has no TDE estimates


def test_attitude_panels_draw_each_controllers_set_point_and_a_caption(crash, drawn, tmp_path):
    sc, runs = crash
    paths = plots.experiment_figures(sc, runs, tmp_path)
    assert [p.name for p in paths] == ["crash_recovery.png", "crash_recovery_tde_law.png"]
    fig = drawn["crash_recovery.png"]
    att = fig.axes[3:6]
    for ax in att:
        labels = [ln.get_label() for ln in ax.get_lines()]
        assert {"cascaded PID", "PID set-point", "FPID-TDE + FNTSM-TDE", "TDE set-point"} <= set(labels)
    # the drawn set-point is the controller's own (roll, in degrees)
    line = next(ln for ln in att[0].get_lines() if ln.get_label() == "TDE set-point")
    assert line.get_ydata() == pytest.approx(runs["tde"]["sp_phi"] * 57.29577951308232)
    cap = _caption(fig)
    for word in ("scenario crash_recovery", "cascaded PID", "FPID-TDE + FNTSM-TDE", "variant refined", "seed 12"):
        assert word in cap
    law = drawn["crash_recovery_tde_law.png"]
    assert "controller(s): FPID-TDE + FNTSM-TDE |" in _caption(law)
    ylabels = " ".join(ax.get_ylabel() for ax in law.axes)
    assert "TDE estimate" in ylabels and "mixer saturation" in ylabels and "surface" in ylabels
    sat_share = 100 * float(runs["tde"]["mix_sat"].mean())
    assert f"{sat_share:.1f} %" in law.axes[3].get_title()


def test_spiral_gets_its_tracking_error_over_time(drawn, tmp_path):
    sc = load_scenario("spiral")
    values = controller_values(("pid", "tde"))
    runs = {c: fly(sc, c, values[c]) for c in ("pid", "tde")}
    names = [p.name for p in plots.experiment_figures(sc, runs, tmp_path)]
    assert "spiral_error.png" in names and "spiral_path.png" in names
    fig = drawn["spiral_error.png"]
    horiz, vert = fig.axes
    assert "horizontal" in horiz.get_ylabel() and "vertical" in vert.get_ylabel()
    for ax in (horiz, vert):
        labels = [ln.get_label() for ln in ax.get_lines()]
        assert "cascaded PID" in labels and "FPID-TDE + FNTSM-TDE" in labels
    tde = next(ln for ln in vert.get_lines() if ln.get_label() == "FPID-TDE + FNTSM-TDE")
    assert tde.get_ydata() == pytest.approx(runs["tde"]["p_z"] - 10.0)
    assert "seed 13" in _caption(fig)
