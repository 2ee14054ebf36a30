"""Signal tables and helpers shared by the controllers (wiring by name)."""
from __future__ import annotations

from dataclasses import replace

import casadi as ca

from mbd.core.blocks import Signal, vec3
from mbd.core.params import model_ref, switch
from mbd.models.math3d import lowpass_alpha, quat_canonical, quat_conj, quat_mul, wrap_angle
from mbd.models.airframe import effectiveness, n_motors, rotor_params
from mbd.models.vehicle import actuator_inputs, vehicle_table


def _bounded(signals, lo, hi):
    """Signals with the range a generated controller accepts as valid input."""
    return tuple(replace(s, lo=lo, hi=hi) for s in signals)


# Input ranges: what a flight controller can meet in flight; anything outside
# (or non-finite) is a sensor or link fault and the step is refused.
POS_RANGE_M, VEL_RANGE_M_S, ACC_RANGE_M_S2 = 1e5, 150.0, 400.0
ANGLE_RANGE_RAD, RATE_RANGE_RAD_S = 7.0, 60.0

REFERENCE = (_bounded(vec3("ref_pos", "m", "reference position"), -POS_RANGE_M, POS_RANGE_M)
             + _bounded(vec3("ref_vel", "m/s", "reference velocity"), -VEL_RANGE_M_S, VEL_RANGE_M_S)
             + _bounded(vec3("ref_acc", "m/s^2", "reference acceleration"), -ACC_RANGE_M_S2, ACC_RANGE_M_S2)
             + (Signal("ref_psi", "rad", "reference yaw", lo=-ANGLE_RANGE_RAD, hi=ANGLE_RANGE_RAD),))
MEAS_EULER = _bounded((Signal("meas_phi", "rad", "measured roll"), Signal("meas_theta", "rad", "measured pitch"),
                       Signal("meas_psi", "rad", "measured yaw")), -ANGLE_RANGE_RAD, ANGLE_RANGE_RAD)
# the estimator's attitude as a quaternion; a component outside +-QUAT_RANGE is a fault (a unit
# quaternion has none above 1; the controllers normalise what they get)
QUAT_RANGE = 1.5
MEAS_QUAT = _bounded((Signal("meas_q_w", "1", "measured attitude quaternion, scalar"),)
                     + vec3("meas_q", "1", "measured attitude quaternion, vector"), -QUAT_RANGE, QUAT_RANGE)
GYRO = _bounded(vec3("meas_gyro", "rad/s", "gyro, body rates"), -RATE_RANGE_RAD_S, RATE_RANGE_RAD_S)
MEAS_NAV = (_bounded(vec3("meas_pos", "m", "measured position"), -POS_RANGE_M, POS_RANGE_M)
            + _bounded(vec3("meas_vel", "m/s", "measured velocity"), -VEL_RANGE_M_S, VEL_RANGE_M_S)
            + MEAS_QUAT
            + _bounded(vec3("meas_acc", "m/s^2", "accelerometer, specific force in body axes"),
                       -ACC_RANGE_M_S2, ACC_RANGE_M_S2))
# the Euler attitude loop errs on the angles and takes their sines from the quaternion
MEAS_ATT_EULER = MEAS_EULER + MEAS_QUAT + GYRO
MEAS_ATT_QUAT = MEAS_QUAT + GYRO
# What every position loop hands to every attitude loop (held between updates); SETPOINT_QUAT adds
# the same attitude set-point as a quaternion for an attitude loop that errs on quaternions.
SETPOINT = (Signal("sp_thrust", "N", "collective thrust set-point"),
            Signal("sp_phi", "rad", "roll set-point"), Signal("sp_theta", "rad", "pitch set-point"),
            Signal("sp_psi", "rad", "yaw set-point"),
            Signal("sp_phid", "rad/s", "roll-rate set-point"), Signal("sp_thetad", "rad/s", "pitch-rate set-point"),
            Signal("sp_psid", "rad/s", "yaw-rate set-point"))
SETPOINT_QUAT = SETPOINT + ((Signal("sp_q_w", "1", "attitude set-point quaternion, scalar"),)
                             + vec3("sp_q", "1", "attitude set-point quaternion, vector"))
# the set-point's own angular rate, in its axes, from successive quaternion set-points (design page 8)
SETPOINT_BODY_RATES = vec3("sp_w", "rad/s", "angular rate of the attitude set-point, in its axes")


def motor_commands():
    """The motor commands a law outputs: ``cmd_F_1 .. cmd_F_N``, N the airframe's motors."""
    return actuator_inputs()

