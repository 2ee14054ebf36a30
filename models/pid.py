"""Cascaded PID baseline in the manner of PX4 (design page section 6).

Position loop (250 Hz): position P -> velocity PID with derivative on the
measured acceleration -> force ``m (a_sp + g e3)`` -> the same limits and
set-point mapping as FPID-TDE. Attitude loop (400 Hz): quaternion attitude P
(PX4 AttitudeControl) -> body-rate PID with derivative on the measurement,
scaled by the nominal inertia -> the same mixer.
"""
from __future__ import annotations

import casadi as ca

from mbd.core.blocks import DiscreteBlock, Signal, Symbols, pack, vec3
from mbd.core.params import gain, limit, switch
from mbd.models.common import (
    ACC_IMU,
    MEAS_ATT_QUAT,
    MEAS_NAV,
    REFERENCE,
    SETPOINT_QUAT,
    acc_source_switch,
    allocate_nominal,
    counter_state,
    motor_commands,
    motor_health,
    nominal,
    nominal_geometry,
    setpoint_rates,
    sp_rate_switch,
)
from mbd.models.airframe import n_motors
from mbd.models.allocation import MIXERS
from mbd.models.fntsm_tde import motor_memory, motor_memory_next  # same motor memory as FNTSM-TDE
from mbd.models.math3d import (
    clamp,
    euler_rate_matrix,
    lowpass_alpha,
    quat_euler_trig,
    quat_mul,
    quat_normalised,
    quat_rotate,
    quat_yaw,
    reduced_attitude_setpoint,
)
from mbd.models.setpoint import ATTITUDE_MAPS, SETPOINT_PARAMS, attitude_from_force, limit_force

POS_PERIOD_S = 0.004
ATT_PERIOD_S = 0.0025

POS_PARAMS = (
    gain("Kp_pos_xy", "1/s", 0.0, 50.0, "position P, x and y", (0.2, 5.0, "log")),
    gain("Kp_pos_z", "1/s", 0.0, 50.0, "position P, z", (0.2, 5.0, "log")),
    gain("Kp_vel_xy", "1/s", 0.0, 100.0, "velocity P, x and y", (0.5, 15.0, "log")),
    gain("Ki_vel_xy", "1/s^2", 0.0, 100.0, "velocity I, x and y", (0.05, 20.0, "log")),
    gain("Kd_vel_xy", "1", 0.0, 10.0, "velocity D (on measured acceleration), x and y", (0.01, 1.5, "log")),
    gain("Kp_vel_z", "1/s", 0.0, 100.0, "velocity P, z", (0.5, 20.0, "log")),
    gain("Ki_vel_z", "1/s^2", 0.0, 100.0, "velocity I, z", (0.05, 20.0, "log")),
    gain("Kd_vel_z", "1", 0.0, 10.0, "velocity D, z", (0.005, 1.5, "log")),
    limit("vel_max_xy", "m/s", 0.1, 100.0, "horizontal velocity set-point limit (around the reference)"),
    limit("vel_max_z", "m/s", 0.1, 100.0, "vertical velocity set-point limit (around the reference)"),
    gain("int_max", "m/s^2", 0.0, 100.0, "clamp of the velocity integrator's contribution", (0.5, 10.0, "log")),
    gain("tau_d", "s", 0.0, 1.0, "low-pass of the measured acceleration for the D term", (0.002, 0.2, "log")),
    *SETPOINT_PARAMS,
    acc_source_switch("the D term"),
    switch("attitude_map", ATTITUDE_MAPS, "exact", "set-point mapping: exact, or paper-literal Eq. 19"),
    sp_rate_switch(),
) + nominal("g", "m", "F_max")
POS_STATES = ((counter_state(),) + vec3("vint", "m/s", "velocity-error integral") + vec3("v_prev", "m/s", "last velocity")
              + vec3("a_f", "m/s^2", "filtered measured acceleration")
              + (Signal("sp_prev_phi", "rad", ""), Signal("sp_prev_theta", "rad", ""), Signal("sp_prev_psi", "rad", ""))
              + (Signal("spd_phi", "rad/s", ""), Signal("spd_theta", "rad/s", ""), Signal("spd_psi", "rad/s", "")))
