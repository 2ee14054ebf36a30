"""One assembly of a flight's values (mbd.sim.values.flight_values), one precedence rule:

    files < variant < --set < scenario < campaign draw

and every path that flies takes its parameter vector from it: sil, campaign, tune, cosim, bench, the PIL's
records, the Python API. Each path is run for real on a scenario with ``plant_overrides`` and a ``--set``
that also sets one of the overridden keys; the vector it hands to the simulator is recorded (the flight
still flies) and compared, bit for bit, with the vector of the one assembly function.
"""
from __future__ import annotations

import textwrap

import numpy as np
import pytest

import mbd
from mbd.app.bench import prepare_flights
from mbd.app.cosim import ssp_flight
from mbd.app.sil import run_sil
from mbd.app.tune import Objective
from mbd.core.errors import ModelError
from mbd.models.parameters import default_values, load_gains, space
from mbd.sim.campaign import design, drawn, fly_draw, parse_campaign
from mbd.sim.flights import simulator
from mbd.sim.rollout import CASADI
from mbd.sim.scenario import Scenario, load_scenario
from mbd.sim.simulator import Simulator
from mbd.sim.values import controller_values, flight_values

CTRL = "tde"
# truth.m is set here and overridden by the scenario (scenario > --set); the others stay as set
SET = {"fpid_tde.m_bar": "0.5", "truth.m": "0.6", "truth.rotor_1_km": "0.015", "nominal.m": "0.8"}
SCENARIO = textwrap.dedent("""
    name = "values_probe"
    duration_s = 1.0
    [start]
    position_m = [0.0, 0.0, 2.0]
    [reference]
    kind = "hold"
    position_m = [0.0, 0.0, 2.0]
    [plant_overrides]
    m = 0.9
    tau_motor = 0.04
""")


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    path = tmp_path_factory.mktemp("values") / "values_probe.toml"
    path.write_text(SCENARIO)
    return path


@pytest.fixture(scope="module")
def expected(probe):
    """The vector of the one assembly function for the probe scenario with --set."""
    vals = flight_values(controller_values((CTRL,), overrides=SET)[CTRL], load_scenario(probe))
    return simulator("truth", CTRL, CASADI, vals).param_vector(vals)


@pytest.fixture
def flown(monkeypatch):
    """Every parameter vector handed to a simulator (run and record) while the flights fly as they do."""
    seen: list[np.ndarray] = []
    run, record = Simulator.run, Simulator.record

    def spy_run(self, exo, params, x0, progress=None):
        seen.append(np.array(params, dtype=np.float64, copy=True))
        return run(self, exo, params, x0, progress)

    def spy_record(self, exo, params, x0):
        seen.append(np.array(params, dtype=np.float64, copy=True))
        return record(self, exo, params, x0)
    monkeypatch.setattr(Simulator, "run", spy_run)
    monkeypatch.setattr(Simulator, "record", spy_record)
    return seen


def _same(vectors, expected):
    assert vectors, "nothing flew"
    for v in vectors:
        assert v.dtype == expected.dtype and v.tobytes() == expected.tobytes()


# --- the rule ------------------------------------------------------------------
def test_precedence_files_variant_set_scenario_draw(probe):
    sc = load_scenario(probe)
    files = default_values(CTRL, "refined")
    run = controller_values((CTRL,), "literal", overrides={"fpid_tde.mem_mode": "measured_axis", **SET})[CTRL]
    vals = flight_values(run, sc, {"nominal.m": 1.1, "truth.tau_motor": 0.05}, relative={"nominal.m"},
                         where="probe: vary")
    assert vals["fpid_tde.KP_xy"] == load_gains(CTRL)["fpid_tde.KP_xy"] == files["fpid_tde.KP_xy"]   # files
    assert vals["fpid_tde.ks_xy"] == 0.0 != files["fpid_tde.ks_xy"]                       # variant over files
    assert vals["fpid_tde.mem_mode"] == 1 and default_values(CTRL, "literal")["fpid_tde.mem_mode"] == 0  # set > variant
    assert vals["fpid_tde.m_bar"] == 0.5 and vals["truth.rotor_1_km"] == 0.015                  # set over files
    assert vals["truth.m"] == 0.9                                                          # scenario over set
    assert vals["truth.tau_motor"] == 0.05                                                 # draw over scenario
    assert vals["nominal.m"] == 0.8 * 1.1                                                  # a relative draw
    with pytest.raises(ModelError, match=r"probe: vary.truth.m: 'm' = .* is outside"):
        flight_values(run, sc, {"truth.m": 100.0}, where="probe: vary")


