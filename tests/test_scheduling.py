"""Multirate closed loop (design page section 5): loop rates, zero-order
holds and their alignment with the 0.5 ms plant tick, reproducibility, and
hover in gusts for both controllers with and without GPS-like sensor errors.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import assert_same_bits

DT = 0.0005
POS_TICKS, ATT_TICKS, LOG_TICKS = 8, 5, 5  # 4 ms, 2.5 ms, log at 400 Hz
COUNTERS = {"tde": ("fpid_tde.k", "fntsm_tde.k"), "pid": ("pid_pos.k", "pid_att.k")}


def counters(sim, res):
    pos, att = COUNTERS[sim.controller]
    names = sim.loop.state.names
    return res.final_state[names.index(pos)], res.final_state[names.index(att)]


def test_loop_periods_and_frame(sim_tde, sim_pid):
    """Position loop every 8 ticks (250 Hz), attitude every 5 (400 Hz), pattern repeating every 20 ms."""
    for sim in (sim_tde, sim_pid):
        assert sim.loop.dt == DT
        assert sim.loop.schedule.every == (POS_TICKS, ATT_TICKS)
        assert sim.loop.frame_ticks == 40 and sim.loop.frame_s == pytest.approx(0.02)
        assert sim.loop.log_every == LOG_TICKS


@pytest.mark.parametrize("controller", ["tde", "pid"])
@pytest.mark.parametrize("duration", [5.0, 10.0])
def test_step_counts_per_second_whole_chunks(sim_factory, flight, controller, duration):
    """250 position and 400 attitude steps per simulated second (runs of whole 5 s chunks)."""
    sim = sim_factory("truth", controller)
    res, _, _ = flight.fly(sim, flight.scenario(z=5.0, duration_s=duration))
    assert counters(sim, res) == (250 * duration, 400 * duration)
    assert len(res.t) == round(duration / (LOG_TICKS * DT))


@pytest.mark.parametrize("controller", ["tde", "pid"])
@pytest.mark.parametrize("duration", [1.0, 2.5])
def test_step_counts_per_second_short_runs(sim_factory, flight, controller, duration):
    """1 s -> 250 / 400 steps, 2.5 s -> 625 / 1000 (a simulator whose 0.5 s chunk divides the run)."""
    sim = sim_factory("truth", controller, chunk_s=0.5)
    res, _, _ = flight.fly(sim, flight.scenario(z=5.0, duration_s=duration))
    assert counters(sim, res) == (250 * duration, 400 * duration)


@pytest.mark.parametrize("controller", ["tde", "pid"])
@pytest.mark.parametrize("duration", [1.0, 2.5, 7.5])
def test_step_counts_when_the_run_is_not_whole_chunks(sim_factory, flight, controller, duration):
    """The padding of the last 5 s chunk does not count: 1 s -> 250 / 400 steps, 2.5 s -> 625 / 1000."""
    sim = sim_factory("truth", controller)
    res, _, _ = flight.fly(sim, flight.scenario(z=5.0, duration_s=duration))
    assert counters(sim, res) == (250 * duration, 400 * duration)
    assert res.meta["final_state_time_s"] == pytest.approx(duration)


def test_log_of_a_run_does_not_depend_on_chunk_padding(sim_tde, flight):
    """A 2.5 s run (padded to a 5 s chunk) logs exactly the first 2.5 s of the 5 s run on the same inputs."""
    sc = flight.scenario(z=3.0, duration_s=5.0, gust=True, preset="gps")
    full, exo, p = flight.fly(sim_tde, sc, seed=4)
    x0 = sim_tde.initial_state(flight.values("tde"), pos=(0.0, 0.0, 3.0))
    part = sim_tde.run(exo[:5000], p, x0)
    assert part.log.shape[0] == 1000
    assert np.array_equal(part.log, full.log[:1000])
    np.testing.assert_array_equal(part.t, full.t[:1000])


def test_chained_runs_equal_one_long_run(sim_tde, flight):
    """Continuing from final_state after a whole chunk reproduces the long run bit for bit."""
    sc = flight.scenario(z=3.0, duration_s=10.0, gust=True, preset="gps")
    full, exo, p = flight.fly(sim_tde, sc, seed=5)
    first = sim_tde.run(exo[:10000], p, sim_tde.initial_state(flight.values("tde"), pos=(0.0, 0.0, 3.0)))
    second = sim_tde.run(exo[10000:], p, first.final_state)
    assert np.array_equal(np.vstack([first.log, second.log]), full.log)
    assert np.array_equal(second.final_state, full.final_state)


def position_step_between(n_samples):
    """True for log sample i when a position step (tick multiple of 8) lies in ticks (5(i-1), 5i]."""
    i = np.arange(1, n_samples)
    return (LOG_TICKS * i) // POS_TICKS > (LOG_TICKS * (i - 1)) // POS_TICKS


@pytest.mark.parametrize("controller", ["tde", "pid"])
def test_position_setpoint_is_held_between_position_steps(sim_factory, flight, controller):
    """sp_thrust (a position-loop output, logged every 2.5 ms) changes only across a 4 ms position step,
    and with noisy sensors it changes at (almost) every one: 5 of every 8 log samples."""
    sim = sim_factory("truth", controller)
    res, _, _ = flight.fly(sim, flight.scenario(z=3.0, duration_s=2.0, gust=True, preset="gps"), seed=2)
    sp = res["sp_thrust"]
    changed = sp[1:] != sp[:-1]
    stepped = position_step_between(len(sp))
    assert not np.any(changed & ~stepped), "set-point changed without a position step"
    assert changed[stepped].mean() > 0.95
    assert stepped.mean() == pytest.approx(5 / 8, abs=0.002)


def test_setpoint_rate_is_the_difference_over_one_position_period(sim_factory, flight):
    """With sp_rate = 1 the logged roll-rate set-point equals (sp_phi[k] - sp_phi[k-1]) / 4 ms at every
    sample that follows a position step, the previous sample still holding sp_phi[k-1]."""
    sim = sim_factory("truth", "tde")
    res, _, _ = flight.fly(sim, flight.scenario(z=3.0, duration_s=2.0, gust=True, preset="gps"), seed=2,
                           overrides={"fpid_tde.sp_rate": "held"})
    phi, phid = res["sp_phi"], res["sp_phid"]
    stepped = position_step_between(len(phi))
    idx = np.nonzero(stepped)[0] + 1
    idx = idx[idx > 1]
    np.testing.assert_allclose(phid[idx], (phi[idx] - phi[idx - 1]) / 0.004, rtol=1e-9, atol=1e-9)
    held = np.nonzero(~stepped)[0] + 1
    np.testing.assert_array_equal(phid[held], phid[held - 1])


@pytest.mark.parametrize("controller", ["tde", "pid"])
def test_motor_thrust_follows_the_held_command(sim_factory, flight, vehicle, controller):
    """Each attitude command acts from its own tick for one 2.5 ms period (zero-order hold), so the
    logged thrust obeys F[i+1] = cmd[i] + (F[i] - cmd[i]) exp(-2.5 ms / tau_motor) exactly."""
    sim = sim_factory("truth", controller)
    res, _, _ = flight.fly(sim, flight.scenario(z=3.0, duration_s=1.0, gust=True, preset="gps"), seed=2)
    decay = math.exp(-ATT_TICKS * DT / vehicle["tau_motor"])
    for i in range(1, 5):
        F, cmd = res[f"F_{i}"], res[f"cmd_F_{i}"]
        assert 0.0 <= cmd.min() and cmd.max() <= vehicle["F_max"]
        np.testing.assert_allclose(F[1:], cmd[:-1] + (F[:-1] - cmd[:-1]) * decay, rtol=0, atol=1e-9)
    assert np.std(np.diff(res["cmd_F_1"])) > 1e-3  # commands really move (test not vacuous)


def test_same_seed_is_bit_identical_and_another_seed_differs(sim_tde, flight):
    """A run is a pure function of scenario and seed."""
    sc = flight.scenario(z=3.0, duration_s=3.0, gust=True, preset="gps")
    a, exo_a, _ = flight.fly(sim_tde, sc, seed=7)
    b, exo_b, _ = flight.fly(sim_tde, sc, seed=7)
    c, exo_c, _ = flight.fly(sim_tde, sc, seed=8)
    assert_same_bits(exo_a, exo_b, None, "inputs")
    assert_same_bits(a.log, b.log, None, "log")
    assert_same_bits(a.final_state, b.final_state, None, "final state")
    assert not np.array_equal(exo_a, exo_c)
    assert not np.array_equal(a.log, c.log)
    assert np.abs(a["p_x"] - c["p_x"]).max() > 1e-4
    # the reference does not depend on the seed
    ref = [sim_tde.loop.exo.index(n) for n in ("ref_pos_x", "ref_pos_y", "ref_pos_z", "ref_psi")]
    assert np.array_equal(exo_a[:, ref], exo_c[:, ref])


# --- hover in gusts -------------------------------------------------------------------------
# Bounds: error below 0.5 m after 5 s and RMS below 0.3 m after 5 s. With the gains in
# models/params at the time of writing, the worst of seeds 0..39 gave max / RMS after 5 s of
# tde 0.11 / 0.04 m (no noise), 0.33 / 0.18 m (GPS); pid 0.14 / 0.07 m, 0.30 / 0.17 m; seed 1 is used.
# A diverging controller, or a hover metres off, fails these.
T_SETTLE, MAX_ERR, MAX_RMS = 5.0, 0.5, 0.3
HOVER_Z = 2.0


@pytest.mark.parametrize("preset", ["none", "gps"])
@pytest.mark.parametrize("controller", ["tde", "pid"])
def test_hover_in_gusts_has_bounded_error(sim_factory, flight, controller, preset):
    """20 s at 2 m in the paper's gust (1.8/1.8/1.4 N mean + uniform +-1 N): the position error stays
    bounded after the initial transient and the altitude stays well clear of the ground."""
    sim = sim_factory("truth", controller)
    res, _, _ = flight.fly(sim, flight.scenario(z=HOVER_Z, duration_s=20.0, gust=True, preset=preset), seed=1)
    err = np.sqrt(res["p_x"] ** 2 + res["p_y"] ** 2 + (res["p_z"] - HOVER_Z) ** 2)
    late = res.t >= T_SETTLE
    assert np.all(np.isfinite(err))
    assert err[late].max() < MAX_ERR
    assert math.sqrt(np.mean(err[late] ** 2)) < MAX_RMS
    assert res["p_z"].min() > 0.5 * HOVER_Z
    tilt = np.arccos(np.clip(1 - 2 * (res["q_x"] ** 2 + res["q_y"] ** 2), -1, 1))
    assert tilt[late].max() < math.radians(75)  # no flip / tumble
