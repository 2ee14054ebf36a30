"""FPID-TDE position loop, 250 Hz (design page section 3, refinements 4a).

Per axis i: PID-type surface ``s = ed + KP e + KI I_e`` (Eq. 7), reaching law
``sd = -ks s - beta_p sig(s)^rho_p`` (Eq. 8), and the time-delay estimate

    F[k] = m_bar (a_d + KP ed + KI e + ks s + beta_p sig(s)^rho_p) + P^[k]
    P^[k] = lowpass( F_mem[k-1] - m_bar a[k-1] )

which is the paper's ``F[k] = F[k-1] + m_bar (a_d - a[k-1] + ...)`` (Eqs. 11,
15, 16, gravity corrected) written with the estimate apart, so that it can be
low-passed. ``F_mem`` and ``a`` are chosen by switches (section 4a).
"""
from __future__ import annotations

import casadi as ca

from mbd.core.blocks import DiscreteBlock, Signal, Symbols, pack, vec3
from mbd.core.params import gain, limit, switch
from mbd.models.common import (
    ACC_IMU,
    MEAS_NAV,
    REFERENCE,
    SETPOINT_BODY_RATES,
    SETPOINT_QUAT,
    acc_source_switch,
    counter_state,
    lag_model_switch,
    lag_response,
    nominal,
    setpoint_body_rates,
    setpoint_rates,
    sp_rate_switch,
)
from mbd.models.airframe import n_motors
from mbd.models.math3d import clamp, lowpass_alpha, quat_normalised, quat_to_rot, quat_yaw, sig_pow
from mbd.models.setpoint import ATTITUDE_MAPS, SETPOINT_PARAMS, attitude_from_force, limit_force

PERIOD_S = 0.004
MEM_MODES = ("requested", "measured_axis", "measured_axis_slow_z")
MEM_REQUESTED, MEM_MEASURED_AXIS, MEM_MEASURED_AXIS_SLOW_Z = range(3)
M_BAR_MODES = ("fixed", "scheduled")
M_BAR_FIXED, M_BAR_SCHEDULED = range(2)
# the effective-mass estimate learns only while the thrust gives at least this share of g along the body z
# axis (a shutdown or a free fall would read as an unbounded mass)
M_EFF_MIN_ACC_G = 0.5

PARAMS = (
    gain("KP_xy", "1/s", 0.0, 100.0, "surface gain on position error, x and y", (0.5, 20.0, "log")),
    gain("KP_z", "1/s", 0.0, 100.0, "surface gain on position error, z", (0.5, 20.0, "log")),
    gain("KI_xy", "1/s^2", 0.0, 1000.0, "surface gain on the error integral, x and y", (0.2, 80.0, "log")),
    gain("KI_z", "1/s^2", 0.0, 1000.0, "surface gain on the error integral, z", (0.2, 80.0, "log")),
    gain("ks_xy", "1/s", 0.0, 100.0, "linear reaching gain, x and y (0: law as printed)", (0.05, 20.0, "log")),
    gain("ks_z", "1/s", 0.0, 100.0, "linear reaching gain, z", (0.05, 20.0, "log")),
    gain("beta_p_xy", "m^(1-rho)/s^(2-rho)", 0.0, 100.0, "power reaching gain, x and y", (0.01, 10.0, "log")),
    gain("beta_p_z", "m^(1-rho)/s^(2-rho)", 0.0, 100.0, "power reaching gain, z", (0.01, 10.0, "log")),
    gain("rho_p", "1", 0.05, 0.99, "reaching-law exponent, 0 < rho_p < 1", (0.3, 0.95, "lin")),
    # stability needs 0 < m_bar < 2 m. Scheduled (the default), m_bar is the gain at the nominal mass and
    # follows the effective mass, so the bound holds for every vehicle when m_bar < 2 x 0.752 kg; tuned
    # below 1.2 kg (m_bar / m at most 1.6, room for the estimate's bias in a vertical gust)
    gain("m_bar", "kg", 0.01, 100.0, "TDE gain (0 < m_bar < 2 m); scheduled: its value at the nominal mass",
         (0.3, 1.2, "lin")),
    gain("tau_slow", "s", 0.01, 100.0, "time constant of the slow estimates: the effective mass (scheduled "
         "m_bar) and the unrealised vertical thrust (memory measured_axis_slow_z)", (0.2, 5.0, "log")),
    limit("m_eff_lo", "1", 0.1, 1.0, "scheduled m_bar: lowest effective mass, share of the nominal mass"),
    limit("m_eff_hi", "1", 1.0, 10.0, "scheduled m_bar: highest effective mass, share of the nominal mass"),
    gain("tau_tde_p", "s", 0.0, 1.0, "low-pass time constant of the estimate (0: none)", (0.002, 0.2, "log")),
    gain("Ie_max", "m/s", 0.0, 1e3, "clamp of the surface integral term |KI I_e|", (0.1, 5.0, "log")),
    *SETPOINT_PARAMS,
    switch("mem_mode", MEM_MODES, "measured_axis_slow_z",
           "TDE memory: the requested force, the thrust along the measured body z axis (4a), or that plus the "
           "low-passed vertical thrust the attitude loop did not realise (steady turns at high tilt)"),
    lag_model_switch("thrust"),
    acc_source_switch("the TDE"),
    switch("attitude_map", ATTITUDE_MAPS, "exact", "set-point mapping: exact, or paper-literal Eq. 19"),
    switch("m_bar_mode", M_BAR_MODES, "scheduled", "TDE gain: m_bar as set, or scaled by the effective mass "
           "(thrust per specific force) estimated online over the nominal mass, so that m_bar / m holds"),
    sp_rate_switch(),
) + nominal("g", "m", "F_max", "tau_motor")

