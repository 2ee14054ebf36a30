"""The metrics' compiled pass (mbd.sim.metrics_kernel) gives the bits of the numpy expressions it replaced.

The oracle is the numpy of mbd.sim.views (quat_euler, true_euler), mbd.sim.metrics (thrust_axis_error,
_norm) and mbd.core.libm, applied to logs made to be hard: quaternions that are not unit, angles past pi,
values near the clip at +-1, NaN, infinities and signed zeros. Every float is compared as bits (any NaN
equals any NaN: np.max and the sums make a NaN of a NaN, whatever its sign bit).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from mbd.core import libm
from mbd.sim import metrics_kernel
from mbd.sim.metrics import _norm, thrust_axis_error
from mbd.sim.views import Columns, setpoint_euler, true_euler

QUAT = [f"p_{a}" for a in "xyz"] + [f"v_{a}" for a in "xyz"] + [f"q_{k}" for k in "wxyz"] + [
    "sp_phi", "sp_theta", "sp_psi"] + [f"sp_q_{k}" for k in "wxyz"] + ["cmd_F_1"]
EULER = ["phi", "theta", "psi"] + [f"v_{a}" for a in "xyz"] + [f"p_{a}" for a in "xyz"] + ["sp_psi", "sp_theta",
                                                                                         "sp_phi"]
SPECIAL = [0.0, -0.0, 1.0, -1.0, 1 + 2 ** -52, -(1 + 2 ** -52), math.pi, -math.pi, 7.0, math.inf, -math.inf, math.nan]


def _same(a, b) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and bool(((a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))).all())


def _log(names, n, seed):
    rng = np.random.default_rng(seed)
    log = rng.normal(0.0, 1.0, (n, len(names)))
    i = {nm: k for k, nm in enumerate(names)}
    for k in [i[c] for c in names if c.startswith(("q_", "sp_q_"))]:   # near-unit quaternions, some far off
        log[:, k] = log[:, k] * 0.5 * (1 + rng.exponential(0.3, n) * (rng.random(n) < 0.1))
    for c in ("phi", "theta", "psi", "sp_phi", "sp_theta", "sp_psi"):
        if c in i:
            log[:, i[c]] *= 4.0                                       # angles past pi
    hit = rng.random(log.shape) < 0.01                                 # specials sprinkled over every column
    log[hit] = rng.choice(SPECIAL, hit.sum())
    return log


@np.errstate(all="ignore")
def _oracle(names, log, ref_pos, ref_psi, loss, tail=None, fwd=False, dx=1.0):
    c = Columns(names, log)
    tail = np.zeros((0, 3)) if tail is None else tail
    pos = np.column_stack([c[f"p_{a}"] for a in "xyz"])
    vel = np.column_stack([c[f"v_{a}"] for a in "xyz"])
    eul = true_euler(c)
    err = pos - ref_pos
    sp = setpoint_euler(c)
    att = eul - np.column_stack([sp[:, 0], sp[:, 1], ref_psi])
    att[:, 2] = libm.wrap(att[:, 2])
    peaks = {"speed": _norm(vel[:, 0], vel[:, 1], vel[:, 2]), "speed_x": np.abs(vel[:, 0]),
             "speed_y": np.abs(vel[:, 1]), "speed_z": np.abs(vel[:, 2]), "roll": np.abs(eul[:, 0]),
             "tilt": libm.arccos(np.clip(libm.cos(eul[:, 0]) * libm.cos(eul[:, 1]), -1, 1)),
             "error": _norm(err[:, 0], err[:, 1], err[:, 2])}
    v = np.vstack([tail, vel])                 # FlightMetrics' accelerations before the compiled pass
    acc = [(v[1:2] - v[0:1]) / dx] if fwd else []
    acc = np.vstack(acc + [(v[2:] - v[:-2]) / (2.0 * dx)])
    for i, a in enumerate("xyz"):
        peaks[f"acc_{a}"] = np.abs(acc[:, i]) if len(acc) else np.array([-math.inf])
    peaks["acc_h"] = _norm(acc[:, 0], acc[:, 1]) if len(acc) else np.array([-math.inf])
    lost = np.nonzero(_norm(err[:, 0], err[:, 1]) > loss)[0]
    th = thrust_axis_error(c) ** 2 if c.has("q_w") else np.zeros(len(log))
    return err, err ** 2, att ** 2, th, {k: float(np.max(v)) for k, v in peaks.items()}, (
        int(lost[0]) if lost.size else None)


@pytest.mark.parametrize("names", [QUAT, EULER], ids=["quaternion", "euler"])
def test_the_pass_gives_the_bits_of_the_numpy_expressions(names):
    for seed, n, n_tail, fwd in ((1, 1, 0, False), (2, 7, 1, True), (3, 2000, 2, False), (4, 20000, 0, True),
                                 (5, 1, 1, True), (6, 1, 2, False), (7, 2, 0, True)):
        log = _log(names, n, seed)
        rng = np.random.default_rng(seed + 100)
        ref_pos, ref_psi = rng.normal(0, 1, (n, 3)), rng.normal(0, 4, n)
        i = {nm: k for k, nm in enumerate(names)}
        # the set-point's roll and pitch as the metrics hand them over: a view of the log when side by side
        sp = log[:, i["sp_phi"]:i["sp_phi"] + 2] if i["sp_theta"] == i["sp_phi"] + 1 else \
            setpoint_euler(Columns(names, log))
        tail, dx = _log(names, n_tail, seed + 200)[:, [i["v_x"], i["v_y"], i["v_z"]]], 0.0025 * seed
        got = metrics_kernel.chunk(metrics_kernel.Layout(names), log, sp, ref_pos, ref_psi, 1.0, tail, fwd, dx)
        err, sqe, sqa, sqt, peaks, lost = _oracle(names, log, ref_pos, ref_psi, 1.0, tail, fwd, dx)
        for what, a, b in (("err", got.err, err), ("sq_err", got.sq_err, sqe), ("sq_att", got.sq_att, sqa),
                           ("sq_thrust", got.sq_thrust, sqt)):
            assert _same(a, b), (what, seed, n)
        assert got.peaks.keys() == peaks.keys()
        for k in peaks:
            assert _same(got.peaks[k], peaks[k]), (k, seed, got.peaks[k], peaks[k])
        assert got.lost == lost


@np.errstate(all="ignore")
def test_a_set_point_without_its_own_angles_comes_from_its_quaternion():
    """A law that outputs only sp_q_*: the metrics hand over setpoint_euler's angles (an array of its own)."""
    names = [n for n in QUAT if n not in ("sp_phi", "sp_theta", "sp_psi")]
    log = _log(names, 500, 9)
    ref_pos, ref_psi = np.zeros((500, 3)), np.zeros(500)
    sp = setpoint_euler(Columns(names, log))
    got = metrics_kernel.chunk(metrics_kernel.Layout(names), log, sp, ref_pos, ref_psi, 0.5)
    assert _same(got.sq_att, _oracle(names, log, ref_pos, ref_psi, 0.5)[2])


