"""INDI attitude loop, 400 Hz: incremental nonlinear dynamic inversion with synchronised filtering.

Implemented from E. J. J. Smeur, Q. P. Chu and G. C. H. E. de Croon, "Adaptive Incremental Nonlinear
Dynamic Inversion for Attitude Control of Micro Air Vehicles", J. Guidance, Control, and Dynamics 39(3),
2016, doi:10.2514/1.G001490 (sections on the INDI law and on filtering the angular acceleration and the
actuator state with the same filter), checked against the public implementations of its authors:
Paparazzi's ``sw/airborne/firmwares/rotorcraft/stabilization/stabilization_indi_simple.c`` (paparazzi/
paparazzi; PR #1207 "INDI simplified" by E. Smeur) with its filters in ``sw/airborne/filters/
low_pass_filter.h``, the Crazyflie's ``src/modules/src/controller/controller_indi.c`` (bitcraze/
crazyflie-firmware, E. Smeur and A. Paraense), and the torque form of ArduPilot PR #20511
(``tau_ref = tau_0 + I_v (v - alpha_0)``). docs/your-own-controller.md walks through it.

With the body rates w (gyro), the attitude q, the set-point q_d (``sp_q_*``) and thrust T (``sp_thrust``)
of the position loop, per body axis (roll/pitch gains on x and y, yaw gains on z):

    attitude error   e  = rotvec(q^-1 (x) q_d'),   q_d' = PX4's reduced attitude of q_d (yaw weight yaw_w)
    rate set-point   w_sp = clamp(K_att e + W(q) Thetad_d, +-rate_max)   (Thetad_d: sp_phid, sp_thetad, sp_psid)
    outer law        nu = clamp(K_rate (w_sp - w), +-nu_max)              (desired angular acceleration)
    filtered rates   w_f = H(w),  wdot_f[k] = (w_f[k] - w_f[k-1]) / L     (differentiated after the filter)
    actuator state   tau_a = A(tau_c): the nominal first-order motor lag (tau_motor) of the torques commanded,
                     taken as its mean over the last period, then  tau_f = H(tau_a)   (the same filter H)
    increment        tau_req = tau_f + J (nu - wdot_f)                    (= u_f + G^-1 (nu - wdot_f))
    allocation       F = allocate(T, tau_req) (models/allocation.py), tau_c = the torque of F for the next step

H is the second-order low-pass ``w_f^2 / (s^2 + 2 zeta_f w_f s + w_f^2)``, discretised by the bilinear
transform pre-warped at ``w_f`` (Paparazzi's ``init_second_order_low_pass``; Butterworth at zeta_f = 0.7071).

Why in torque space: G = J^-1 B (B the airframe's torque per motor thrust, from the rotor geometry) and
the allocation solves ``[1..1; B] F = [T; tau]``, so ``B F_f + J (nu - wdot_f)`` mixed with T is the paper's
``u_f + G^-1 (nu - wdot_f)`` with the collective thrust taken from the position loop (as Paparazzi passes its
thrust through); filter and lag are linear and the motors share one lag, so filtering the three torques is
filtering the motors' thrusts and mapping them (tests/test_indi.py checks this per motor). The law therefore
holds no per-motor state; motor count and geometry enter only through the allocation.

Why the mean of the lag over the period (Paparazzi takes its end value): the finite difference of the
filtered rates is the filter applied to ``(w[k] - w[k-1]) / L``, the mean angular acceleration over the last
period, which the mean torque of that period produced: the two filtered signals are then the same samples
of the same physics, with no half-step skew.

Not implemented from the paper: the online (LMS) estimate of G (adaptive INDI); G comes from the nominal
model. The propeller spin-up term G2 is zero here: the plant's yaw torque is c_tau times thrust and it has
no rotor inertia.
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca

from mbd.core.blocks import DiscreteBlock, Signal, Symbols, pack, vec3
from mbd.core.params import gain, limit, switch
from mbd.models.common import (MEAS_ATT_QUAT, SETPOINT_QUAT, allocate_nominal, counter_state, lag_response, motor_commands,
                               motor_health, nominal, nominal_geometry)
from mbd.models.controllers import Law
from mbd.models.math3d import (
    clamp,
    euler_rate_matrix,
    quat_conj,
    quat_euler_trig,
    quat_mul,
    quat_normalised,
    reduced_attitude_setpoint,
    rotation_vector,
)
from mbd.models.allocation import MIXERS
from mbd.models.pid import pid_position

HERE = Path(__file__).resolve().parent

PERIOD_S = 0.0025

PARAMS = (
    gain("K_att_rp", "1/s", 0.0, 100.0, "attitude P (rate set-point per rad of error), roll and pitch",
         (1.0, 30.0, "log")),
    gain("K_att_y", "1/s", 0.0, 100.0, "attitude P, yaw", (0.5, 15.0, "log")),
    gain("yaw_w", "1", 0.0, 1.0, "weight of the yaw error against roll/pitch (PX4's reduced attitude)",
         (0.05, 1.0, "lin")),
    gain("rate_max_rp", "rad/s", 0.1, 50.0, "body-rate set-point limit, roll and pitch", (1.0, 15.0, "log")),
    gain("rate_max_y", "rad/s", 0.1, 50.0, "body-rate set-point limit, yaw", (0.5, 8.0, "log")),
    gain("K_rate_rp", "1/s", 0.0, 1000.0, "rate P (desired angular acceleration per rad/s), roll and pitch",
         (3.0, 100.0, "log")),
    gain("K_rate_y", "1/s", 0.0, 1000.0, "rate P, yaw", (1.0, 60.0, "log")),
    gain("omega_f", "rad/s", 1.0, 1000.0, "cut-off of the second-order filter H of gyro and actuator state",
         (15.0, 200.0, "log")),
    gain("zeta_f", "1", 0.2, 2.0, "damping of the filter H (0.7071: Butterworth)", (0.4, 1.2, "lin")),
    limit("nu_max", "rad/s^2", 1.0, 1e5, "clamp of the desired angular acceleration"),
    switch("mixer", MIXERS, "priorities", "allocation: plain clipping or PX4's sequential desaturation (4a)"),
) + nominal("Jxx", "Jyy", "Jzz", "F_max", "tau_motor")

# the filter's memory per channel (direct form I: the last two inputs and outputs)
TAPS = ("in1", "in2", "out1", "out2")


def _filter_states(prefix: str, unit: str, what: str):
    return tuple(s for tap in TAPS for s in vec3(f"{prefix}_{tap}", unit, f"filter of the {what}, {tap}"))


STATES = ((counter_state(),)
          + vec3("tau_c", "N*m", "torque of the last motor commands (after the allocation)")
          + vec3("tau_a", "N*m", "actuator model: the motors' torque at the end of the last period")
          + _filter_states("wf", "rad/s", "gyro")
          + _filter_states("tf", "N*m", "actuator torque"))


def outputs():
    """The block's outputs: the airframe's motor commands first, then what the law computed."""
    return (motor_commands() + vec3("rate_sp", "rad/s", "body-rate set-point")
           + vec3("nu", "rad/s^2", "desired angular acceleration (outer law)")
           + vec3("wdot_f", "rad/s^2", "filtered angular acceleration (differenced after H)")
           + vec3("tau_f", "N*m", "filtered actuator torque (the same H)")
           + vec3("dtau", "N*m", "INDI increment J (nu - wdot_f)")
            + vec3("tau", "N*m", "achievable torque after the allocation")
            + (Signal("mix_sat", "1", "allocation saturated"),))


def _axis(rp, y):
    return ca.vertcat(rp, rp, y)


def lowpass2_coefficients(omega, zeta, L):
    """``(b0, b1, b2, a1, a2)`` of ``H(s) = omega^2 / (s^2 + 2 zeta omega s + omega^2)`` by the bilinear
    transform pre-warped at omega: ``K = tan(omega L / 2)`` (Paparazzi's ``init_second_order_low_pass``
    with ``Q = 1 / (2 zeta)``). Parameters only: derived once, not per step."""
    K = ca.tan(omega * L / 2)
    n = K * K + 2 * zeta * K + 1
    b0 = K * K / n
    return b0, 2 * b0, b0, 2 * (K * K - 1) / n, (K * K - 2 * zeta * K + 1) / n


def lowpass2(x, taps, coef):
    """One step of the filter in direct form I: ``y = b0 x + b1 x1 + b2 x2 - a1 y1 - a2 y2``."""
    b0, b1, b2, a1, a2 = coef
    x1, x2, y1, y2 = taps
    return b0 * x + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2


def _taps(X, prefix):
    return tuple(X.v(*[f"{prefix}_{tap}_{a}" for a in "xyz"]) for tap in TAPS)


def _tap_values(prefix, x, taps, y):
    """Next filter memory: the input and output of this step shift in."""
    new = {"in1": x, "in2": taps[0], "out1": y, "out2": taps[2]}
    return {f"{prefix}_{tap}_{a}": new[tap][i] for tap in TAPS for i, a in enumerate("xyz")}


def rate_setpoint(P, q, U):
    """Reduced attitude error as a rotation vector, its P, plus the set-point's Euler rates in body axes."""
    q_d = reduced_attitude_setpoint(q, quat_normalised(U.v("sp_q_w", "sp_q_x", "sp_q_y", "sp_q_z")), P["yaw_w"])
    e = rotation_vector(quat_mul(quat_conj(q), q_d))
    w_ff = euler_rate_matrix(quat_euler_trig(q)) @ U.v("sp_phid", "sp_thetad", "sp_psid")
    rmax = _axis(P["rate_max_rp"], P["rate_max_y"])
    return clamp(_axis(P["K_att_rp"], P["K_att_y"]) * e + w_ff, -rmax, rmax)


