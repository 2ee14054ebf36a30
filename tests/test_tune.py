"""`make tune`: one procedure and budget for both controllers, on flights that are not reported."""
from mbd.models.tuning import BUDGET_EVALS, SPACE, TUNING_FLIGHTS
from mbd.sil import PAPER_EXPERIMENTS
from mbd.tune import flight_cost, optimise


def test_tuning_flights_are_not_the_reported_experiments():
    assert not set(TUNING_FLIGHTS) & set(PAPER_EXPERIMENTS)


def test_both_controllers_get_the_same_budget_and_a_comparable_search_space():
    assert set(SPACE) == {"tde", "pid"}
    assert abs(len(SPACE["tde"]) - len(SPACE["pid"])) <= 3
    assert BUDGET_EVALS >= 500


def test_optimiser_is_deterministic_and_never_worse_than_its_start():
    a = optimise("pid", evals=20, seed=3, echo=lambda *x: None)
    b = optimise("pid", evals=20, seed=3, echo=lambda *x: None)
    assert a == b
    gains, start, best = a
    assert best <= start
    for k, (lo, hi, _) in SPACE["pid"].items():
        assert lo <= gains[k] <= hi


def test_cost_penalises_a_lost_track():
    base = dict(finite=True, rmse_x=0.1, rmse_y=0.1, rmse_z=0.1, rmse_roll=1.0, rmse_pitch=1.0, rmse_yaw=1.0,
                cmd_increment_N=0.01, mixer_saturated_share=0.0, max_error=0.5, min_z=1.0)
    assert flight_cost({**base, "max_error": 4.0}) > flight_cost(base) + 19
    assert flight_cost({**base, "finite": False}) == 1e3
