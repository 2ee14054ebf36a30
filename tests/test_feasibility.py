"""Feasibility from the truth vehicle alone (mbd/sim/feasibility.py), against cases worked by hand."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mbd.sim.feasibility import (
    RATE_TAU_MAX,
    THRUST_MARGIN,
    assess,
    available_thrust,
    needed_thrust,
    relative_rate,
    scenario_feasibility,
    shutdown_drop,
)
from mbd.sim.scenario import load_scenario

NOMINAL = {"m": 0.752, "g": 9.8, "F_max": 6.45, "tau_motor": 0.03, "c1": 0.39, "c2": 0.39, "c3": 0.39,
           **{f"thrust_scale_{i}": 1.0 for i in range(1, 5)}}


def unit(**kw):
    """A 1 kg vehicle under g = 10 with 10 N motors and no drag: round numbers."""
    return {**NOMINAL, "m": 1.0, "g": 10.0, "F_max": 10.0, "c1": 0.0, "c2": 0.0, "c3": 0.0, **kw}


def still(n=3):
    t = np.arange(n) * 0.01
    return t, np.zeros((n, 3)), np.zeros((n, 3))


def test_available_thrust_is_capped_by_the_weakest_motor():
    # zero roll, pitch and yaw torque on an X frame needs F1 = F3, F2 = F4 and F1 = F2
    assert available_thrust(6.45, [1, 1, 1, 1]) == pytest.approx(25.8)
    assert available_thrust(6.45, [0.8, 1, 1, 1]) == pytest.approx(20.64)
    assert available_thrust(10.0, [1.0, 0.9, 0.95, 1.02]) == pytest.approx(36.0)


def test_nominal_hover_needs_a_quarter_of_the_thrust():
    t, v, a = still()
    f = assess(NOMINAL, t, v, a)
    assert f.thrust_ratio == pytest.approx(0.752 * 9.8 / 25.8)       # 7.3696 / 25.8 = 0.2856
    assert f.tilt_deg == pytest.approx(0.0, abs=1e-6) and f.rate_tau == 0.0 and f.drop_ratio == 0.0
    assert f.feasible


def test_gust_drag_and_payload_enter_the_needed_thrust():
    # a 3 N mean gust along +x: thrust (-3, 0, 10), 10.440 N, tilted atan(0.3) = 16.70 deg
    t, v, a = still()
    f = assess(unit(), t, v, a, gust_N=(3.0, 0.0, 0.0))
    assert f.thrust_ratio == pytest.approx(math.sqrt(109.0) / 40.0)
    assert f.tilt_deg == pytest.approx(16.699, abs=1e-3)
    # 2 m/s along +x against 0.5 N s/m of drag: thrust (1, 0, 10)
    got = needed_thrust(1.0, 10.0, [[2.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]], drag=(0.5, 0.5, 0.5))
    assert got[0] == pytest.approx([1.0, 0.0, 10.0])
    # a 0.25 kg payload: 12.5 N of 40; a delivered one (negative) does not lower the peak
    assert assess(unit(), t, v, a, payload_kg=0.25).thrust_ratio == pytest.approx(12.5 / 40.0)
    assert assess(unit(), t, v, a, payload_kg=-0.25).thrust_ratio == pytest.approx(10.0 / 40.0)


def test_thrust_margin_is_the_boundary():
    t, v, a = still()
    # 1 kg at 10 m/s^2 up and g = 10: 20 N; with 4 motors of F_max the ratio is 20 / (4 F_max)
    up = np.tile([0.0, 0.0, 10.0], (3, 1))
    at = 20.0 / (4 * (1 - THRUST_MARGIN))
    assert assess(unit(F_max=at), t, v, up).feasible                     # ratio exactly 0.9
    assert not assess(unit(F_max=at * 0.99), t, v, up).feasible          # 0.909


def test_circle_rate_against_the_motor_lag():
    # radius 1 m at w = sqrt(10) rad/s: centripetal 10 m/s^2 = g, so the thrust is tilted 45 deg and turns
    # about the vertical at w: f = (-10 cos wt, -10 sin wt, 10) N. Differenced over 2h = 0.1 s its rate is
    # 10 w sin(w h) / (w h) = 31.491 N/s against the mean of the two ends, |(10 cos(w h), 10)| = 14.054 N:
    # 2.2407 1/s
    w, h = math.sqrt(10.0), 0.05
    t = np.arange(0.0, 5.0, 0.01)
    c, s = np.cos(w * t), np.sin(w * t)
    vel = np.stack([-w * s, w * c, 0 * t], 1)
    acc = np.stack([-w * w * c, -w * w * s, 0 * t], 1)
    rate = 10 * w * math.sin(w * h) / (w * h) / math.hypot(10 * math.cos(w * h), 10)
    assert rate == pytest.approx(2.2407, abs=1e-4)
    f = assess(unit(tau_motor=0.05), t, vel, acc)
    assert f.tilt_deg == pytest.approx(45.0, abs=1e-6)
    assert f.thrust_ratio == pytest.approx(10 * math.sqrt(2) / 40)
    assert f.rate_tau == pytest.approx(rate * 0.05, rel=1e-9)            # 0.1120
    assert f.feasible
    # the same circle with 120 ms motors: 0.268 > RATE_TAU_MAX
    slow = assess(unit(tau_motor=0.12), t, vel, acc)
    assert slow.rate_tau == pytest.approx(rate * 0.12, rel=1e-9) and slow.rate_tau > RATE_TAU_MAX
    assert not slow.feasible and slow.thrust_ratio < 1 - THRUST_MARGIN
    # a thrust that only grows, 10 -> 20 N in 1 s: 10 N/s against 10.5 N at the first window's middle
    ramp = np.linspace(0.0, 1.0, 101)
    fz = np.stack([0 * ramp, 0 * ramp, 10.0 + 10.0 * ramp], 1)
    assert relative_rate(fz, 0.01) == pytest.approx(10.0 / 10.5)
    # a step of the needed thrust (a reference's acceleration jumping) counts over the whole window: a
    # 2.5 N step on 20 N is 25 N/s against 21.25 N, 1.18 1/s, not 2.5 N / 0.01 s
    step = np.stack([0 * ramp, 0 * ramp, np.where(ramp < 0.5, 20.0, 22.5)], 1)
    assert relative_rate(step, 0.01) == pytest.approx(25.0 / 21.25)


def test_shutdown_drop_by_hand():
    # 1 kg, g = 10, 40 N available: brakes at 0.9 * 40 - 10 = 26 m/s^2; 0.5 s off: 5 m/s,
    # 1.25 m of fall and 25 / 52 = 0.4808 m of braking
    assert shutdown_drop(1.0, 10.0, 40.0, 0.5) == pytest.approx(1.25 + 25.0 / 52.0)
    t, v, a = still()
    f = assess(unit(), t, v, a, shutdown_s=0.5, height_m=15.0)
    assert f.drop_ratio == pytest.approx((1.25 + 25.0 / 52.0) / 15.0) and f.feasible
    assert not assess(unit(), t, v, a, shutdown_s=0.5, height_m=1.5).feasible
    # too weak to brake: 4 x 2.5 N = 10 N, 9 N of it usable against 10 N of weight
    assert shutdown_drop(1.0, 10.0, 10.0, 0.5) == math.inf
    assert not assess(unit(F_max=2.5), t, v, a, shutdown_s=0.5, height_m=15.0).feasible
    assert shutdown_drop(1.0, 10.0, 40.0, 0.0) == 0.0


def test_shipped_scenarios():
    # the spiral's peak is at its end (its radial and tangential force grow with t whatever the phase):
    # radial m A t w^2 - c A = 18.9846 N, tangential 2 m A w + c A t w = 4.0719 N, vertical 7.3696 N
    f = scenario_feasibility(load_scenario("spiral"), NOMINAL)
    need = math.sqrt(18.9846 ** 2 + 4.0719 ** 2 + 7.3696 ** 2)           # 20.768 N
    assert f.thrust_ratio == pytest.approx(need / 25.8, rel=1e-4)         # 0.805
    assert f.tilt_deg == pytest.approx(math.degrees(math.acos(7.3696 / need)), abs=0.01)   # 69.2 deg
    assert f.feasible
    heavy = scenario_feasibility(load_scenario("spiral"), {**NOMINAL, "m": 0.752 * 1.2})
    assert heavy.thrust_ratio > 0.9 and not heavy.feasible
    # crash recovery: 0.5 s off at 15 m; 9.8 * 0.5^2 / 2 + 4.9^2 / (2 (0.9 * 25.8 / 0.752 - 9.8))
    cr = scenario_feasibility(load_scenario("crash_recovery"), NOMINAL)
    a_up = 0.9 * 25.8 / 0.752 - 9.8
    assert cr.drop_ratio == pytest.approx((1.225 + 4.9 ** 2 / (2 * a_up)) / 15.0) and cr.feasible
    # the hover's mean gust (1.8, 1.8, 1.4) N pushes up too: (-1.8, -1.8, 7.3696 - 1.4)
    hv = scenario_feasibility(load_scenario("hover_gusts"), NOMINAL)
    assert hv.thrust_ratio == pytest.approx(math.sqrt(2 * 1.8 ** 2 + 5.9696 ** 2) / 25.8)


CAMPAIGN = """
name = "feas"
scenarios = ["hover_gusts", "crash_recovery"]
controllers = ["pid", "tde"]
draws = 6
seed = 3
sampling = "lhs"
batch = 3

