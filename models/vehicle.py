"""The vehicle: parameter table, truth plant and the paper's design plant.

Design page section 1 (parameters) and section 2 (plant). SI units, earth
frame z up, body frame x forward / y left / z up, ZYX Euler angles.

The rotors are the airframe's (mbd.models.airframe): their number sets the signals and states
(``cmd_F_1 .. cmd_F_N``, ``motor_on_*``, ``F_*``, ``thrust_scale_*``), their geometry is parameters
(``rotor_<i>_px ...``), read by the truth plant from ``truth.*``. The quad X preset is the paper's
(Eq. 3): 1 rear-left, 2 rear-right, 3 front-right, 4 front-left; 1 and 3 spin clockwise seen from above.
"""
from __future__ import annotations

from functools import lru_cache, reduce

import casadi as ca

from mbd.core.blocks import ContinuousBlock, Signal, Symbols, pack, vec3
from mbd.core.params import physical
from mbd.models.airframe import effectiveness, motor_limits, motor_time_constants, n_motors, rotor_params
from mbd.models.math3d import (
    clamp,
    euler_rate_matrix,
    euler_to_rot,
    euler_trig,
    quat_from_euler,
    quat_mul,
    quat_normalised,
    quat_to_euler,
    quat_to_rot,
)

# Allowed values for every vehicle parameter; the values themselves live in
# models/params/vehicle.toml, each with its source. They are the truth plant's.
VEHICLE_BASE = (
    physical("g", "m/s^2", 9.0, 10.5, "gravitational acceleration"),
    physical("m", "kg", 0.05, 50.0, "vehicle mass without payload"),
    physical("l", "m", 0.02, 2.0, "arm length, centre to motor axis (the rotational drag's lever; the rotors' "
             "positions are the airframe's)"),
    physical("Jxx", "kg*m^2", 1e-5, 10.0, "roll inertia"),
    physical("Jyy", "kg*m^2", 1e-5, 10.0, "pitch inertia"),
    physical("Jzz", "kg*m^2", 1e-5, 10.0, "yaw inertia"),
    physical("kd", "N*m*s^2", 0.0, 1.0, "rotor drag coefficient (Table 1; recorded, not used by the thrust-level model)"),
    physical("CT", "1", 0.0, 1.0, "lift coefficient (Table 1; recorded, not used by the thrust-level model)"),
    physical("Cd", "1", 0.0, 5.0, "resistance coefficient (Table 1; recorded, not used by the linear drag model)"),
    physical("rho_air", "kg/m^3", 0.5, 1.5, "air density (Table 1; recorded)"),
    physical("F_max", "N", 0.1, 500.0, "maximum thrust of one motor"),
    physical("tau_motor", "s", 0.001, 0.2, "first-order motor (thrust) time constant"),
    physical("c1", "N*s/m", 0.0, 5.0, "translational drag, earth x"),
    physical("c2", "N*s/m", 0.0, 5.0, "translational drag, earth y"),
    physical("c3", "N*s/m", 0.0, 5.0, "translational drag, earth z"),
    physical("c4", "N*s", 0.0, 1.0, "rotational drag, roll (torque c4*l*w_x)"),
    physical("c5", "N*s", 0.0, 1.0, "rotational drag, pitch"),
    physical("c6", "N*s", 0.0, 1.0, "rotational drag, yaw"),
    physical("R_rotor", "m", 0.01, 1.0, "rotor radius (ground effect)"),
    physical("ground_effect", "1", 0.0, 1.0, "share of the Cheeseman-Bennett ground-effect thrust gain (1: full, 0: none)"),
    physical("ge_z_min", "m", 0.005, 1.0, "height below which the ground-effect formula is clamped"),
    physical("k_ground", "N/m", 0.0, 1e6, "ground contact stiffness"),
    physical("c_ground", "N*s/m", 0.0, 1e4, "ground contact damping (vertical)"),
    physical("c_friction", "N*s/m", 0.0, 1e4, "ground contact friction (horizontal, viscous)"),
    physical("c_ground_rot", "N*m*s", 0.0, 100.0, "ground contact rotational damping"),
)
# What a controller may know of the vehicle: its nominal model (with the airframe's geometry). These values
# come from the nominal-model parameters (by default the vehicle and airframe files'), never from the truth plant.
NOMINAL_KEYS = ("g", "m", "l", "Jxx", "Jyy", "Jzz", "F_max", "tau_motor")
GUST_INPUTS = vec3("gust", "N", "gust force, earth frame")
PAYLOAD_INPUT = Signal("payload_dm", "kg", "payload mass added to the vehicle (negative: released)")