STATES = (
    (counter_state(),)
    + vec3("F_req", "N", "last force set-point after limits")
    + (Signal("T_prev", "N", "last collective thrust command"),
       Signal("T_lag", "N", "motor-lag model of the collective thrust"))
    + vec3("v_prev", "m/s", "velocity measured at the last step")
    + vec3("Ie", "m*s", "position-error integral")
    + vec3("Phat", "N", "filtered TDE estimate (gravity, drag, gusts)")
    + (Signal("sp_prev_phi", "rad", "last roll set-point"), Signal("sp_prev_theta", "rad", "last pitch set-point"),
       Signal("sp_prev_psi", "rad", "last yaw set-point"))
    + (Signal("spd_phi", "rad/s", "roll-rate set-point"), Signal("spd_theta", "rad/s", "pitch-rate set-point"),
       Signal("spd_psi", "rad/s", "yaw-rate set-point"))
    + (Signal("sp_prev_q_w", "1", "last attitude set-point quaternion, scalar", 1.0),)
    + vec3("sp_prev_q", "1", "last attitude set-point quaternion, vector")
    + vec3("spw", "rad/s", "set-point angular rate, in its axes")
    + (Signal("m_ratio", "1", "effective mass over the nominal (commanded thrust per measured specific force)", 1.0),
       Signal("Dz", "N", "low-passed vertical thrust the attitude loop did not realise"))
)
OUTPUTS = SETPOINT_QUAT + SETPOINT_BODY_RATES + vec3("s_pos", "m/s", "PID-type sliding surface") + vec3("Phat_out", "N", "TDE estimate") + (
    Signal("pos_limited", "1", "1 when thrust or tilt limit acted"),)


def _axis(xy, z):
    return ca.vertcat(xy, xy, z)


