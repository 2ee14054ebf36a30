"""Flight metrics, all computed from the true plant state (not the sensors).

Definitions (also in the README):

- RMSE per axis over the scenario's metrics window: position against the
  reference [m]; roll and pitch against the position loop's attitude
  set-point, yaw against the reference yaw (wrapped) [deg].
- Fault metrics (scenarios with ``metrics.fault_metrics``), t_f = first motor
  shutdown, t_on = motors back on:
  descent = z(t_f) - min z after t_f [m]; peak downward speed = max -v_z
  after t_f [m/s]; x/y excursion = max |x - x_ref|, |y - y_ref| after t_f [m];
  overshoot = max (z - z_ref) after the lowest point [m];
  ground contact = z reached 0;
  recovery time = time from t_on until the position error stays below
  ``settle_pos_m`` (default 0.3 m) and the speed below ``settle_vel_m_s``
  (0.5 m/s) for the rest of the flight [s]; recovered = no ground contact
  and a recovery time exists.
- Outcome, on every flight: ``finite`` (every logged value finite), ``crashed`` (touched the ground
  after being airborne, or went non-finite) and ``crash_s`` (when).
- Maneuver: peak speed |v| [m/s], peak per-axis speed and acceleration
  (acceleration from the true velocity, differenced at 400 Hz), peak |roll|
  and tilt [deg]; track loss = first time the horizontal error exceeds
  ``track_loss_m`` (default 1 m), or none.
- Command roughness: mean |change of a motor command| per attitude step [N]
  (design page 4a: watch the increments, not only the tracking error), and
  the share of attitude steps in which the mixer saturated.
"""
from __future__ import annotations

import math

import numpy as np

from mbd.sim.result import SimResult
from mbd.sim.scenario import Scenario, reference


def true_euler(res: SimResult) -> np.ndarray:
    """(n, 3) true roll, pitch, yaw [rad] from the logged plant state."""
    if res.has("q_w"):
        w, x, y, z = (res[f"q_{c}"] for c in "wxyz")
        phi = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        theta = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
        psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return np.column_stack([phi, theta, psi])
    return np.column_stack([res["phi"], res["theta"], np.arctan2(np.sin(res["psi"]), np.cos(res["psi"]))])


def _rmse(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a * a))) if a.size else float("nan")


def _first_persistent(ok: np.ndarray) -> int | None:
    """Index from which ``ok`` holds to the end, or None."""
    if not ok.size or not ok[-1]:
        return None
    bad = np.nonzero(~ok)[0]
    return 0 if bad.size == 0 else int(bad[-1] + 1)


def flight_metrics(res: SimResult, sc: Scenario) -> dict:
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
    att_err[:, 2] = np.arctan2(np.sin(att_err[:, 2]), np.cos(att_err[:, 2]))
    m: dict = {}
    for i, a in enumerate("xyz"):
        m[f"rmse_{a}"] = _rmse(err[win, i])
    for i, a in enumerate(("roll", "pitch", "yaw")):
        m[f"rmse_{a}"] = math.degrees(_rmse(att_err[win, i]))
    dt_log = t[1] - t[0] if t.size > 1 else 1.0
    acc = np.gradient(vel, dt_log, axis=0)
    m["peak_speed"] = float(np.max(np.linalg.norm(vel, axis=1)))
    for i, a in enumerate("xyz"):
        m[f"peak_speed_{a}"] = float(np.max(np.abs(vel[:, i])))
        m[f"peak_acc_{a}"] = float(np.max(np.abs(acc[:, i])))
    m["peak_acc_h"] = float(np.max(np.linalg.norm(acc[:, :2], axis=1)))
    m["peak_roll"] = math.degrees(float(np.max(np.abs(eul[:, 0]))))
    m["peak_tilt"] = math.degrees(float(np.max(np.arccos(np.clip(np.cos(eul[:, 0]) * np.cos(eul[:, 1]), -1, 1)))))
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
