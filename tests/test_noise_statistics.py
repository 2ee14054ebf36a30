"""The sensor errors and gusts a flight is given have the statistics their specification states.

The specification is the docs' (docs/laws.md, "The vehicle and plant as implemented": the GPS preset every experiment uses; the paper's gust
of section 4.1), written out here, not read from the code. Each sensor error is a first-order Gauss-Markov
process sampled every ``hold_s`` and held in between: the held values form an AR(1) sequence with
coefficient a = exp(-hold_s / tau_s) (0 for white noise), mean ``offset`` and standard deviation ``std``.
The gust is ``mean + amplitude sin(omega t)`` plus a random part drawn uniformly in +-``random_N`` every
``hold_s``.

Every tolerance comes from the sample size: an estimate may be off by at most Z standard errors of that
estimate for N held values of an AR(1) sequence (large-N formulas: the mean, the sample variance, and
Bartlett's formula for the autocorrelations at lags 1 and 2). The flight is long (600 s: 6,000 held GPS
values) so that a wrong offset, a variance off by a factor or a wrong correlation time lies many standard
errors away.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from mbd.models.controllers import TICK_S
from mbd.sim.scenario import parse_scenario
from mbd.sim.signals import Signals

Z = 5.0                    # standard errors an estimate may be off (deterministic: the seed is fixed)
SECONDS = 600.0
CHUNK = 20000              # ticks per made range (the rows do not depend on it: tests/test_signals.py)

# docs/laws.md, "The vehicle and plant as implemented": GPS position sigma 5/5/8 cm, offsets 2/-2/3 cm; velocity 5 cm/s; both at 10 Hz
# as first-order Gauss-Markov processes with 1 s and 0.2 s correlation; attitude 0.002-0.005 rad at 250 Hz;
# gyro 0.005 rad/s and accelerometer 0.05 m/s^2 white at 2 kHz.
SPEC = {
    "pos": {"std": (0.05, 0.05, 0.08), "offset": (0.02, -0.02, 0.03), "hold_s": 0.1, "tau_s": 1.0},
    "vel": {"std": (0.05, 0.05, 0.05), "offset": (0.0, 0.0, 0.0), "hold_s": 0.1, "tau_s": 0.2},
    "att": {"std": (0.002, 0.002, 0.005), "offset": (0.0, 0.0, 0.0), "hold_s": 0.004, "tau_s": 0.0},
    "gyro": {"std": (0.005, 0.005, 0.005), "offset": (0.0, 0.0, 0.0), "hold_s": 0.0005, "tau_s": 0.0},
    "acc": {"std": (0.05, 0.05, 0.05), "offset": (0.0, 0.0, 0.0), "hold_s": 0.0005, "tau_s": 0.0},
}
# the paper's gust (section 4.1), as models/scenarios/hover_gusts.toml states it
GUST = {"mean_N": [1.8, 1.8, 1.4], "amplitude_N": [0.1, 0.1, 0.075], "omega_rad_s": 1.0, "random_N": 1.0,
        "hold_s": 0.1}
NOISE = tuple(f"noise_{g}_{a}" for g in SPEC for a in "xyz")
GUSTS = ("gust_x", "gust_y", "gust_z")


def _every(hold_s: float) -> int:
    return max(1, round(hold_s / TICK_S))


@pytest.fixture(scope="module")
def made():
    """600 s of a GPS-preset flight in gusts, made range by range: per signal the values held at each
    sampling instant, and whether every tick in between holds the value of its sampling instant."""
    sc = parse_scenario({"name": "stats", "duration_s": SECONDS, "seed": 7, "sensors": {"preset": "gps"},
                         "gust": {"enabled": True, **GUST}}, "stats")
    names = NOISE + GUSTS
    gen = Signals(sc, names, TICK_S)
    every = {n: _every(SPEC[n.split("_")[1]]["hold_s"]) for n in NOISE} | {n: _every(GUST["hold_s"]) for n in GUSTS}
    held = {n: [] for n in names}
    holds = {n: True for n in names}
    t = []
    for k0, rows in gen.chunks(CHUNK):
        assert k0 % max(every.values()) == 0      # the ranges start on a sampling instant of every signal
        t.append(np.arange(k0, k0 + len(rows)) * TICK_S)
        for j, n in enumerate(names):
            col = rows[:, j]
            if n in GUSTS:                         # the random part: the gust without its mean and sine
                i = GUSTS.index(n)
                col = col - GUST["mean_N"][i] - GUST["amplitude_N"][i] * np.sin(GUST["omega_rad_s"] * t[-1])
            e = every[n]
            held[n].append(col[::e])
            blocks = col[:len(col) // e * e].reshape(-1, e)
            holds[n] &= bool(np.all(np.abs(blocks - blocks[:, :1]) <= (1e-12 if n in GUSTS else 0.0)))
    return {n: np.concatenate(v) for n, v in held.items()}, holds, every


def _acf(x: np.ndarray, lag: int) -> float:
    d = x - x.mean()
    return float(np.dot(d[:-lag], d[lag:]) / np.dot(d, d))


@pytest.mark.parametrize("group", sorted(SPEC))
def test_sensor_noise_has_the_specified_offset_std_and_correlation_time(made, group):
    held, holds, every = made
    spec = SPEC[group]
    a = math.exp(-spec["hold_s"] / spec["tau_s"]) if spec["tau_s"] > 0 else 0.0
    for i, axis in enumerate("xyz"):
        name = f"noise_{group}_{axis}"
        x = held[name]
        n = len(x)
        assert n == round(SECONDS / spec["hold_s"]) and every[name] == _every(spec["hold_s"])
        assert holds[name], f"{name}: not held for {spec['hold_s']} s between samples"
        assert np.all(np.diff(x) != 0), f"{name}: a new value is not drawn every {spec['hold_s']} s"
        std, off = spec["std"][i], spec["offset"][i]
        se_mean = std * math.sqrt((1 + a) / (1 - a) / n)
        assert abs(x.mean() - off) <= Z * se_mean, (name, "offset", x.mean(), off, se_mean)
        se_rel_std = 0.5 * math.sqrt(2.0 / n * (1 + a * a) / (1 - a * a))
        assert abs(x.std() / std - 1.0) <= Z * se_rel_std, (name, "std", x.std(), std, se_rel_std)
        r1, r2 = _acf(x, 1), _acf(x, 2)      # first order: r1 = a = exp(-hold / tau), r2 = a^2
        assert abs(r1 - a) <= Z * math.sqrt((1 - a * a) / n), (name, "lag-1 correlation", r1, a)
        assert abs(r2 - a * a) <= Z * math.sqrt(((1 + a * a) ** 2 - 4 * a ** 4) / n), (name, "lag 2", r2, a * a)


def test_the_gusts_random_part_is_uniform_held_and_independent(made):
    held, holds, every = made
    r = GUST["random_N"]
    for name in GUSTS:
        d = held[name]
        n = len(d)
        assert n == round(SECONDS / GUST["hold_s"]) and holds[name], name
        assert np.all(np.abs(d) <= r) and np.max(np.abs(d)) > 0.99 * r, name      # U(-r, r) fills its range
        sigma = r / math.sqrt(3.0)
        assert abs(d.mean()) <= Z * sigma / math.sqrt(n), (name, d.mean())
        assert abs(d.std() / sigma - 1.0) <= Z * 0.5 * math.sqrt(0.8 / n), (name, d.std(), sigma)
        assert abs(_acf(d, 1)) <= Z / math.sqrt(n), (name, _acf(d, 1))              # a new draw every hold


def test_the_gust_is_its_mean_and_sine_without_the_random_part():
    sc = parse_scenario({"name": "gust", "duration_s": 20.0, "gust": {"enabled": True, **GUST, "random_N": 0.0}},
                        "gust")
    rows = Signals(sc, GUSTS, TICK_S).rows(0, 40000)
    t = np.arange(40000) * TICK_S
    for i, name in enumerate(GUSTS):
        want = GUST["mean_N"][i] + GUST["amplitude_N"][i] * np.sin(GUST["omega_rad_s"] * t)
        assert np.max(np.abs(rows[:, i] - want)) <= 1e-12, name
    off = parse_scenario({"name": "calm", "duration_s": 1.0, "gust": {"enabled": False}}, "calm")
    assert not np.any(Signals(off, GUSTS, TICK_S).rows(0, 2000))