def test_nan_in_one_sample_makes_its_peaks_nan_and_no_other():
    log = _log(QUAT, 50, 5)
    log[~np.isfinite(log)] = 0.25
    i = {nm: k for k, nm in enumerate(QUAT)}
    log[17, i["v_y"]] = math.nan
    got = metrics_kernel.chunk(metrics_kernel.Layout(QUAT), log, log[:, i["sp_phi"]:i["sp_phi"] + 2],
                               np.zeros((50, 3)), np.zeros(50), 1.0)
    assert math.isnan(got.peaks["speed"]) and math.isnan(got.peaks["speed_y"])
    assert all(math.isfinite(got.peaks[k]) for k in ("speed_x", "speed_z", "roll", "tilt", "error"))


def test_arrays_that_do_not_fit_the_layout_are_refused_before_c_reads_them():
    log = _log(QUAT, 10, 3)
    i = {nm: k for k, nm in enumerate(QUAT)}
    lay, sp = metrics_kernel.Layout(QUAT), log[:, i["sp_phi"]:i["sp_phi"] + 2]
    with pytest.raises(ValueError, match="do not fit"):
        metrics_kernel.chunk(lay, log[:, :-1], sp, np.zeros((10, 3)), np.zeros(10), 1.0)   # a column short
    with pytest.raises(ValueError, match="do not fit"):
        metrics_kernel.chunk(lay, log, sp[:9], np.zeros((10, 3)), np.zeros(10), 1.0)
    with pytest.raises(ValueError, match="do not fit"):
        metrics_kernel.chunk(lay, log, sp, np.zeros((9, 3)), np.zeros(10), 1.0)
    with pytest.raises(ValueError, match="v_tail"):
        metrics_kernel.chunk(lay, log, sp, np.zeros((10, 3)), np.zeros(10), 1.0, np.zeros((3, 3)))