# Switch values shared by several blocks: the index of each name is its value in the law.
SP_RATES = ("zero", "held", "filtered")
SP_RATE_ZERO, SP_RATE_HELD, SP_RATE_FILTERED = range(3)
ACC_SOURCES = ("differenced", "accelerometer")
ACC_DIFFERENCED, ACC_IMU = range(2)
OFF_ON = ("off", "on")


def sp_rate_switch():
    return switch("sp_rate", SP_RATES, "filtered",
                  "attitude set-point rates: zero, differenced and held, or differenced and filtered")


def acc_source_switch(what: str):
    return switch("acc_source", ACC_SOURCES, "accelerometer",
                  f"acceleration for {what}: differenced velocity or accelerometer (4a)")


def lag_model_switch(what: str):
    return switch("lag_model", OFF_ON, "on", f"pass the remembered {what} through the motor-lag model (4a)")


def nominal(*names: str):
    """Model-reference parameters: the controller's nominal values of these vehicle parameters."""
    table = vehicle_table()
    return tuple(model_ref(table[n]) for n in names)


def nominal_geometry():
    """Model-reference parameters of the airframe's geometry (``rotor_<i>_px ... _km``, nominal values)."""
    return tuple(model_ref(p) for p in rotor_params(n_motors()))


def nominal_effectiveness(P):
    """The effectiveness matrix (4 x N) of the nominal geometry among a block's parameters ``P``."""
    return effectiveness(P, n_motors())


def motor_health():
    """What the failure detector tells a law: ``motor_ok_<i>``, 1 running, 0 lost (an exogenous input)."""
    return tuple(Signal(f"motor_ok_{i}", "1", f"motor {i} running (1) or reported lost (0)", 1.0, lo=0.0, hi=1.0)
                 for i in range(1, n_motors() + 1))


def allocate_nominal(T, tau, P, U, mode):
    """The allocation of a law's motor block on its nominal geometry, told which motors are lost (``U`` has
    :func:`motor_health`); returns motor thrusts, achievable torques, saturation flag."""
    from mbd.models.airframe import current, effectiveness_of, motor_limits
    from mbd.models.allocation import allocate, keeps_yaw
    ok = U.v(*[s.name for s in motor_health()])
    return allocate(T, tau, nominal_effectiveness(P), motor_limits(P, n_motors()), mode, ok=ok,
                    yaw_kept=keeps_yaw(effectiveness_of(current())))


def counter_state() -> Signal:
    return Signal("k", "1", "steps taken since start")


def setpoint_rates(prev, now, rate_prev, mode, L, tau_sp, first):
    """Attitude set-point rates for the attitude loop (design page section 4).

    Differenced only when the position loop updates (every L), then held; mode
    selects zero / held difference / one-pole filtered difference.
    """
    d = now - prev
    d[2] = wrap_angle(d[2])
    raw = ca.if_else(first, ca.DM.zeros(3), d / L)
    alpha = lowpass_alpha(L, tau_sp)
    filt = rate_prev + alpha * (raw - rate_prev)
    return ca.if_else(mode == SP_RATE_ZERO, ca.DM.zeros(3),
                      ca.if_else(mode == SP_RATE_HELD, raw, filt))


def setpoint_body_rates(q_prev, q_now, rate_prev, mode, L, tau_sp, first):
    """The set-point's angular rate in its own axes, ``2 vec(q_prev^-1 q_now) / L`` (the shorter way;
    first order in the turn of one period: 0.02 rad at 5 rad/s, where it is 1e-4 short), differenced
    when the position loop updates and held or filtered like the Euler set-point rates."""
    d = quat_canonical(quat_mul(quat_conj(q_prev), q_now))
    raw = ca.if_else(first, ca.DM.zeros(3), 2 * ca.vertcat(d[1], d[2], d[3]) / L)
    alpha = lowpass_alpha(L, tau_sp)
    filt = rate_prev + alpha * (raw - rate_prev)
    return ca.if_else(mode == SP_RATE_ZERO, ca.DM.zeros(3),
                      ca.if_else(mode == SP_RATE_HELD, raw, filt))


def lag_response(cmd_prev, lag_prev, L, tau):
    """First-order lag driven by ``cmd_prev`` (ZOH over L) from ``lag_prev``.

    Returns (value at the end of the period, mean over the period): what the
    motors delivered while the last command acted, as the controller models it.
    """
    decay = ca.exp(-L / tau)                     # parameters only: computed once, in the derived parameters
    end = cmd_prev + (lag_prev - cmd_prev) * decay
    mean = cmd_prev + (lag_prev - cmd_prev) * ((tau / L) * (1 - decay))
    return end, mean
