"""FNTSM-TDE attitude loop, 400 Hz (design page section 4, refinements 4a).

Per axis j: nonsingular terminal surface ``s = e + beta_a sig(ed)^gamma_a``
(Eq. 21), fast TSM reaching law (Eq. 23), commanded Euler acceleration

    w_cmd = Thetadd_d + sig(ed)^(2-gamma_a) / (beta_a gamma_a) + k1 s + k2 sig(s)^rho_a

(Thetadd_d = 0: the set-point accelerations are not differenced) and the
time-delay estimate in one of four forms (switch ``att_form``):

0. per-axis Euler (paper-literal Eq. 27 with W = I):
   ``tau = J_bar w_cmd + lowpass(tau_mem - J_bar Thetadd_meas)``
1. Euler vector form: ``tau = J_bar W (w_cmd - Thetadd_meas) + tau_mem`` (section 4)
2. body rates (4a): ``tau = J_bar (W w_cmd + Wdot Thetad - wdot_meas) + tau_mem``
3. quaternion (design page section 8, README "The quaternion attitude loop"): the same surface and
   reaching law per *body* axis on the rotation vector ``e`` of ``q^-1 q_d`` (q_d with roll/pitch
   priority, PX4's reduced attitude and yaw weight ``yaw_w``) and ``ed = R(q_e) w_d - w``; the TDE on
   body rates as in 2. No Euler angle is used.

``tau_mem`` is the achievable torque of the last motor commands after the
mixer, optionally through the motor-lag model, and the estimate
``tau_mem - J_bar (measured acceleration)`` is low-passed.
"""
from __future__ import annotations

import casadi as ca

from mbd.core.blocks import DiscreteBlock, Signal, Symbols, pack, vec3
from mbd.core.params import gain, limit, switch
from mbd.models.common import (
    MEAS_ATT_EULER,
    SETPOINT_BODY_RATES,
    SETPOINT_QUAT,
    counter_state,
    lag_model_switch,
    allocate_nominal,
    lag_response,
    motor_commands,
    motor_health,
    nominal,
    nominal_effectiveness,
    nominal_geometry,
)
from mbd.models.math3d import (
    abs_pow_pair,
    euler_rate_matrix,
    euler_rate_matrix_dot,
    euler_rates_from_body,
    lowpass_alpha,
    quat_conj,
    quat_euler_trig,
    quat_mul,
    quat_normalised,
    quat_rotate,
    reduced_attitude_setpoint,
    rotation_vector,
    sig_pow,
    wrap_angle,
)
from mbd.models.airframe import motor_time_constants, n_motors
from mbd.models.allocation import MIXERS
from mbd.models.vehicle import motor_torques

PERIOD_S = 0.0025
ATT_FORMS = ("euler_axis", "euler_vector", "body_rates", "quaternion")
FORM_EULER_AXIS, FORM_EULER_VECTOR, FORM_BODY_RATES, FORM_QUATERNION = range(4)

PARAMS = (
    gain("beta_a_rp", "s^gamma", 1e-4, 10.0, "surface gain beta_a, roll and pitch", (0.01, 1.0, "log")),
    gain("beta_a_y", "s^gamma", 1e-4, 10.0, "surface gain beta_a, yaw", (0.01, 1.0, "log")),
    gain("gamma_a", "1", 1.01, 1.99, "surface exponent, 1 < gamma_a < 2", (1.1, 1.9, "lin")),
    gain("k1_rp", "1/s^2", 0.0, 1e4, "linear reaching gain, roll and pitch", (5.0, 2000.0, "log")),
    gain("k1_y", "1/s^2", 0.0, 1e4, "linear reaching gain, yaw", (1.0, 500.0, "log")),
    gain("k2_rp", "rad^(1-rho)/s^2", 0.0, 1e4, "power reaching gain, roll and pitch", (1.0, 1000.0, "log")),
    gain("k2_y", "rad^(1-rho)/s^2", 0.0, 1e4, "power reaching gain, yaw", (0.5, 300.0, "log")),
    gain("rho_a", "1", 0.05, 0.99, "reaching-law exponent, 0 < rho_a < 1", (0.3, 0.95, "lin")),
    # 0 < J_bar < 2 J (unfiltered TDE); tuned below 2 x 0.7 J: 0.0075 (Jxx 0.0056) and 0.014 kg m^2 (Jzz 0.0104).
    # The service ranges reach 0.5 J, where J_bar / J may exceed 2: the estimate here is low-passed over
    # tau_tde_a >> L, which the raw bound does not cover, and the campaigns show no failures there (README)
    gain("J_bar_rp", "kg*m^2", 1e-6, 10.0, "TDE inertia gain, roll and pitch (0 < J_bar < 2 J)",
         (0.002, 0.0075, "lin")),
    gain("J_bar_y", "kg*m^2", 1e-6, 10.0, "TDE inertia gain, yaw", (0.004, 0.014, "lin")),
    gain("tau_tde_a", "s", 0.0, 0.5, "low-pass time constant of the estimate (0: none)", (0.0005, 0.3, "log")),
    limit("wcmd_max", "rad/s^2", 1.0, 1e5, "clamp of the commanded angular acceleration"),
    gain("That_max", "N*m", 0.0, 100.0, "clamp of the torque estimate (bounds its growth while the motors "
         "cannot respond, e.g. shut down)", (0.02, 1.0, "log")),
    gain("yaw_w", "1", 0.0, 1.0, "quaternion form: weight of the yaw error against roll/pitch (PX4's yaw_w)",
         (0.05, 1.0, "lin")),
    switch("att_form", ATT_FORMS, "quaternion", "error and TDE form: per-axis Euler (Eq. 27, W = I), Euler "
           "vector (section 4), body rates (4a) or quaternion (body-axis errors from quaternions, section 8)"),
    lag_model_switch("torques"),
    switch("mixer", MIXERS, "priorities", "allocation: plain clipping or PX4's sequential desaturation (4a)"),
) + nominal("l", "F_max", "tau_motor")


