"""Is a maneuver within the vehicle's reach at all? A verdict from the truth plant alone, before any flight.

A campaign that draws heavy vehicles with weak, slow motors will draw some that no controller can fly
through a scenario: counting them as control failures says nothing about the laws. This module decides,
from the truth vehicle and the scenario (its reference, mean wind, payload and shutdown) and nothing a
controller does, whether the flight is physically possible:

* **Thrust.** The thrust vector the reference needs, ``f(t) = m (a_ref + g e3) + c * v_ref - gust_mean``
  (earth frame, z up; ``m`` the largest mass of the flight with its payload, ``c`` the linear drag per
  earth axis, the gust's mean force, which pushes), against the most thrust the motors give while holding
  attitude: no roll, pitch or yaw torque needs every motor at the same thrust, so ``T_avail = 4 F_max
  min_i thrust_scale_i`` (a weak motor caps the others; the yaw drag is far too weak to balance a yaw
  torque). Feasible when ``max |f| <= (1 - THRUST_MARGIN) T_avail``: some thrust stays for attitude
  control at the peak, the share both controllers keep (``T_max_frac``). The tilt it needs,
  ``acos(f_z / |f|)``, is reported beside it.
* **Motor bandwidth.** The needed thrust vector turns and grows at the relative rate ``|f'| / |f|``
  (1/s; a thrust direction turning at ``W`` rad/s gives ``W``), differenced over RATE_WINDOW_S = 0.1 s
  (several motor time constants: a reference whose acceleration jumps, as at the end of a circle's ramp,
  asks for a thrust step, which any motor meets with a transient; what must be kept up is the sustained
  rate). An attitude loop that follows it needs a crossover of about twice that rate, and a loop closed
  over a first-order motor lag ``tau`` keeps 45 deg of phase margin only up to a crossover of about
  ``1 / (2 tau)``: feasible when ``max |f'|/|f| * tau <= RATE_TAU_MAX = 0.25``.
* **Shutdown.** With all motors off for ``t_off`` at height ``h``: the first-order lag delays the loss and
  the return of thrust by ``tau`` each but conserves the impulse, so the vehicle loses what a free fall of
  ``t_off`` gives and then brakes at ``a_up = (1 - THRUST_MARGIN) T_avail / m - g``:
  ``drop = g t_off^2 / 2 + (g t_off)^2 / (2 a_up)``. Feasible when ``a_up > 0`` and ``drop < h``. Drag is
  ignored (it helps: the bound errs toward infeasible by its share, about a tenth of the drop at 0.5 s).

Every figure is a pure function of its arguments (tests/test_feasibility.py works them by hand).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from mbd.core import libm
from mbd.sim.scenario import Scenario, reference

THRUST_MARGIN = 0.1         # share of the available thrust kept for attitude control at the peak
RATE_TAU_MAX = 0.25         # the reference's relative rate times the motor time constant, at most
SAMPLE_S = 0.01             # the reference sampled at 100 Hz
RATE_WINDOW_S = 0.1         # the needed thrust differenced over this window for its rate


@dataclass(frozen=True)
class Feasibility:
    thrust_ratio: float     # peak needed thrust / available thrust (attitude held)
    tilt_deg: float         # peak tilt of the needed thrust vector
    rate_tau: float         # peak relative rate of the needed thrust vector times the motor time constant
    drop_ratio: float       # height lost to a shutdown / height above the ground (0: no shutdown)
    feasible: bool

    def row(self) -> dict:
        """The campaign row's columns (dotted names: facts of the draw, not flight metrics; inf as None)."""
        num = {"thrust_ratio": self.thrust_ratio, "tilt_deg": self.tilt_deg, "rate_tau": self.rate_tau,
               "drop_ratio": self.drop_ratio}
        return {"feasible": self.feasible,
                **{f"feasibility.{k}": (v if math.isfinite(v) else None) for k, v in num.items()}}


def available_thrust(F_max: float, scales) -> float:
    """Most collective thrust with no torque about any axis: every motor at the weakest one's maximum."""
    scales = list(scales)
    return len(scales) * F_max * min(scales)