POS_OUTPUTS = SETPOINT_QUAT + vec3("vel_sp", "m/s", "velocity set-point") + (
    Signal("pos_limited", "1", "1 when thrust or tilt limit acted"),)


def _axis(xy, z):
    return ca.vertcat(xy, xy, z)


def pid_position() -> DiscreteBlock:
    X, U, P = Symbols("x", POS_STATES), Symbols("u", REFERENCE + MEAS_NAV), Symbols("p", POS_PARAMS)
    L = POS_PERIOD_S
    first = X["k"] == 0
    g = P["g"]
    p, v = U.v("meas_pos_x", "meas_pos_y", "meas_pos_z"), U.v("meas_vel_x", "meas_vel_y", "meas_vel_z")
    q = quat_normalised(U.v("meas_q_w", "meas_q_x", "meas_q_y", "meas_q_z"))
    v_ref = U.v("ref_vel_x", "ref_vel_y", "ref_vel_z")
    vmax = _axis(P["vel_max_xy"], P["vel_max_z"])
    v_sp = v_ref + clamp(_axis(P["Kp_pos_xy"], P["Kp_pos_z"]) * (U.v("ref_pos_x", "ref_pos_y", "ref_pos_z") - p),
                         -vmax, vmax)
    ev = v_sp - v
    a_diff = ca.if_else(first, ca.DM.zeros(3), (v - X.v("v_prev_x", "v_prev_y", "v_prev_z")) / L)
    a_imu = quat_rotate(q, U.v("meas_acc_x", "meas_acc_y", "meas_acc_z")) - ca.vertcat(0, 0, g)
    a_meas = ca.if_else(P["acc_source"] == ACC_IMU, a_imu, a_diff)
    a_f_prev = X.v("a_f_x", "a_f_y", "a_f_z")
    a_f = ca.if_else(first, a_meas, a_f_prev + lowpass_alpha(L, P["tau_d"]) * (a_meas - a_f_prev))
    Ki = _axis(P["Ki_vel_xy"], P["Ki_vel_z"])
    vint = X.v("vint_x", "vint_y", "vint_z")
    a_sp = (U.v("ref_acc_x", "ref_acc_y", "ref_acc_z") + _axis(P["Kp_vel_xy"], P["Kp_vel_z"]) * ev + Ki * vint
            - _axis(P["Kd_vel_xy"], P["Kd_vel_z"]) * a_f)
    F_raw = P["m"] * (a_sp + ca.vertcat(0, 0, g))
    T_cap = n_motors() * P["F_max"]
    F_lim, limited = limit_force(F_raw, P["T_min_frac"] * T_cap, P["T_max_frac"] * T_cap, P["tilt_max"])
    T, phi_d, theta_d, q_sp = attitude_from_force(F_lim, U["ref_psi"], quat_yaw(q), P["m"], g, P["attitude_map"],
                                                  quaternion=True)
    int_lim = P["int_max"] / ca.fmax(Ki, 1e-12)
    vint_new = clamp(vint + L * ev * (1 - limited), -int_lim, int_lim)
    sp_now = ca.vertcat(phi_d, theta_d, U["ref_psi"])
    spd = setpoint_rates(X.v("sp_prev_phi", "sp_prev_theta", "sp_prev_psi"), sp_now,
                         X.v("spd_phi", "spd_theta", "spd_psi"), P["sp_rate"], L, P["tau_sp"], first)
    x_next = pack(POS_STATES, {
        "k": X["k"] + 1, "vint_x": vint_new[0], "vint_y": vint_new[1], "vint_z": vint_new[2],
        "v_prev_x": v[0], "v_prev_y": v[1], "v_prev_z": v[2], "a_f_x": a_f[0], "a_f_y": a_f[1], "a_f_z": a_f[2],
        "sp_prev_phi": phi_d, "sp_prev_theta": theta_d, "sp_prev_psi": U["ref_psi"],
        "spd_phi": spd[0], "spd_theta": spd[1], "spd_psi": spd[2]}, "pid_pos states")
    y = pack(POS_OUTPUTS, {
        "sp_thrust": T, "sp_phi": phi_d, "sp_theta": theta_d, "sp_psi": U["ref_psi"],
        "sp_phid": spd[0], "sp_thetad": spd[1], "sp_psid": spd[2],
        "sp_q_w": q_sp[0], "sp_q_x": q_sp[1], "sp_q_y": q_sp[2], "sp_q_z": q_sp[3],
        "vel_sp_x": v_sp[0], "vel_sp_y": v_sp[1], "vel_sp_z": v_sp[2], "pos_limited": limited}, "pid_pos outputs")
    step = ca.Function("pid_pos_step", [X.vec, U.vec, P.vec], [x_next, y], ["x", "u", "p"], ["x_next", "y"])
    return DiscreteBlock("pid_pos", U.table, POS_OUTPUTS, POS_STATES, POS_PARAMS,
                         "PX4-style position P / velocity PID (design page section 6)",
                         period_s=POS_PERIOD_S, step=step)