@lru_cache(maxsize=None)
def _vehicle_params(n: int):
    scales = tuple(physical(f"thrust_scale_{i}", "1", 0.2, 1.5, f"thrust of motor {i} per newton commanded (1: as "
                            f"specified; a weak motor or damaged propeller less)") for i in range(1, n + 1))
    return VEHICLE_BASE + scales + rotor_params(n)


def vehicle_params(n: int | None = None):
    """Every truth-plant parameter of a vehicle of ``n`` rotors (default: the airframe's)."""
    return _vehicle_params(n_motors() if n is None else n)


def vehicle_table(n: int | None = None) -> dict:
    return {p.name: p for p in vehicle_params(n)}


def nominal_params(n: int | None = None):
    """The nominal model's parameters: the vehicle's nominal keys and the airframe's geometry."""
    n = n_motors() if n is None else n
    table = vehicle_table(n)
    return tuple(table[k] for k in NOMINAL_KEYS) + rotor_params(n)


@lru_cache(maxsize=None)
def _actuator_inputs(n: int):
    """The motor commands ``cmd_F_1 .. cmd_F_N`` (N: the airframe's motors)."""
    return tuple(Signal(f"cmd_F_{i + 1}", "N", f"thrust command, motor {i + 1}") for i in range(n))


def actuator_inputs(n: int | None = None):
    return _actuator_inputs(n_motors() if n is None else n)


@lru_cache(maxsize=None)
def _motor_on_inputs(n: int):
    return tuple(Signal(f"motor_on_{i + 1}", "1", f"motor {i + 1} running (1) or shut down (0)", 1.0)
                 for i in range(n))


def motor_on_inputs(n: int | None = None):
    return _motor_on_inputs(n_motors() if n is None else n)


@lru_cache(maxsize=None)
def _motor_stuck_inputs(n: int):
    return tuple(Signal(f"motor_stuck_{i + 1}", "1", f"motor {i + 1} shut down: thrust it is stuck at, share of "
                        f"F_max (0: none)", 0.0) for i in range(n))


def motor_stuck_inputs(n: int | None = None):
    return _motor_stuck_inputs(n_motors() if n is None else n)


def disturbance_inputs(n: int | None = None):
    return GUST_INPUTS + motor_on_inputs(n) + motor_stuck_inputs(n) + (PAYLOAD_INPUT,)
SENSOR_OUTPUTS = (
    vec3("meas_pos", "m", "measured position, earth")
    + vec3("meas_vel", "m/s", "measured velocity, earth")
    + (Signal("meas_phi", "rad", "measured roll"), Signal("meas_theta", "rad", "measured pitch"),
       Signal("meas_psi", "rad", "measured yaw"))
    + (Signal("meas_q_w", "1", "measured attitude quaternion, scalar (the same attitude as the angles)"),)
    + vec3("meas_q", "1", "measured attitude quaternion, vector")
    + vec3("meas_gyro", "rad/s", "gyro, body rates")
    + vec3("meas_acc", "m/s^2", "accelerometer, specific force in body axes")
)
# Additive sensor errors (noise plus offset), as inputs: one per position, velocity, gyro and
# accelerometer output; the attitude estimate's error is a small rotation about the body axes.
NOISE_INPUTS = (vec3("noise_pos", "m", "additive error on meas_pos") + vec3("noise_vel", "m/s", "additive error on meas_vel")
                + vec3("noise_att", "rad", "attitude error, rotation vector in body axes")
                + vec3("noise_gyro", "rad/s", "additive error on meas_gyro")
                + vec3("noise_acc", "m/s^2", "additive error on meas_acc"))


def plant_inputs(n: int | None = None):
    return actuator_inputs(n) + disturbance_inputs(n) + NOISE_INPUTS


def motor_torques(F, B):
    """Body torques (tau_x, tau_y, tau_z) of motor thrusts F through the effectiveness matrix B (4 x N:
    its rows 1..3; the paper's Eq. 3, corrected, for the quad X)."""
    return B[1:4, :] @ F


def _actuators(P, U, F_state):
    """Motor lag toward the saturated command of a running motor (a stopped one: its stuck share of F_max)
    times the motor's thrust scale; returns dF/dt."""
    Fdot = []
    n = F_state.shape[0]
    F_lim, tau = motor_limits(P, n), motor_time_constants(P, n)      # each motor's own (the airframe's scales)
    for i in range(n):
        on = U[f"motor_on_{i + 1}"]
        held = (1 - on) * U[f"motor_stuck_{i + 1}"] * F_lim[i]         # exactly 0 while the motor runs
        target = (clamp(U[f"cmd_F_{i + 1}"], 0, F_lim[i]) * on + held) * P[f"thrust_scale_{i + 1}"]
        Fdot.append((target - F_state[i]) / tau[i])
    return ca.vertcat(*Fdot)