def needed_thrust(m: float, g: float, vel: np.ndarray, acc: np.ndarray, drag=(0.0, 0.0, 0.0),
                  gust_N=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(n, 3) thrust vectors that make the reference's acceleration against gravity, drag and the mean gust."""
    f = m * (np.asarray(acc, dtype=float) + np.array([0.0, 0.0, g]))
    return f + np.asarray(drag, dtype=float) * np.asarray(vel, dtype=float) - np.asarray(gust_N, dtype=float)


def relative_rate(f: np.ndarray, dt: float, window: float = RATE_WINDOW_S) -> float:
    """Peak ``|f'| / |f|`` of vectors sampled every ``dt``: the difference over ``window`` (a whole number of
    samples) against the mean of its two ends."""
    k = max(1, int(round(window / dt)))
    if len(f) <= k:
        return 0.0
    fd = (f[k:] - f[:-k]) / (k * dt)
    mid = 0.5 * (f[k:] + f[:-k])
    return float(np.max(np.linalg.norm(fd, axis=1) / np.maximum(np.linalg.norm(mid, axis=1), 1e-9)))


def shutdown_drop(m: float, g: float, T_avail: float, off_s: float) -> float:
    """Height lost to an all-motor shutdown of ``off_s`` before the vehicle is stopped (inf: it cannot brake)."""
    if off_s <= 0.0:
        return 0.0
    a_up = (1.0 - THRUST_MARGIN) * T_avail / m - g
    if a_up <= 0.0:
        return math.inf
    v = g * off_s
    return 0.5 * g * off_s ** 2 + v * v / (2.0 * a_up)


def assess(truth: Mapping[str, float], t: np.ndarray, vel: np.ndarray, acc: np.ndarray, *,
           gust_N=(0.0, 0.0, 0.0), payload_kg: float = 0.0, shutdown_s: float = 0.0,
           height_m: float = math.inf, lost_motors=()) -> Feasibility:
    """The verdict for a truth vehicle (plain names: m, g, F_max, tau_motor, thrust_scale_1..N, c1..c3)
    following a reference sampled at times ``t`` (velocity and acceleration, earth frame); ``lost_motors``
    (numbers) give no thrust."""
    m_max = truth["m"] + max(0.0, payload_kg)
    g = truth["g"]
    n = sum(1 for k in truth if k.startswith("thrust_scale_"))
    scales = [truth[f"thrust_scale_{i}"] for i in range(1, n + 1) if i not in lost_motors]   # the running ones
    T_avail = available_thrust(truth["F_max"], scales)
    f = needed_thrust(m_max, g, vel, acc, (truth["c1"], truth["c2"], truth["c3"]), gust_N)
    norm = np.linalg.norm(f, axis=1)
    thrust_ratio = float(np.max(norm)) / T_avail
    tilt = float(np.degrees(np.max(libm.arccos(np.clip(f[:, 2] / np.maximum(norm, 1e-9), -1.0, 1.0)))))
    dt = float(t[1] - t[0]) if len(t) > 1 else SAMPLE_S
    rate_tau = relative_rate(f, dt) * truth["tau_motor"]
    drop = shutdown_drop(truth["m"], g, T_avail, shutdown_s)
    drop_ratio = drop / height_m if shutdown_s > 0 else 0.0
    ok = thrust_ratio <= 1.0 - THRUST_MARGIN and rate_tau <= RATE_TAU_MAX and drop_ratio < 1.0
    return Feasibility(thrust_ratio, tilt, rate_tau, drop_ratio, bool(ok))


def scenario_feasibility(sc: Scenario, truth: Mapping[str, float]) -> Feasibility:
    """:func:`assess` for a scenario as flown (mbd.sim.scenario.Scenario): its reference sampled at 100 Hz,
    its gust's mean force (when enabled), its largest payload, its first motor fault: of every motor, a
    shutdown at the reference height; of some, those motors' thrust lost for the flight."""
    t = np.append(np.arange(0.0, sc.duration_s, SAMPLE_S), sc.duration_s)
    ref = reference(sc, t)
    gust = sc.data.get("gust", {})
    gust_N = gust.get("mean_N", (0.0, 0.0, 0.0)) if gust.get("enabled", False) else (0.0, 0.0, 0.0)
    payload, top = 0.0, 0.0
    for ev in sorted(sc.data.get("payload", []), key=lambda e: e["time_s"]):
        payload += ev["mass_kg"]
        top = max(top, payload)
    faults = sc.faults
    n = sum(1 for k in truth if k.startswith("thrust_scale_"))
    every = bool(faults) and set(faults[0]["motors"]) >= set(range(1, n + 1))
    off = faults[0]["duration_s"] if every else 0.0
    lost = tuple(faults[0]["motors"]) if faults and not every else ()
    height = math.inf
    if faults:
        i = min(int(np.searchsorted(t, faults[0]["start_s"])), len(t) - 1)
        height = float(ref["pos"][i, 2])
    return assess(truth, t, ref["vel"], ref["acc"], gust_N=gust_N, payload_kg=top, shutdown_s=off,
                  height_m=height, lost_motors=lost)