[duration_s]
hover_gusts = 1.0
crash_recovery = 6.0

[vary.truth.m]          # up to 4 x 0.752 kg: the heaviest cannot hover on 25.8 N
dist = "uniform"
low = 0.8
high = 4.0
relative = true

[vary.motor_fault]
scenarios = ["crash_recovery"]
duration_s = { dist = "uniform", low = 0.3, high = 0.6 }
"""


def test_campaign_rows_report_and_plots_carry_the_verdict(tmp_path):
    import tomllib

    import pyarrow as pa

    from mbd.app.campaign import store
    from mbd.app.campaign.plots import scenario_plots
    from mbd.app.campaign.report import feasibility_tables, summarise
    from mbd.core.paramset import TRUTH, section
    from mbd.sim.campaign import design, drawn, fly_draw, parse_campaign
    from mbd.sim.campaign.draws import draw_scenario, draw_values
    c = parse_campaign(tomllib.loads(CAMPAIGN), "feas.toml")
    u = design(c)
    rows = [r for d in range(c.draws) for r in fly_draw(c, d, u[d])]
    for r in rows:       # the verdict of the truth vehicle as drawn, the same for every controller
        sc0 = next(s for s in c.scenarios if s.name == r["scenario"])
        vals = draw_values(c, sc0, r["controller"], drawn(c, u[r["draw"]]))
        want = scenario_feasibility(draw_scenario(c, sc0, drawn(c, u[r["draw"]]), vals["truth.m"]),
                                    section(vals, TRUTH))
        assert r["feasible"] is want.feasible and r["feasibility.thrust_ratio"] == want.thrust_ratio
        if r["scenario"] == "crash_recovery":      # a hold without gusts: the weight, and the fall
            drop = r["feasibility.drop_ratio"]         # None: the motors cannot brake it at all
            assert r["feasible"] == (r["truth.m"] * 9.8 <= 0.9 * 25.8 and drop is not None and drop < 1)
    assert {r["feasible"] for r in rows} == {True, False}
    table = pa.Table.from_pylist(rows, schema=store.schema_of(rows, c.dists))
    summ = summarise(c, table)
    for s in c.scenario_names:
        fs = summ[s]["feasibility"]
        assert fs["n_feasible"] + fs["n_infeasible"] == c.draws
        for ctrl in c.controllers:
            per = fs["controllers"][ctrl]
            assert per["feasible"]["failures"] + per["infeasible"]["failures"] == \
                summ[s]["controllers"][ctrl]["failures"]["count"]
        if s == "crash_recovery":   # a vehicle that cannot brake its fall recovers with neither law
            assert fs["n_infeasible"] and all(fs["controllers"][ctrl]["infeasible"]["failures"] == fs["n_infeasible"]
                                              for ctrl in c.controllers)
        pf = fs["paired"]["tde_vs_pid"]["failures"]
        assert pf["only_pid"] + pf["only_tde"] + pf["both"] <= fs["n_feasible"]
        text = "\n".join(feasibility_tables(c, summ[s]))
        assert "| pid | feasible |" in text and "| tde | infeasible |" in text and "McNemar" in text
        paths = scenario_plots(c, next(x for x in c.scenarios if x.name == s), table, summ[s], tmp_path)
        assert (tmp_path / f"feasibility_{s}.png") in paths
        assert (tmp_path / f"feasibility_{s}.png").stat().st_size > 10_000


def test_a_lost_motor_takes_its_thrust_and_is_no_shutdown():
    """A fault of some motors (the motor-loss scenario) leaves the others' thrust for the whole flight, no
    shutdown drop; a fault of every motor is the shutdown of crash recovery."""
    t, v, a = still()
    lost = assess(NOMINAL, t, v, a, lost_motors=(1,))
    assert lost.thrust_ratio == pytest.approx(0.752 * 9.8 / (3 * 6.45))
    f = scenario_feasibility(load_scenario("hover_gusts_motor_loss"), NOMINAL)
    assert f.drop_ratio == 0.0 and f.feasible
    assert f.thrust_ratio > scenario_feasibility(load_scenario("hover_gusts"), NOMINAL).thrust_ratio
