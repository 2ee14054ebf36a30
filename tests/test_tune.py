"""`make tune`: one procedure and budget for both controllers, on flights that are not reported, and the
gains files it rewrites."""
import hashlib
import math
import os
import re
import subprocess
import sys

import pytest
from project import copy_project

from mbd.app import tune
from mbd.app.sil import PAPER_EXPERIMENTS
from mbd.app.tune import Objective, flight_cost, optimise, search_space
from mbd.core.cbuild import cache_dir
from mbd.core.paramfile import load_params, read_toml
from mbd.models.parameters import gain_table, gains_file
from mbd.models.tuning import BUDGET_EVALS, TUNING_FLIGHTS
from mbd.sim.values import controller_values


def test_tuning_flights_are_not_the_reported_experiments():
    assert not set(TUNING_FLIGHTS) & set(PAPER_EXPERIMENTS)


class _CountingObjective:
    """Stands in for the tuning flights (their cost is not what is counted): a smooth cost of the gains,
    and every evaluation the optimiser asks for recorded with the gains it was asked for."""
    calls: dict = {}

    def __init__(self, controller: str):
        self.controller = controller
        self.values = controller_values((controller,))[controller]
        self.evals = 0
        _CountingObjective.calls[controller] = []

    def __call__(self, gains: dict[str, float]) -> float:
        self.evals += 1
        _CountingObjective.calls[self.controller].append(dict(gains))
        return sum((math.log(v) if v > 0 else v) ** 2 for v in gains.values())


def test_both_controllers_get_the_same_budget_and_a_comparable_search_space(monkeypatch):
    """`make tune` as it runs (run_tune with the committed budget), the flights' cost replaced by a counting
    one: each controller's gains are evaluated exactly BUDGET_EVALS times, every gain of its search space
    varied, nothing else; the gains files are not written (dry run)."""
    monkeypatch.setattr(tune, "Objective", _CountingObjective)
    out = tune.run_tune(("pid", "tde"), evals=None, seed=0, write=False, echo=lambda *a: None)
    calls = _CountingObjective.calls
    assert {c: len(v) for c, v in calls.items()} == {"pid": BUDGET_EVALS, "tde": BUDGET_EVALS}
    assert BUDGET_EVALS >= 500
    for ctrl, evaluated in calls.items():
        space = search_space(ctrl)
        assert all(set(g) == set(space) for g in evaluated), ctrl       # every call sets every gain ...
        moved = {k for k in space if len({g[k] for g in evaluated}) > 1}
        assert moved == set(space), (ctrl, set(space) - moved)           # ... and the search varies each
        assert set(out[ctrl]["gains"]) >= set(space)
    tde, pid = search_space("tde"), search_space("pid")
    assert abs(len(tde) - len(pid)) <= 3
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


def test_mbd_tune_rewrites_the_gains_file_of_its_project(tmp_path):
    """`mbd tune` on a budget of 2 evaluations in a copy of the project (tests/project.py): the copy's PID
    gains file is rewritten with the result, its cost and its sources, the other controller's file and the
    repository's own files are left alone."""
    def digest(p):
        return hashlib.sha256(p.read_bytes()).hexdigest()
    own = {c: digest(gains_file(c)) for c in ("pid", "tde")}
    env = copy_project(tmp_path / "project", cache=cache_dir())
    params = tmp_path / "project" / gains_file("pid").relative_to(gains_file("pid").parents[2])
    before = {c: (params.parent / gains_file(c).name).read_bytes() for c in ("pid", "tde")}
    res = subprocess.run([sys.executable, "-m", "mbd", "tune", "--controller", "pid", "--evals", "2", "--seed", "4"],
                         cwd=tmp_path / "project", env={**os.environ, **env}, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    c0, c1 = map(float, re.search(r"pid: cost ([0-9.]+) -> ([0-9.]+) in 2 evaluations", res.stdout).groups())
    assert c1 <= c0
    text = params.read_text()
    head = text.split("\n[", 1)[0]
    assert text != before["pid"].decode() and "Written by `make tune`" in head
    assert "CMA-ES, 2 evaluations," in head and "seed 4" in head
    gains = load_params(params, gain_table("pid"))          # a valid gains file of the whole table
    assert set(gains) == set(gain_table("pid"))
    entries = {f"{b}.{k}": e for b, t in read_toml(params).items() for k, e in t.items()}
    for k in search_space("pid"):
        assert entries[k]["source"] == f"make tune (seed 4, 2 evaluations, cost {c1:.4f})", k
    assert (params.parent / gains_file("tde").name).read_bytes() == before["tde"]   # not tuned: untouched
    assert {c: digest(gains_file(c)) for c in ("pid", "tde")} == own               # the repository's own gains
def test_off_nominal_tuning_vehicles_come_from_the_service_ranges_with_a_seed_of_their_own():
    from mbd.app.tune import service_vehicles
    from mbd.models.tuning import SERVICE_CAMPAIGN, SERVICE_FLIGHTS, SERVICE_SEED
    from mbd.sim.campaign import load_campaign
    from mbd.sim.campaign.spec import CAMPAIGN_DIR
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
                lo, hi = sorted((d.low * nominal[k], d.high * nominal[k])) if d.relative else (d.low, d.high)
                assert lo <= v <= hi, (name, k, v)
        assert scenario_feasibility(load_scenario(name), {k[6:]: v for k, v in truth.items()}).feasible
    # they are off nominal, and differ from each other
    assert all(truth["truth.m"] != nominal["truth.m"] for _, truth in got)
    assert len({truth["truth.tau_motor"] for _, truth in got}) == len(got)