def att_params():
    return ATT_PARAMS_HEAD + nominal("Jxx", "Jyy", "Jzz") + (
        switch("mixer", MIXERS, "priorities", "allocation: plain clipping or PX4's sequential desaturation (4a)"),
    ) + nominal("l", "F_max", "tau_motor") + nominal_geometry()


ATT_PARAMS_HEAD = (
    gain("K_att_rp", "1/s", 0.0, 50.0, "attitude P, roll and pitch", (1.0, 20.0, "log")),
    gain("K_att_y", "1/s", 0.0, 50.0, "attitude P, yaw", (0.5, 10.0, "log")),
    gain("yaw_w", "1", 0.0, 1.0, "weight of the yaw error against roll/pitch (PX4's MC_YAW_WEIGHT)", (0.05, 1.0, "lin")),
    # PX4 tunes its rate limits with the gains (MC_ROLLRATE_MAX ...); so does make tune
    gain("rate_max_rp", "rad/s", 0.1, 50.0, "body-rate set-point limit, roll and pitch", (1.0, 15.0, "log")),
    gain("rate_max_y", "rad/s", 0.1, 50.0, "body-rate set-point limit, yaw", (0.5, 8.0, "log")),
    gain("Kp_rate_rp", "1/s", 0.0, 1000.0, "rate P (angular acceleration per rad/s), roll and pitch",
         (5.0, 150.0, "log")),
    gain("Ki_rate_rp", "1/s^2", 0.0, 1000.0, "rate I, roll and pitch", (1.0, 300.0, "log")),
    gain("Kd_rate_rp", "1", 0.0, 10.0, "rate D (on measured angular acceleration), roll and pitch",
         (0.05, 3.0, "log")),
    gain("Kp_rate_y", "1/s", 0.0, 1000.0, "rate P, yaw", (1.0, 60.0, "log")),
    gain("Ki_rate_y", "1/s^2", 0.0, 1000.0, "rate I, yaw", (0.2, 60.0, "log")),
    gain("Kd_rate_y", "1", 0.0, 10.0, "rate D, yaw", (0.005, 1.0, "log")),
    gain("rate_int_max", "rad/s^2", 0.0, 1e4, "clamp of the rate integrator's contribution", (5.0, 300.0, "log")),
    gain("tau_rate_d", "s", 0.0, 0.5, "low-pass of the differenced gyro for the D term", (0.0005, 0.05, "log")),
)


def att_states():
    return ((counter_state(),) + motor_memory() + vec3("rint", "rad/s", "body-rate error integral")
            + vec3("w_prev", "rad/s", "last body rates") + vec3("wd_f", "rad/s^2", "filtered angular acceleration"))


def att_outputs():
    return motor_commands() + vec3("rate_sp", "rad/s", "body-rate set-point") + vec3(
        "tau", "N*m", "achievable torque after the allocation") + (Signal("mix_sat", "1", "allocation saturated"),)