def params():
    """The block's parameters: the gains above and the nominal geometry of the airframe's rotors."""
    return PARAMS + nominal_geometry()


def motor_memory():
    """The last command and the motor-lag model of each of the airframe's motors."""
    n = n_motors()
    return (tuple(Signal(f"Fc_prev_{i}", "N", f"last command, motor {i}") for i in range(1, n + 1))
            + tuple(Signal(f"F_lag_{i}", "N", f"motor-lag model, motor {i}") for i in range(1, n + 1)))


def states():
    return ((counter_state(),) + motor_memory()
            + vec3("w_prev", "rad/s", "body rates at the last step")
            + (Signal("thd_prev_phi", "rad/s", "Euler roll rate measured at the last step"),
               Signal("thd_prev_theta", "rad/s", "Euler pitch rate measured at the last step"),
               Signal("thd_prev_psi", "rad/s", "Euler yaw rate measured at the last step"))
            + vec3("That", "N*m", "filtered TDE estimate"))


def outputs():
    return (motor_commands() + (Signal("s_phi", "rad", "surface, roll (quaternion form: body x)"),
                                Signal("s_theta", "rad", "surface, pitch (quaternion form: body y)"),
                                Signal("s_psi", "rad", "surface, yaw (quaternion form: body z)"))
            + vec3("tau", "N*m", "achievable torque after the allocation")
            + (Signal("mix_sat", "1", "allocation saturated"),))


def _axis(rp, y):
    return ca.vertcat(rp, rp, y)


def motor_memory_next(X, P, L, first, F_now):
    """Next values of the motor memory states after commanding ``F_now``."""
    n = F_now.shape[0]
    Fc = X.v(*[f"Fc_prev_{i}" for i in range(1, n + 1)])
    Fl = X.v(*[f"F_lag_{i}" for i in range(1, n + 1)])
    lag_end, _ = lag_response(Fc, Fl, L, motor_time_constants(P, n))
    F_lag_next = ca.if_else(first, F_now, lag_end)
    vals = {f"Fc_prev_{i + 1}": F_now[i] for i in range(n)}
    vals.update({f"F_lag_{i + 1}": F_lag_next[i] for i in range(n)})
    return vals