def _tde_estimate(X, U, P, R, v, first, g):
    """The TDE step of section 3 with the refinements of 4a and issue 22: the remembered force (its mode), the
    measured acceleration (its source), the gain m_bar (fixed or scheduled on the effective mass); returns
    (m_bar as used, the estimate, the remembered thrust after the lag, the effective-mass ratio, Dz)."""
    L = PERIOD_S
    # acceleration during the last period, and the force that produced it
    a_diff = (v - X.v("v_prev_x", "v_prev_y", "v_prev_z")) / L
    a_imu = R @ U.v("meas_acc_x", "meas_acc_y", "meas_acc_z") - ca.vertcat(0, 0, g)
    use_imu = P["acc_source"] == ACC_IMU
    a_meas = ca.if_else(use_imu, a_imu, a_diff)
    T_prev, T_lag = X["T_prev"], X["T_lag"]
    lag_end, lag_mean = lag_response(T_prev, T_lag, L, P["tau_motor"])
    # an accelerometer sample sees the thrust now; a velocity difference its mean
    T_seen = ca.if_else(P["lag_model"] == 1, ca.if_else(use_imu, lag_end, lag_mean), T_prev)
    # effective mass over the nominal one: the thrust the controller believes it gave per specific force the
    # accelerometer felt along the body z axis (payload and motor thrust scale included), low-passed; the
    # TDE gain keeps its ratio to the vehicle's mass (section 3: 0 < m_bar < 2 m) whatever the vehicle
    # (as a gradient step on T_seen / m - r f_z: no division; r relaxes toward T_seen / (m f_z) with the time
    # constant tau_slow g / f_z, at hover tau_slow)
    f_z = U["meas_acc_z"]
    learn = (f_z > M_EFF_MIN_ACC_G * g) * ca.logic_not(first)
    r_prev = X["m_ratio"]
    step = lowpass_alpha(L, P["tau_slow"]) / g
    m_ratio = clamp(r_prev + learn * step * (T_seen * (1 / P["m"]) - r_prev * f_z), P["m_eff_lo"], P["m_eff_hi"])
    mb = ca.if_else(P["m_bar_mode"] == M_BAR_SCHEDULED, P["m_bar"] * m_ratio, P["m_bar"])
    F_req_prev = X.v("F_req_x", "F_req_y", "F_req_z")
    F_measured = T_seen * R[:, 2]
    # the vertical share of the thrust the attitude loop did not realise (requested minus measured axis),
    # low-passed: steady in a steady turn at high tilt, where the measured-axis memory leaves it to the
    # feedback terms (a height bias); its fast part (attitude transients) stays out of the estimate
    # (no start value needed: the first step remembers no thrust, so both are 0)
    Dz = X["Dz"] + lowpass_alpha(L, P["tau_slow"]) * (F_req_prev[2] - F_measured[2] - X["Dz"])
    F_mem = ca.if_else(P["mem_mode"] == MEM_MEASURED_AXIS, F_measured,
                       ca.if_else(P["mem_mode"] == MEM_REQUESTED, F_req_prev * (T_seen / ca.fmax(T_prev, 1e-9)),
                                  ca.vertcat(F_measured[0], F_measured[1], F_measured[2] + Dz)))
    alpha = lowpass_alpha(L, P["tau_tde_p"])
    Phat_prev = X.v("Phat_x", "Phat_y", "Phat_z")
    Phat0 = ca.vertcat(0, 0, mb * g)  # F[-1] = (0, 0, m_bar g), a[-1] = 0
    Phat = ca.if_else(first, Phat0, Phat_prev + alpha * ((F_mem - mb * a_meas) - Phat_prev))

    return mb, Phat, lag_end, m_ratio, Dz