def pid_attitude() -> DiscreteBlock:
    ATT_STATES, ATT_OUTPUTS, ATT_PARAMS = att_states(), att_outputs(), att_params()
    X, U, P = (Symbols("x", ATT_STATES), Symbols("u", SETPOINT_QUAT + MEAS_ATT_QUAT + motor_health()),
               Symbols("p", ATT_PARAMS))
    L = ATT_PERIOD_S
    first = X["k"] == 0
    w = U.v("meas_gyro_x", "meas_gyro_y", "meas_gyro_z")
    q = quat_normalised(U.v("meas_q_w", "meas_q_x", "meas_q_y", "meas_q_z"))
    q_sp = U.v("sp_q_w", "sp_q_x", "sp_q_y", "sp_q_z")   # from the position loop: no trigonometry here
    # PX4's reduced attitude: roll/pitch first, yaw_w of the yaw (AttitudeControl::update)
    q_d = reduced_attitude_setpoint(q, quat_normalised(q_sp), P["yaw_w"])
    q_inv = ca.vertcat(q[0], -q[1], -q[2], -q[3])
    qe = quat_mul(q_inv, q_d)
    sgn = ca.if_else(qe[0] >= 0, 1, -1)
    K_att = _axis(P["K_att_rp"], P["K_att_y"])
    w_ff = euler_rate_matrix(quat_euler_trig(q)) @ U.v("sp_phid", "sp_thetad", "sp_psid")
    rmax = _axis(P["rate_max_rp"], P["rate_max_y"])
    rate_sp = clamp(2 * K_att * sgn * qe[1:4] + w_ff, -rmax, rmax)
    er = rate_sp - w
    wd_raw = ca.if_else(first, ca.DM.zeros(3), (w - X.v("w_prev_x", "w_prev_y", "w_prev_z")) / L)
    wd_prev = X.v("wd_f_x", "wd_f_y", "wd_f_z")
    wd_f = wd_prev + lowpass_alpha(L, P["tau_rate_d"]) * (wd_raw - wd_prev)
    Ki = _axis(P["Ki_rate_rp"], P["Ki_rate_y"])
    rint = X.v("rint_x", "rint_y", "rint_z")
    J = ca.vertcat(P["Jxx"], P["Jyy"], P["Jzz"])
    acc_cmd = _axis(P["Kp_rate_rp"], P["Kp_rate_y"]) * er + Ki * rint - _axis(P["Kd_rate_rp"], P["Kd_rate_y"]) * wd_f
    F_cmd, tau_ach, sat = allocate_nominal(U["sp_thrust"], J * acc_cmd, P, U, P["mixer"])
    int_lim = P["rate_int_max"] / ca.fmax(Ki, 1e-12)
    rint_new = clamp(rint + L * er * (1 - sat), -int_lim, int_lim)
    mem_vals = motor_memory_next(X, P, L, first, F_cmd)
    x_next = pack(ATT_STATES, {"k": X["k"] + 1, **mem_vals,
                               "rint_x": rint_new[0], "rint_y": rint_new[1], "rint_z": rint_new[2],
                               "w_prev_x": w[0], "w_prev_y": w[1], "w_prev_z": w[2],
                               "wd_f_x": wd_f[0], "wd_f_y": wd_f[1], "wd_f_z": wd_f[2]}, "pid_att states")
    y = pack(ATT_OUTPUTS, {**{s.name: F_cmd[i] for i, s in enumerate(motor_commands())},
                           "rate_sp_x": rate_sp[0], "rate_sp_y": rate_sp[1], "rate_sp_z": rate_sp[2],
                           "tau_x": tau_ach[0], "tau_y": tau_ach[1], "tau_z": tau_ach[2], "mix_sat": sat},
             "pid_att outputs")
    step = ca.Function("pid_att_step", [X.vec, U.vec, P.vec], [x_next, y], ["x", "u", "p"], ["x_next", "y"])
    return DiscreteBlock("pid_att", U.table, ATT_OUTPUTS, ATT_STATES, ATT_PARAMS,
                         "PX4-style attitude P / body-rate PID (design page section 6)",
                         period_s=ATT_PERIOD_S, step=step)