def _ground_effect_gain(P, z):
    """Cheeseman-Bennett ``1 / (1 - (R / 4z)^2)``, written ``1 + R^2 / (16 z^2 - R^2)`` (one division)."""
    zc = ca.fmax(z, P["ge_z_min"])
    R2 = P["R_rotor"] * P["R_rotor"]
    return 1 + P["ground_effect"] * (R2 / (16 * zc * zc - R2))


def _contact_force(P, p, v, m, g):
    """Ground contact (penalty spring-damper below z = 0), earth frame."""
    pen = ca.fmax(-p[2], 0)
    on = pen > 0
    fz = ca.fmax(P["k_ground"] * pen - P["c_ground"] * v[2] * on, 0)
    return ca.vertcat(-P["c_friction"] * v[0] * on, -P["c_friction"] * v[1] * on, fz), on


def _translational_accel(P, U, p, v, body_z, F_state):
    """Earth-frame acceleration and the non-gravity force per unit mass."""
    m = P["m"] + U["payload_dm"]
    g = P["g"]
    total = reduce(lambda a, b: a + b, [F_state[i] for i in range(F_state.shape[0])])
    thrust = _ground_effect_gain(P, p[2]) * total
    drag = ca.vertcat(P["c1"] * v[0], P["c2"] * v[1], P["c3"] * v[2])
    contact, on = _contact_force(P, p, v, m, g)
    f_nongrav = (thrust * body_z - drag + U.v("gust_x", "gust_y", "gust_z") + contact) / m
    acc = f_nongrav - ca.vertcat(0, 0, g)
    return acc, f_nongrav, on


def _sensors(U, pos, vel, q, gyro, f_body):
    """What an autopilot's estimator and IMU give: the attitude as a quaternion (the true one turned by
    the error rotation, first order) and the same attitude as ZYX angles."""
    vals = {}
    for i, a in enumerate("xyz"):
        vals[f"meas_pos_{a}"] = pos[i] + U[f"noise_pos_{a}"]
        vals[f"meas_vel_{a}"] = vel[i] + U[f"noise_vel_{a}"]
        vals[f"meas_gyro_{a}"] = gyro[i] + U[f"noise_gyro_{a}"]
        vals[f"meas_acc_{a}"] = f_body[i] + U[f"noise_acc_{a}"]
    dq = ca.vertcat(1, 0.5 * U.v("noise_att_x", "noise_att_y", "noise_att_z"))
    qm = quat_normalised(quat_mul(q, dq))
    euler = quat_to_euler(qm)
    for i, a in enumerate(("phi", "theta", "psi")):
        vals[f"meas_{a}"] = euler[i]
    for i, a in enumerate("wxyz"):
        vals[f"meas_q_{a}"] = qm[i]
    return pack(SENSOR_OUTPUTS, vals, "sensor outputs")


def _trim(states, params, n: int, attitude: dict) -> ca.Function:
    """Hover trim: the state at ``pos`` with yaw ``psi`` and the n motors at the thrust that
    holds the weight (payload and ground effect included); at rest with the motors off when the
    vehicle starts on the ground (z <= 0). ``attitude`` maps state names to their value from yaw."""
    P = Symbols("p", params)
    pos, psi, dm = ca.SX.sym("pos", 3), ca.SX.sym("psi"), ca.SX.sym("payload_dm")
    hover = (P["m"] + dm) * P["g"] / (n * _ground_effect_gain(P, pos[2]))
    vals = {s.name: ca.SX(s.start) for s in states}
    vals.update({"p_x": pos[0], "p_y": pos[1], "p_z": pos[2]})
    vals.update({k: f(psi) for k, f in attitude.items()})
    vals.update({f"F_{i + 1}": ca.if_else(pos[2] > 0, hover, 0) for i in range(n)})
    return ca.Function("trim", [pos, psi, dm, P.vec], [pack(states, vals, "trim")],
                       ["pos", "psi", "payload_dm", "p"], ["x"])


def motor_states(n: int):
    return tuple(Signal(f"F_{i + 1}", "N", f"thrust of motor {i + 1}") for i in range(n))


def truth_states(n: int | None = None):
    n = n_motors() if n is None else n
    return (vec3("p", "m", "position, earth")
            + vec3("v", "m/s", "velocity, earth")
            + (Signal("q_w", "1", "attitude quaternion, scalar", 1.0),) + vec3("q", "1", "attitude quaternion, vector")
            + vec3("w", "rad/s", "body angular rate")
            + motor_states(n))


