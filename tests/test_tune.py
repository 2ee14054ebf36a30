"""`make tune`: one procedure and budget for both controllers, on flights that are not reported."""
import pytest

from mbd.app.sil import PAPER_EXPERIMENTS
from mbd.app.tune import Objective, flight_cost, optimise, search_space
from mbd.models.tuning import BUDGET_EVALS, TUNING_FLIGHTS


def test_tuning_flights_are_not_the_reported_experiments():
    assert not set(TUNING_FLIGHTS) & set(PAPER_EXPERIMENTS)


def test_both_controllers_get_the_same_budget_and_a_comparable_search_space():
    tde, pid = search_space("tde"), search_space("pid")
    assert abs(len(tde) - len(pid)) <= 3
    assert BUDGET_EVALS >= 500
    # what is searched is every gain, with the interval declared beside it in the law
    assert all(k.split(".")[0] in ("fpid_tde", "fntsm_tde") for k in tde)
    assert "fpid_tde.m_bar" in tde and "fpid_tde.tilt_max" not in tde   # a limit is not tuned


def test_optimiser_is_deterministic_and_reports_the_cost_of_what_it_returns():
    obj = Objective("pid")
    a = optimise("pid", evals=20, seed=3, echo=lambda *x: None, objective=obj)
    obj.evals = 0
    b = optimise("pid", evals=20, seed=3, echo=lambda *x: None, objective=obj)
    assert a == b
    gains, start, best = a
    assert obj(gains) == pytest.approx(best, rel=1e-12)   # the returned gains fly the reported cost
    assert best <= start
    for k, (lo, hi, _) in search_space("pid").items():
        assert lo <= gains[k] <= hi


def test_cost_penalises_a_lost_track():
    base = dict(finite=True, rmse_x=0.1, rmse_y=0.1, rmse_z=0.1, rmse_roll=1.0, rmse_pitch=1.0, rmse_yaw=1.0,
                cmd_increment_N=0.01, mixer_saturated_share=0.0, max_error=0.5, min_z=1.0)
    assert flight_cost({**base, "max_error": 4.0}) > flight_cost(base) + 19
    assert flight_cost({**base, "finite": False}) == 1e3
    assert flight_cost({**base, "mixer_saturated_share": 0.5}) == pytest.approx(flight_cost(base) + 0.5)


def test_off_nominal_tuning_vehicles_come_from_the_service_ranges_with_a_seed_of_their_own():
    from mbd.app.tune import service_vehicles
    from mbd.models.tuning import SERVICE_CAMPAIGN, SERVICE_FLIGHTS, SERVICE_SEED
    from mbd.sim.campaign import CAMPAIGN_DIR, load_campaign
    from mbd.sim.feasibility import scenario_feasibility
    from mbd.sim.scenario import load_scenario
    assert not {name for name, _ in SERVICE_FLIGHTS} & set(PAPER_EXPERIMENTS)
    shipped = [load_campaign(p) for p in sorted(CAMPAIGN_DIR.glob("*.toml"))]
    assert SERVICE_SEED not in {c.seed for c in shipped}             # no reported campaign's draws
    c = load_campaign(SERVICE_CAMPAIGN)
    got = service_vehicles()
    assert [name for name, _ in got] == [name for name, n in SERVICE_FLIGHTS for _ in range(n)]
    nominal = c.values[c.controllers[0]]
    for name, truth in got:
        for k, v in truth.items():
            d = c.dists.get(k)
            if d is not None and d.kind == "uniform":
                lo, hi = (d.low * nominal[k], d.high * nominal[k]) if d.relative else (d.low, d.high)
                assert lo <= v <= hi, (name, k, v)
        assert scenario_feasibility(load_scenario(name), {k[6:]: v for k, v in truth.items()}).feasible
    # they are off nominal, and differ from each other
    assert all(truth["truth.m"] != nominal["truth.m"] for _, truth in got)
    assert len({truth["truth.tau_motor"] for _, truth in got}) == len(got)