def fpid_tde_position() -> DiscreteBlock:
    X, U, P = Symbols("x", STATES), Symbols("u", REFERENCE + MEAS_NAV), Symbols("p", PARAMS)
    L = PERIOD_S
    first = X["k"] == 0
    g = P["g"]
    p, v = U.v("meas_pos_x", "meas_pos_y", "meas_pos_z"), U.v("meas_vel_x", "meas_vel_y", "meas_vel_z")
    q = quat_normalised(U.v("meas_q_w", "meas_q_x", "meas_q_y", "meas_q_z"))
    R = quat_to_rot(q)   # no trigonometric call
    e = U.v("ref_pos_x", "ref_pos_y", "ref_pos_z") - p
    ed = U.v("ref_vel_x", "ref_vel_y", "ref_vel_z") - v
    a_d = U.v("ref_acc_x", "ref_acc_y", "ref_acc_z")

    mb, Phat, lag_end, m_ratio, Dz = _tde_estimate(X, U, P, R, v, first, g)

    KP, KI = _axis(P["KP_xy"], P["KP_z"]), _axis(P["KI_xy"], P["KI_z"])
    ks, beta = _axis(P["ks_xy"], P["ks_z"]), _axis(P["beta_p_xy"], P["beta_p_z"])
    Ie = X.v("Ie_x", "Ie_y", "Ie_z")
    s = ed + KP * e + clamp(KI * Ie, -P["Ie_max"], P["Ie_max"])
    reach = ks * s + beta * sig_pow(s, P["rho_p"])
    F_raw = mb * (a_d + KP * ed + KI * e + reach) + Phat

    T_cap = n_motors() * P["F_max"]
    F_lim, limited = limit_force(F_raw, P["T_min_frac"] * T_cap, P["T_max_frac"] * T_cap, P["tilt_max"])
    T, phi_d, theta_d, q_d = attitude_from_force(F_lim, U["ref_psi"], quat_yaw(q), P["m"], g, P["attitude_map"],
                                                 quaternion=True)
    T = clamp(T, 0, T_cap)
    # integrate only while no limit acts, and keep |KI I_e| inside its clamp
    Ie_new = Ie + L * e * (1 - limited)
    Ie_lim = P["Ie_max"] / ca.fmax(KI, 1e-12)
    Ie_new = clamp(Ie_new, -Ie_lim, Ie_lim)

    sp_now = ca.vertcat(phi_d, theta_d, U["ref_psi"])
    sp_prev = X.v("sp_prev_phi", "sp_prev_theta", "sp_prev_psi")
    spd = setpoint_rates(sp_prev, sp_now, X.v("spd_phi", "spd_theta", "spd_psi"), P["sp_rate"], L, P["tau_sp"],
                         first)
    q_prev = X.v("sp_prev_q_w", "sp_prev_q_x", "sp_prev_q_y", "sp_prev_q_z")
    spw = setpoint_body_rates(q_prev, q_d, X.v("spw_x", "spw_y", "spw_z"), P["sp_rate"], L, P["tau_sp"], first)

    x_next = pack(STATES, {
        "k": X["k"] + 1,
        "F_req_x": F_lim[0], "F_req_y": F_lim[1], "F_req_z": F_lim[2],
        "T_prev": T, "T_lag": ca.if_else(first, T, lag_end),
        "v_prev_x": v[0], "v_prev_y": v[1], "v_prev_z": v[2],
        "Ie_x": Ie_new[0], "Ie_y": Ie_new[1], "Ie_z": Ie_new[2],
        "Phat_x": Phat[0], "Phat_y": Phat[1], "Phat_z": Phat[2],
        "sp_prev_phi": phi_d, "sp_prev_theta": theta_d, "sp_prev_psi": U["ref_psi"],
        "spd_phi": spd[0], "spd_theta": spd[1], "spd_psi": spd[2],
        "sp_prev_q_w": q_d[0], "sp_prev_q_x": q_d[1], "sp_prev_q_y": q_d[2], "sp_prev_q_z": q_d[3],
        "spw_x": spw[0], "spw_y": spw[1], "spw_z": spw[2],
        "m_ratio": m_ratio, "Dz": Dz,
    }, "fpid_tde states")
    y = pack(OUTPUTS, {
        "sp_thrust": T, "sp_phi": phi_d, "sp_theta": theta_d, "sp_psi": U["ref_psi"],
        "sp_phid": spd[0], "sp_thetad": spd[1], "sp_psid": spd[2],
        "sp_q_w": q_d[0], "sp_q_x": q_d[1], "sp_q_y": q_d[2], "sp_q_z": q_d[3],
        "sp_w_x": spw[0], "sp_w_y": spw[1], "sp_w_z": spw[2],
        "s_pos_x": s[0], "s_pos_y": s[1], "s_pos_z": s[2],
        "Phat_out_x": Phat[0], "Phat_out_y": Phat[1], "Phat_out_z": Phat[2],
        "pos_limited": limited,
    }, "fpid_tde outputs")
    step = ca.Function("fpid_tde_step", [X.vec, U.vec, P.vec], [x_next, y], ["x", "u", "p"], ["x_next", "y"])
    return DiscreteBlock("fpid_tde", U.table, OUTPUTS, STATES, PARAMS,
                         "FPID-TDE position loop (design page section 3)", period_s=PERIOD_S, step=step)