def indi_attitude() -> DiscreteBlock:
    OUTPUTS = outputs()
    X, U, P = (Symbols("x", STATES), Symbols("u", SETPOINT_QUAT + MEAS_ATT_QUAT + motor_health()),
               Symbols("p", PARAMS + nominal_geometry()))
    L = PERIOD_S
    first = X["k"] == 0
    w = U.v("meas_gyro_x", "meas_gyro_y", "meas_gyro_z")
    q = quat_normalised(U.v("meas_q_w", "meas_q_x", "meas_q_y", "meas_q_z"))
    w_sp = rate_setpoint(P, q, U)
    nu = clamp(_axis(P["K_rate_rp"], P["K_rate_y"]) * (w_sp - w), -P["nu_max"], P["nu_max"])

    coef = lowpass2_coefficients(P["omega_f"], P["zeta_f"], L)
    # gyro: the first step starts the filter at rest on the current rate (no step into the derivative)
    wt = tuple(ca.if_else(first, w, t) for t in _taps(X, "wf"))
    w_f = lowpass2(w, wt, coef)
    wdot_f = (w_f - wt[2]) / L
    # actuator state: the nominal lag of the torques commanded at the last step, its mean over the period
    tau_c, tau_a = X.v("tau_c_x", "tau_c_y", "tau_c_z"), X.v("tau_a_x", "tau_a_y", "tau_a_z")
    tau_a_end, tau_a_mean = lag_response(tau_c, tau_a, L, P["tau_motor"])
    tt = _taps(X, "tf")
    tau_f = lowpass2(tau_a_mean, tt, coef)

    J = ca.vertcat(P["Jxx"], P["Jyy"], P["Jzz"])
    dtau = J * (nu - wdot_f)
    F_cmd, tau_ach, sat = allocate_nominal(U["sp_thrust"], tau_f + dtau, P, U, P["mixer"])

    vals = {"k": X["k"] + 1, **{f"tau_c_{a}": tau_ach[i] for i, a in enumerate("xyz")},
            **{f"tau_a_{a}": tau_a_end[i] for i, a in enumerate("xyz")},
            **_tap_values("wf", w, wt, w_f), **_tap_values("tf", tau_a_mean, tt, tau_f)}
    x_next = pack(STATES, vals, "indi states")
    outs = {"rate_sp": w_sp, "nu": nu, "wdot_f": wdot_f, "tau_f": tau_f, "dtau": dtau, "tau": tau_ach}
    y = pack(OUTPUTS, {**{s.name: F_cmd[i] for i, s in enumerate(OUTPUTS[:F_cmd.shape[0]])},
                       **{f"{n}_{a}": v[i] for n, v in outs.items() for i, a in enumerate("xyz")}, "mix_sat": sat},
             "indi outputs")
    step = ca.Function("indi_step", [X.vec, U.vec, P.vec], [x_next, y], ["x", "u", "p"], ["x_next", "y"])
    return DiscreteBlock("indi", U.table, OUTPUTS, STATES, P.table,
                         "INDI attitude loop (Smeur, Chu, de Croon 2016) with PX4's allocation",
                         period_s=PERIOD_S, step=step)


# The whole registration of this law: the PID position loop (models/pid.py) feeding the INDI attitude loop,
# which commands the motors (the last block). A project flies it by naming this module (or a copy of this
# file, as `mbd init` writes one) in its [tool.mbd] models.
LAWS = (
    Law("indi", "PID position + INDI attitude (Smeur 2016)", (pid_position, indi_attitude),
        HERE / "params" / "gains_indi.toml", short="INDI", color="tab:green", setpoint_color="darkgreen",
        sections=(("pid_pos", "the PID baseline's position loop (mbd.models.pid), set-point mapping (section 3)"),
                  ("indi", "Smeur, Chu, de Croon 2016: INDI with synchronised filtering of the angular "
                           "acceleration and the actuator state; mixer (section 2 mixing, 4a priorities)")),
        design_map=(("INDI attitude loop (Smeur et al. 2016)", "`models/indi.py`",
                     "`indi/indi*_math.c`: `*_indi_step`"),)),
)
