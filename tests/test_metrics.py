"""Metrics fed chunk by chunk equal the definitions applied to the whole flight at once.

The oracle below is the whole-array implementation of the definitions in
mbd/sim/metrics.py (np.gradient, argmin, ...), kept here as the reference the
streaming accumulator must reproduce.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mbd.core import libm
from mbd.sim.flights import fly
from mbd.sim.metrics import FlightMetrics, flight_metrics, true_euler
from mbd.sim.scenario import load_scenario, reference
from mbd.sim.values import controller_values


def _rmse(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a * a))) if a.size else float("nan")


def _first_persistent(ok: np.ndarray) -> int | None:
    """Index from which ``ok`` holds to the end, or None."""
    if not ok.size or not ok[-1]:
        return None
    bad = np.nonzero(~ok)[0]
    return 0 if bad.size == 0 else int(bad[-1] + 1)


def whole_metrics(res, sc) -> dict:
    t = res.t
    ref = reference(sc, t)
    pos = np.column_stack([res[f"p_{a}"] for a in "xyz"])
    vel = np.column_stack([res[f"v_{a}"] for a in "xyz"])
    eul = true_euler(res)
    err = pos - ref["pos"]
    lo, hi = sc.get("metrics", "window_s", [0.0, sc.duration_s])
    win = (t >= lo) & (t <= hi)
    att_sp = np.column_stack([res["sp_phi"], res["sp_theta"], ref["psi"]])
    att_err = eul - att_sp
    att_err[:, 2] = libm.arctan2(libm.sin(att_err[:, 2]), libm.cos(att_err[:, 2]))
    m: dict = {}
    for i, a in enumerate("xyz"):
        m[f"rmse_{a}"] = _rmse(err[win, i])
    for i, a in enumerate(("roll", "pitch", "yaw")):
        m[f"rmse_{a}"] = math.degrees(_rmse(att_err[win, i]))
    # thrust axis: body z against the set-point's, as the rotation of one onto the other
    zb = geo_rot(res, "q")[:, :, 2]
    zd = geo_rot(res, "sp_q")[:, :, 2]
    m["rmse_thrust_axis"] = math.degrees(_rmse(np.arccos(np.clip(np.sum(zb * zd, axis=1), -1, 1))[win]))
    dt_log = t[1] - t[0] if t.size > 1 else 1.0
    acc = np.gradient(vel, dt_log, axis=0)
    m["peak_speed"] = float(np.max(np.linalg.norm(vel, axis=1)))
    for i, a in enumerate("xyz"):
        m[f"peak_speed_{a}"] = float(np.max(np.abs(vel[:, i])))
        m[f"peak_acc_{a}"] = float(np.max(np.abs(acc[:, i])))
    m["peak_acc_h"] = float(np.max(np.linalg.norm(acc[:, :2], axis=1)))
    m["peak_roll"] = math.degrees(float(np.max(np.abs(eul[:, 0]))))
    m["peak_tilt"] = math.degrees(float(np.max(libm.arccos(np.clip(libm.cos(eul[:, 0]) * libm.cos(eul[:, 1]), -1, 1)))))
    m["max_error"] = float(np.max(np.linalg.norm(err, axis=1)))
    loss = float(sc.get("metrics", "track_loss_m", 1.0))
    lost = np.nonzero(np.linalg.norm(err[:, :2], axis=1) > loss)[0]
    m["track_loss_s"] = float(t[lost[0]]) if lost.size else None
    cmds = np.column_stack([res[f"cmd_F_{i}"] for i in range(1, 5)])
    m["cmd_increment_N"] = float(np.mean(np.abs(np.diff(cmds, axis=0)))) if len(cmds) > 1 else 0.0
    m["mixer_saturated_share"] = float(np.mean(res["mix_sat"] > 0.5)) if res.has("mix_sat") else 0.0
    m["min_z"] = float(np.min(pos[:, 2]))
    m.update(outcome(t, res.log, pos[:, 2]))
    if sc.get("metrics", "fault_metrics", False) and sc.faults:
        m.update(_fault_metrics(sc, t, pos, vel, err, ref))
    return m


def outcome(t: np.ndarray, log: np.ndarray, z: np.ndarray) -> dict:
    """Whatever the scenario's metrics: did the flight stay finite, and did it touch the ground?

    ``crashed``: the vehicle touched the ground (z <= 0) after it had been in the air, or the flight
    went non-finite (nothing after that is known); ``crash_s``: when (first non-finite sample or first
    contact); ``finite``: every logged value is finite."""
    bad = ~np.all(np.isfinite(log), axis=1)
    n_ok = int(np.argmax(bad)) if bad.any() else len(t)
    zz = z[:n_ok]
    airborne = np.maximum.accumulate(zz > 0.0) if zz.size else zz.astype(bool)
    # contact after having been airborne (a flight that starts on the ground has not crashed yet)
    hit = np.nonzero((zz <= 0.0) & np.concatenate([[False], airborne[:-1]]))[0] if zz.size else np.zeros(0, int)
    first = [float(t[hit[0]])] if hit.size else []
    if n_ok < len(t):
        first.append(float(t[n_ok]))
    return {"finite": n_ok == len(t), "crashed": bool(first), "crash_s": min(first) if first else None}


def _fault_metrics(sc, t, pos, vel, err, ref) -> dict:
    f = min(sc.faults, key=lambda f: f["start_s"])
    t_f, t_on = f["start_s"], f["start_s"] + f["duration_s"]
    after = t >= t_f
    i_f = int(np.argmax(after))
    z = pos[:, 2]
    i_min = i_f + int(np.argmin(z[after]))
    settle_p = float(sc.get("metrics", "settle_pos_m", 0.3))
    settle_v = float(sc.get("metrics", "settle_vel_m_s", 0.5))
    contact = bool(np.min(z[after]) <= 0.0)
    post = t >= t_on
    ok = (np.linalg.norm(err, axis=1) < settle_p) & (np.linalg.norm(vel, axis=1) < settle_v)
    idx = _first_persistent(ok[post])
    rec = None if (idx is None or contact) else float(t[post][idx] - t_on)
    return {
        "fault_start_s": t_f, "fault_duration_s": f["duration_s"],
        "descent": float(z[i_f] - z[i_min]),
        "peak_down_speed": float(np.max(-vel[after, 2])),
        "excursion_x": float(np.max(np.abs(err[after, 0]))),
        "excursion_y": float(np.max(np.abs(err[after, 1]))),
        "overshoot": float(max(0.0, np.max(z[i_min:] - ref["pos"][i_min:, 2]))),
        "ground_contact": contact,
        "recovery_s": rec,
        "recovered": rec is not None,
    }


def geo_rot(res, prefix):
    """Rotation matrices (n, 3, 3) of the logged quaternions ``prefix_w..z``."""
    w, x, y, z = (res[f"{prefix}_{k}"] for k in "wxyz")
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


EXACT = {"peak_speed", "peak_speed_x", "peak_speed_y", "peak_speed_z", "peak_acc_x", "peak_acc_y", "peak_acc_z",
         "peak_acc_h", "peak_roll", "peak_tilt", "max_error", "track_loss_s", "min_z", "finite", "crashed", "crash_s",
         "fault_start_s", "fault_duration_s", "descent", "peak_down_speed", "excursion_x", "excursion_y",
         "overshoot", "ground_contact", "recovery_s", "recovered"}


def _same(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        x, y = a[k], b[k]
        if k in EXACT or x is None or isinstance(x, bool):
            assert (x == y) or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), (k, x, y)
        else:          # sums of squares and of increments: summation order differs by chunk
            # (the oracle's thrust-axis angle is an arccos, which rounds more than the atan2 at small angles)
            rel = 1e-7 if k == "rmse_thrust_axis" else 1e-12
            assert x == pytest.approx(y, rel=rel, nan_ok=True), (k, x, y)


def _chunked(res, sc, sizes):
    acc = FlightMetrics(sc, res.names)
    i, k = 0, 0
    while i < len(res.t):
        n = sizes[k % len(sizes)]
        acc.add(res.t[i:i + n], res.log[i:i + n])
        i, k = i + n, k + 1
    return acc.result()


# the last: the Euler attitude loop loses the spiral's track (a flight with a track loss)
FLIGHTS = [("crash_recovery", "tde", None, {}), ("crash_recovery", "pid", None, {}), ("spiral", "tde", None, {}),
           ("hover_gusts", "pid", 8.0, {}), ("motor_off_sweep", "tde", None, {}),
           ("spiral", "tde", None, {"fntsm_tde.att_form": 2})]


@pytest.fixture(scope="module")
def flights():
    out = []
    for name, ctrl, dur, extra in FLIGHTS:
        sc = load_scenario(name)
        if sc.sweep_values:
            sc = sc.with_fault_duration(max(sc.sweep_values))     # the longest shutdown: ground contact
        if dur:
            sc = dataclasses.replace(sc, duration_s=dur)
        out.append((sc, fly(sc, ctrl, {**controller_values((ctrl,))[ctrl], **extra})))
    return out


@pytest.mark.parametrize("sizes", [[10**9], [7, 1, 400], [2000], [3, 5000]])
def test_chunked_metrics_equal_the_whole_flight_definitions(flights, sizes):
    seen = set()
    for sc, res in flights:
        ref = whole_metrics(res, sc)
        _same(flight_metrics(res, sc), ref)
        _same(_chunked(res, sc, sizes), ref)
        seen |= {k for k, v in ref.items() if v is True}
    # the flights exercise the branches: a recovery, a ground contact, a track loss, a crash
    assert {"recovered", "ground_contact", "crashed"} <= seen
    assert any(whole_metrics(r, s)["track_loss_s"] is not None for s, r in flights)


def test_a_flight_that_goes_non_finite(flights):
    sc, res = flights[0]
    bad = dataclasses.replace(res, log=res.log.copy())
    bad.log[len(res.t) // 2:, 3] = np.nan
    ref = whole_metrics(bad, sc)
    assert ref["finite"] is False and ref["crashed"] is True
    _same(_chunked(bad, sc, [333]), ref)