def test_a_scenarios_truth_values_are_parsed_once_at_load(probe):
    sc = load_scenario(probe)
    assert sc.plant_overrides == {"truth.m": 0.9, "truth.tau_motor": 0.04}
    sc.data["plant_overrides"]["m"] = "not parsed again"       # the flight reads what the load parsed
    assert flight_values(controller_values((CTRL,))[CTRL], sc)["truth.m"] == 0.9
    with pytest.raises(ValueError, match="without its parsed plant_overrides"):
        Scenario(sc.name, sc.title, sc.data)                    # a copy cannot drop them unnoticed


def test_the_parameter_space_is_built_once_per_process():
    assert space(CTRL) is space(CTRL)
    assert simulator("truth", CTRL).space is space(CTRL)


# --- every path that flies -------------------------------------------------------
def test_sil(probe, expected, flown, tmp_path):
    run_sil((str(probe),), (CTRL,), overrides=SET, make_plots=False, out=tmp_path / "sil", echo=lambda *a: None)
    _same(flown, expected)


def test_api(probe, expected, flown):
    f = mbd.fly(str(probe), CTRL, overrides=SET)
    _same(flown, expected)
    assert f.values["truth.m"] == 0.9 and f.meta["model"]["truth"]["m"] == 0.9


def test_campaign(probe, flown):
    c = parse_campaign({"name": "probe", "scenarios": [str(probe)], "controllers": [CTRL], "draws": 2, "seed": 3,
                        "set": dict(SET),
                        "vary": {"truth": {"m": {"dist": "uniform", "low": 0.9, "high": 1.1, "relative": True},
                                           "Jxx": {"dist": "uniform", "low": 0.01, "high": 0.02}},
                                 "nominal": {"m": {"dist": "uniform", "low": 0.9, "high": 1.1, "relative": True}}}},
                       "probe.toml")
    u = design(c)[1]
    rows = fly_draw(c, 1, u)
    assert not rows[0]["error"], rows[0]
    dr = drawn(c, u)
    sc = load_scenario(probe)
    vals = flight_values(controller_values((CTRL,), overrides=SET)[CTRL], sc, dr, relative={"truth.m", "nominal.m"},
                         where="probe.toml: vary")
    _same(flown, simulator("truth", CTRL, CASADI, vals).param_vector(vals))
    assert rows[0]["truth.m"] == 0.9 * dr["truth.m"]              # the draw's factor on the scenario's value


def test_tune(probe, expected, flown):
    obj = Objective(CTRL, flights=(str(probe),), values=controller_values((CTRL,), overrides=SET)[CTRL])
    obj({})
    _same(flown, expected)


def test_cosim(probe, expected):
    flight = ssp_flight(load_scenario(probe), CTRL, controller_values((CTRL,), overrides=SET)[CTRL])
    assert flight.params.tobytes() == expected.tobytes()


def test_bench(probe, expected):
    sim = simulator("truth", CTRL, CASADI)
    [(_, params, _)] = prepare_flights([load_scenario(probe)], CTRL, controller_values((CTRL,), overrides=SET)[CTRL],
                                       sim)
    assert params.tobytes() == expected.tobytes()


def test_pil_records(probe, expected, flown):
    from mbd.app.pil.records import Controller, record
    from mbd.codegen.generate import committed
    rec = record(Controller.of(committed(), CTRL), load_scenario(probe), 0.5,
                 values=controller_values((CTRL,), overrides=SET)[CTRL])
    assert len(rec.inputs) == 1000
    _same(flown, expected)
