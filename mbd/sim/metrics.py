"""Flight metrics, all computed from the true plant state (not the sensors).

Definitions (also in docs/metrics.md):

- RMSE per axis over the scenario's metrics window: position against the
  reference [m]; roll and pitch against the law's attitude set-point (its
  ZYX angles: mbd.sim.views.setpoint_euler), yaw against the reference yaw
  (wrapped) [deg]; thrust axis: the angle between the body z axis and the
  set-point's (``sp_q``) [deg], which yaw does not enter.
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

The metrics are accumulated chunk by chunk (``FlightMetrics.add``), so a flight
of any length is measured without its log in memory; ``flight_metrics`` is the
one-chunk case. Chunked and whole agree (tests/test_metrics.py checks both
against a whole-array implementation of the definitions above).
"""
from __future__ import annotations

import math

import numpy as np

from mbd.core import libm
from mbd.models.controllers import motor_commands as motor_command_names
from mbd.sim import metrics_kernel
from mbd.sim.result import SimResult
from mbd.sim.scenario import Scenario, reference
from mbd.sim.views import Columns, motor_commands, setpoint_euler, true_euler

__all__ = ["FlightMetrics", "flight_metrics", "thrust_axis_error", "true_euler"]


def _z_axis(w, x, y, z):
    """The body z axis in earth axes of unit quaternions (w first), as three columns."""
    return 2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)


def _norm(*cols) -> np.ndarray:
    """np.linalg.norm of the row vectors (cols side by side), bit for bit: its sum runs left to right. Column
    by column: numpy's reduction over a short row costs ten times the arithmetic (measured)."""
    s = cols[0] * cols[0]
    for col in cols[1:]:
        s = s + col * col
    return np.sqrt(s)


def thrust_axis_error(c) -> np.ndarray:
    """Angle [rad] between the true body z axis and the attitude set-point's, per sample (the arithmetic of
    np.cross, and of np.sum over a row, column by column)."""
    b0, b1, b2 = _z_axis(*(c[f"q_{k}"] for k in "wxyz"))
    d0, d1, d2 = _z_axis(*(c[f"sp_q_{k}"] for k in "wxyz"))
    cross = _norm(b1 * d2 - b2 * d1, b2 * d0 - b0 * d2, b0 * d1 - b1 * d0)
    return libm.arctan2(cross, (b0 * d0 + b1 * d1) + b2 * d2)


_PENDING = object()


def _max(prev: float, values: np.ndarray) -> float:
    """The running maximum; NaN, once seen, stays (as np.max of the whole flight would have it)."""
    return _max_of(prev, float(np.max(values))) if values.size else prev


def _max_of(prev: float, m: float) -> float:
    """np.max((prev, m)), signed zeros included, without making an array of the two."""
    return m if (m >= prev or m != m) else prev