def fntsm_tde_attitude() -> DiscreteBlock:
    n, STATES, OUTPUTS, PARAMS = n_motors(), states(), outputs(), params()
    X, U, P = Symbols("x", STATES), Symbols("u", SETPOINT_QUAT + SETPOINT_BODY_RATES + MEAS_ATT_EULER
                                            + motor_health()), Symbols("p", PARAMS)
    L = PERIOD_S
    first = X["k"] == 0
    th = U.v("meas_phi", "meas_theta", "meas_psi")
    # sines and cosines of roll and pitch from the measured quaternion: no trigonometric call
    q = quat_normalised(U.v("meas_q_w", "meas_q_x", "meas_q_y", "meas_q_z"))
    trig = quat_euler_trig(q)
    w = U.v("meas_gyro_x", "meas_gyro_y", "meas_gyro_z")
    thd = euler_rates_from_body(trig, w)
    form = P["att_form"]
    quat = form == FORM_QUATERNION
    e_eul = U.v("sp_phi", "sp_theta", "sp_psi") - th
    e_eul[2] = wrap_angle(e_eul[2])
    ed_eul = U.v("sp_phid", "sp_thetad", "sp_psid") - thd
    # quaternion form: body-axis errors, the set-point's rate turned into the body axes
    q_d = reduced_attitude_setpoint(q, quat_normalised(U.v("sp_q_w", "sp_q_x", "sp_q_y", "sp_q_z")), P["yaw_w"])
    q_e = quat_mul(quat_conj(q), q_d)
    e_q = rotation_vector(q_e)
    ed_q = quat_rotate(q_e, U.v("sp_w_x", "sp_w_y", "sp_w_z")) - w
    e, ed = ca.if_else(quat, e_q, e_eul), ca.if_else(quat, ed_q, ed_eul)
    beta, gam = _axis(P["beta_a_rp"], P["beta_a_y"]), P["gamma_a"]
    k1, k2 = _axis(P["k1_rp"], P["k1_y"]), _axis(P["k2_rp"], P["k2_y"])
    # |ed|^gamma and |ed|^(2 - gamma) from one logarithm (sig(x)^r = sign(x) |x|^r)
    ed_g, ed_2mg = abs_pow_pair(ed, gam)
    s = e + beta * ca.copysign(ed_g, ed)
    w_cmd = ca.copysign(ed_2mg, ed) / (beta * gam) + k1 * s + k2 * sig_pow(s, P["rho_a"])
    w_cmd = ca.fmin(ca.fmax(w_cmd, -P["wcmd_max"]), P["wcmd_max"])
    Jb = _axis(P["J_bar_rp"], P["J_bar_y"])

    W = euler_rate_matrix(trig)
    thdd_meas = (thd - X.v("thd_prev_phi", "thd_prev_theta", "thd_prev_psi")) / L
    wdot_meas = (w - X.v("w_prev_x", "w_prev_y", "w_prev_z")) / L
    # command and measured acceleration, both mapped to torque axes (the quaternion form is in them)
    cmd_body = ca.if_else(form == FORM_EULER_AXIS, w_cmd,
                          ca.if_else(form == FORM_EULER_VECTOR, W @ w_cmd,
                                     ca.if_else(quat, w_cmd, W @ w_cmd + euler_rate_matrix_dot(trig, thd) @ thd)))
    acc_body = ca.if_else(form == FORM_EULER_AXIS, thdd_meas,
                          ca.if_else(form == FORM_EULER_VECTOR, W @ thdd_meas, wdot_meas))

    # memory: what the last commands delivered; F_now is known only after mixing,
    # so the estimate uses the stored states (not the output of this step)
    Fc = X.v(*[f"Fc_prev_{i}" for i in range(1, n + 1)])
    Fl = X.v(*[f"F_lag_{i}" for i in range(1, n + 1)])
    _, lag_mean = lag_response(Fc, Fl, L, motor_time_constants(P, n))
    F_seen = ca.if_else(P["lag_model"] == 1, lag_mean, Fc)
    B = nominal_effectiveness(P)
    tau_mem = motor_torques(F_seen, B)
    alpha = lowpass_alpha(L, P["tau_tde_a"])
    That_prev = X.v("That_x", "That_y", "That_z")
    That = ca.if_else(first, ca.DM.zeros(3), That_prev + alpha * ((tau_mem - Jb * acc_body) - That_prev))
    That = ca.fmin(ca.fmax(That, -P["That_max"]), P["That_max"])
    tau_req = Jb * cmd_body + That

    F_cmd, tau_ach, sat = allocate_nominal(U["sp_thrust"], tau_req, P, U, P["mixer"])
    mem_vals = motor_memory_next(X, P, L, first, F_cmd)
    vals = {"k": X["k"] + 1, **mem_vals,
            "w_prev_x": w[0], "w_prev_y": w[1], "w_prev_z": w[2],
            "thd_prev_phi": thd[0], "thd_prev_theta": thd[1], "thd_prev_psi": thd[2],
            "That_x": That[0], "That_y": That[1], "That_z": That[2]}
    x_next = pack(STATES, vals, "fntsm_tde states")
    y = pack(OUTPUTS, {**{f"cmd_F_{i + 1}": F_cmd[i] for i in range(n)},
                       "s_phi": s[0], "s_theta": s[1], "s_psi": s[2],
                       "tau_x": tau_ach[0], "tau_y": tau_ach[1], "tau_z": tau_ach[2], "mix_sat": sat},
             "fntsm_tde outputs")
    step = ca.Function("fntsm_tde_step", [X.vec, U.vec, P.vec], [x_next, y], ["x", "u", "p"], ["x_next", "y"])
    return DiscreteBlock("fntsm_tde", U.table, OUTPUTS, STATES, PARAMS,
                         "FNTSM-TDE attitude loop with PX4-like mixer (design page sections 4, 4a)",
                         period_s=PERIOD_S, step=step)