def truth_plant() -> ContinuousBlock:
    """Rigid body with quaternion attitude, motor lag, drag, ground effect and contact; the rotors of the
    airframe, their geometry from the truth parameters."""
    n = n_motors()
    states, params = truth_states(n), vehicle_params(n)
    X, U, P = Symbols("x", states), Symbols("u", plant_inputs(n)), Symbols("p", params)
    p, v = X.v("p_x", "p_y", "p_z"), X.v("v_x", "v_y", "v_z")
    q, w = X.v("q_w", "q_x", "q_y", "q_z"), X.v("w_x", "w_y", "w_z")
    F = X.v(*[s.name for s in motor_states(n)])
    R = quat_to_rot(q)
    acc, f_nongrav, on_ground = _translational_accel(P, U, p, v, R[:, 2], F)
    J = ca.vertcat(P["Jxx"], P["Jyy"], P["Jzz"])
    tau = motor_torques(F, effectiveness(P, n))
    rot_drag = (P["l"] * ca.vertcat(P["c4"], P["c5"], P["c6"])) * w + P["c_ground_rot"] * on_ground * w
    wdot = (tau - ca.cross(w, J * w) - rot_drag) / J
    qdot = 0.5 * quat_mul(q, ca.vertcat(0, w))
    xdot = ca.vertcat(v, acc, qdot, wdot, _actuators(P, U, F))
    ode = ca.Function("truth_ode", [X.vec, U.vec, P.vec], [xdot], ["x", "u", "p"], ["xdot"])
    y = _sensors(U, p, v, q, w, R.T @ f_nongrav)
    out = ca.Function("truth_out", [X.vec, U.vec, P.vec], [y], ["x", "u", "p"], ["y"])
    # RK4 does not preserve |q| = 1: renormalise after every step.
    xs = ca.SX.sym("x", len(states))
    qn = xs[6:10] / ca.norm_2(xs[6:10])
    project = ca.Function("truth_project", [xs], [ca.vertcat(xs[:6], qn, xs[10:])], ["x"], ["x_proj"])
    return ContinuousBlock("truth", plant_inputs(n), SENSOR_OUTPUTS, states, params,
                           "full rigid body, quaternion attitude (design page section 2)",
                           ode=ode, out=out, project=project,
                           trim=_trim(states, params, n, {"q_w": lambda a: ca.cos(a / 2),
                                                          "q_z": lambda a: ca.sin(a / 2)}))


def euler_states(n: int | None = None):
    n = n_motors() if n is None else n
    return (vec3("p", "m", "position, earth") + vec3("v", "m/s", "velocity, earth")
            + (Signal("phi", "rad", "roll"), Signal("theta", "rad", "pitch"), Signal("psi", "rad", "yaw"))
            + (Signal("phid", "rad/s", "roll rate"), Signal("thetad", "rad/s", "pitch rate"),
               Signal("psid", "rad/s", "yaw rate"))
            + motor_states(n))


def euler_plant() -> ContinuousBlock:
    """The paper's design model (Eq. 4) with the same actuators, gusts and contact."""
    n = n_motors()
    states, params = euler_states(n), vehicle_params(n)
    X, U, P = Symbols("x", states), Symbols("u", plant_inputs(n)), Symbols("p", params)
    p, v = X.v("p_x", "p_y", "p_z"), X.v("v_x", "v_y", "v_z")
    e, ed = X.v("phi", "theta", "psi"), X.v("phid", "thetad", "psid")
    F = X.v(*[s.name for s in motor_states(n)])
    R = euler_to_rot(e)
    acc, f_nongrav, _ = _translational_accel(P, U, p, v, R[:, 2], F)
    J = ca.vertcat(P["Jxx"], P["Jyy"], P["Jzz"])
    tau = motor_torques(F, effectiveness(P, n))
    edd = (tau - P["l"] * ca.vertcat(P["c4"], P["c5"], P["c6"]) * ed) / J
    xdot = ca.vertcat(v, acc, ed, edd, _actuators(P, U, F))
    ode = ca.Function("euler_ode", [X.vec, U.vec, P.vec], [xdot], ["x", "u", "p"], ["xdot"])
    gyro = euler_rate_matrix(euler_trig(e)) @ ed
    y = _sensors(U, p, v, quat_from_euler(e), gyro, R.T @ f_nongrav)
    out = ca.Function("euler_out", [X.vec, U.vec, P.vec], [y], ["x", "u", "p"], ["y"])
    return ContinuousBlock("euler", plant_inputs(n), SENSOR_OUTPUTS, states, params,
                           "the paper's simplified Euler design model (Eq. 4)", ode=ode, out=out,
                           trim=_trim(states, params, n, {"psi": lambda a: a}))


PLANTS = {"truth": truth_plant, "euler": euler_plant}