class FlightMetrics:
    """The metrics of one flight, fed its log in consecutive chunks of rows."""

    def __init__(self, sc: Scenario, names: tuple[str, ...]):
        self.sc, self.names = sc, tuple(names)
        self.lo, self.hi = sc.get("metrics", "window_s", [0.0, sc.duration_s])
        self.loss = float(sc.get("metrics", "track_loss_m", 1.0))
        self.n = 0
        self.sq = np.zeros(7)              # window sums of squared position [m^2], attitude and thrust-axis [rad^2] errors
        self.n_win = 0
        self.peak = {k: -math.inf for k in ("speed", "speed_x", "speed_y", "speed_z", "acc_x", "acc_y", "acc_z",
                                            "acc_h", "roll", "tilt", "error")}
        self.min_z = math.inf
        self.track_loss_s = None
        self.dt_log = None
        self.v_tail = np.zeros((0, 3))     # the last two velocity rows, for the central difference
        self.fwd_done = False
        self.cmd_last, self.cmd_sum, self.cmd_n = None, 0.0, 0
        self.cmd_names = motor_command_names()
        self._layout = metrics_kernel.Layout(self.names)
        self.sat_n = 0
        # outcome
        self.first_bad = None              # sample index of the first non-finite row
        self.airborne = False              # z > 0 seen before the current sample
        self.contact_s = None
        self.bad_s = None
        # fault metrics
        self.fault = None
        if sc.get("metrics", "fault_metrics", False) and sc.faults:
            f = min(sc.faults, key=lambda f: f["start_s"])
            self.fault = {"t_f": f["start_s"], "t_on": f["start_s"] + f["duration_s"], "dur": f["duration_s"],
                          "z_f": None, "z_min": math.inf, "over": -math.inf, "down": -math.inf,
                          "ex_x": -math.inf, "ex_y": -math.inf, "rec": None, "last_ok": None,
                          "p": float(sc.get("metrics", "settle_pos_m", 0.3)),
                          "v": float(sc.get("metrics", "settle_vel_m_s", 0.5))}

    def _peak(self, key, values):
        self.peak[key] = _max(self.peak[key], values)

    def add(self, t: np.ndarray, log: np.ndarray) -> None:
        if not len(t):
            return
        log = np.ascontiguousarray(log, dtype=np.float64)
        c = Columns(self.names, log)
        ref = reference(self.sc, t)
        pos = np.column_stack([c[f"p_{a}"] for a in "xyz"])
        vel = np.column_stack([c[f"v_{a}"] for a in "xyz"])
        # the per-sample arithmetic in one compiled pass (metrics_kernel: the same bits as the numpy
        # of mbd.sim.views and thrust_axis_error); the set-point's roll and pitch: the law's own, a view
        j = self._layout.sp
        sp = log[:, j:j + 2] if j is not None else setpoint_euler(c)
        if self.dt_log is None:                                # t[1] - t[0] of the flight
            if self.n == 0:
                self.t_first = t[0]
            if self.n + len(t) > 1:
                self.dt_log = t[1 - self.n] - self.t_first
        # accelerations as np.gradient(v, dt_log): central inside, forward at the first sample, backward at
        # the last (in result); the last two rows of the chunk before are this one's first neighbours
        dx = self.dt_log if self.dt_log is not None else 1.0
        fwd = not self.fwd_done and len(self.v_tail) + len(t) >= 2
        k = metrics_kernel.chunk(self._layout, log, sp, ref["pos"], ref["psi"], self.loss, self.v_tail, fwd, dx)
        self.fwd_done = self.fwd_done or fwd
        self.v_tail = np.vstack([self.v_tail, vel[-2:]])[-2:]
        err = k.err
        # t rises: a chunk wholly inside the window needs no mask (the same sums of the same rows)
        win = slice(None) if self.lo <= t[0] and t[-1] <= self.hi else (t >= self.lo) & (t <= self.hi)
        self.sq[:3] += np.sum(k.sq_err[win], axis=0)
        self.sq[3:6] += np.sum(k.sq_att[win], axis=0)
        if self._layout.quat:
            self.sq[6] += float(np.sum(k.sq_thrust[win]))
        self.n_win += len(t) if isinstance(win, slice) else int(np.count_nonzero(win))
        for key, m in k.peaks.items():
            self.peak[key] = _max_of(self.peak[key], m)
        if self.track_loss_s is None and k.lost is not None:
            self.track_loss_s = float(t[k.lost])
        cmds = motor_commands(c, self.cmd_names)
        d = np.diff(cmds if self.cmd_last is None else np.vstack([self.cmd_last, cmds]), axis=0)
        self.cmd_sum += float(np.sum(np.abs(d)))
        self.cmd_n += d.size
        self.cmd_last = cmds[-1:]
        if c.has("mix_sat"):
            self.sat_n += int(np.count_nonzero(c["mix_sat"] > 0.5))
        self.min_z = -_max(-self.min_z, -pos[:, 2])
        self._outcome(t, log, pos[:, 2])
        if self.fault is not None:
            self._fault(t, pos, vel, err, ref["pos"][:, 2])
        self.n += len(t)

    def _acc_peaks(self, acc):
        for i, a in enumerate("xyz"):
            self._peak(f"acc_{a}", np.abs(acc[:, i]))
        self._peak("acc_h", _norm(acc[:, 0], acc[:, 1]))

    def _outcome(self, t, log, z):
        if self.first_bad is not None:
            return
        n_ok = len(t)
        if not np.isfinite(log).all():                       # the row test only when there is a bad value
            bad = ~np.all(np.isfinite(log), axis=1)
            n_ok = int(np.argmax(bad))
            self.first_bad, self.bad_s = self.n + n_ok, float(t[n_ok])
        zz = z[:n_ok]
        up = zz > 0.0
        if self.contact_s is None and zz.size and not up.all():
            before = np.concatenate([[self.airborne], self.airborne | np.maximum.accumulate(up)[:-1]])
            hit = np.nonzero((zz <= 0.0) & before)[0]
            if hit.size:
                self.contact_s = float(t[hit[0]])
        self.airborne = self.airborne or bool(up.any())

    def _fault(self, t, pos, vel, err, ref_z):
        f = self.fault
        after = t >= f["t_f"]
        if after.any():
            z = pos[after, 2]
            if f["z_f"] is None:
                f["z_f"] = float(z[0])
            j = int(np.argmin(z))
            over = z - ref_z[after]
            if z[j] < f["z_min"] or math.isnan(z[j]):     # a new lowest point: the overshoot counts from it
                f["z_min"], f["over"] = float(z[j]), float(np.max(over[j:]))
            else:
                f["over"] = _max(f["over"], over)
            f["down"] = _max(f["down"], -vel[after, 2])
            f["ex_x"] = _max(f["ex_x"], np.abs(err[after, 0]))
            f["ex_y"] = _max(f["ex_y"], np.abs(err[after, 1]))
        post = t >= f["t_on"]
        if post.any():
            tp = t[post]
            e, v = err[post], vel[post]
            ok = (_norm(e[:, 0], e[:, 1], e[:, 2]) < f["p"]) & (_norm(v[:, 0], v[:, 1], v[:, 2]) < f["v"])
            bad = np.nonzero(~ok)[0]
            if bad.size:       # settled from the sample after the last bad one (perhaps in the next chunk)
                f["rec"] = float(tp[bad[-1] + 1]) if bad[-1] + 1 < len(tp) else _PENDING
            elif f["rec"] is None or f["rec"] is _PENDING:
                f["rec"] = float(tp[0])
            f["last_ok"] = bool(ok[-1])

    def result(self) -> dict:
        m: dict = {}
        for i, a in enumerate("xyz"):
            m[f"rmse_{a}"] = math.sqrt(self.sq[i] / self.n_win) if self.n_win else float("nan")
        for i, a in enumerate(("roll", "pitch", "yaw")):
            m[f"rmse_{a}"] = math.degrees(math.sqrt(self.sq[3 + i] / self.n_win)) if self.n_win else float("nan")
        if "q_w" in self.names:
            m["rmse_thrust_axis"] = math.degrees(math.sqrt(self.sq[6] / self.n_win)) if self.n_win else float("nan")
        if self.n < 2:                                        # np.gradient of one sample is undefined
            raise ValueError("metrics need at least two log samples")
        v = self.v_tail                                       # the last sample: backward difference
        self._acc_peaks((v[1:2] - v[0:1]) / self.dt_log)
        pk = self.peak
        m["peak_speed"] = pk["speed"]
        for a in "xyz":
            m[f"peak_speed_{a}"] = pk[f"speed_{a}"]
            m[f"peak_acc_{a}"] = pk[f"acc_{a}"]
        m["peak_acc_h"] = pk["acc_h"]
        m["peak_roll"] = math.degrees(pk["roll"])
        m["peak_tilt"] = math.degrees(pk["tilt"])
        m["max_error"] = pk["error"]
        m["track_loss_s"] = self.track_loss_s
        m["cmd_increment_N"] = self.cmd_sum / self.cmd_n if self.cmd_n else 0.0
        m["mixer_saturated_share"] = self.sat_n / self.n if "mix_sat" in self.names else 0.0
        m["min_z"] = self.min_z
        first = [s for s in (self.contact_s, self.bad_s) if s is not None]
        m.update(finite=self.first_bad is None, crashed=bool(first), crash_s=min(first) if first else None)
        f = self.fault
        if f is not None and f["z_f"] is not None:
            contact = f["z_min"] <= 0.0
            settled = f["last_ok"] and f["rec"] is not None and f["rec"] is not _PENDING
            rec = float(f["rec"] - f["t_on"]) if settled and not contact else None
            m.update({"fault_start_s": f["t_f"], "fault_duration_s": f["dur"], "descent": f["z_f"] - f["z_min"],
                      "peak_down_speed": f["down"], "excursion_x": f["ex_x"], "excursion_y": f["ex_y"],
                      "overshoot": max(0.0, f["over"]), "ground_contact": bool(contact), "recovery_s": rec,
                      "recovered": rec is not None})
        return m


def flight_metrics(res: SimResult, sc: Scenario) -> dict:
    """The metrics of a flight held in memory (one chunk)."""
    acc = FlightMetrics(sc, res.names)
    acc.add(res.t, res.log)
    return acc.result()
