"""The quaternion form of the FNTSM-TDE attitude loop (docs/laws.md, "8. The quaternion attitude loop"), checked
against values worked out by hand with numpy: the rotation vector, PX4's reduced attitude with a yaw
weight, one whole step, the yaw wrap, 80-90 deg of tilt, and the first-order agreement with the Euler
body-rate form about hover."""
from __future__ import annotations

import math

import numpy as np
import pytest
from test_controllers import L_ATT, check_motor_outputs, fntsm_gains, motor_torques_np, named, vec, w_cmd_np

from mbd.models.fntsm_tde import FORM_BODY_RATES, FORM_QUATERNION, fntsm_tde_attitude
from mbd.models.math3d import reduced_attitude_setpoint, rotation_vector


# --- numpy by hand ---------------------------------------------------------------------------------
def conj(q):
    return np.array([q[0], -q[1], -q[2], -q[3]])


def rotvec(q):
    """Axis times angle of the rotation q, the short way (|angle| <= pi)."""
    q = q if q[0] >= 0 else -q
    n = np.linalg.norm(q[1:])
    return np.zeros(3) if n == 0 else 2 * math.atan2(n, q[0]) * q[1:] / n


def reduced(geo, q, q_d, yaw_w):
    return geo.reduced(q, q_d, yaw_w)


def same_rotation(a, b, tol=1e-12):
    a, b = np.asarray(a), np.asarray(b)
    return min(np.max(np.abs(a - b)), np.max(np.abs(a + b))) < tol


# --- the pieces ------------------------------------------------------------------------------------
@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.3, 1.5, 3.0, 3.14159, -2.0])
@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 0, 1), (0.3, -0.8, 0.52)])
def test_rotation_vector_is_axis_times_angle(evalsx, geo, angle, axis):
    q = geo.quat_axis(axis, angle)
    want = np.asarray(axis) / np.linalg.norm(axis) * angle
    for qq in (q, -q):                                 # the same rotation either sign
        np.testing.assert_allclose(evalsx(rotation_vector, qq), want, rtol=1e-12, atol=1e-15)


def test_rotation_vector_takes_the_short_way(evalsx, geo):
    """A turn of 200 deg about x is one of -160 deg."""
    q = geo.quat_axis((1, 0, 0), math.radians(200))
    np.testing.assert_allclose(evalsx(rotation_vector, q), [math.radians(-160), 0, 0], rtol=1e-12)


Q_MEAS, Q_SP = (0.2, -0.1, 0.7), (-0.3, 0.25, -1.2)


@pytest.mark.parametrize("yaw_w", [0.0, 0.4, 1.0])
def test_reduced_attitude_turns_the_thrust_axis_first_then_the_weighted_yaw(evalsx, geo, yaw_w):
    q, q_d = geo.quat_zyx(*Q_MEAS), geo.quat_zyx(*Q_SP)
    got = evalsx(reduced_attitude_setpoint, q, q_d, yaw_w)
    assert same_rotation(got, reduced(geo, q, q_d, yaw_w))
    # whatever the weight, the thrust axis is the set-point's
    np.testing.assert_allclose(geo.quat_rot(got)[:, 2], geo.quat_rot(q_d)[:, 2], atol=1e-12)
    if yaw_w == 1.0:
        assert same_rotation(got, q_d)


def test_reduced_attitude_takes_the_full_setpoint_when_the_thrust_axes_are_opposite(evalsx, geo):
    q, q_d = geo.quat_zyx(0.0, 0.0, 0.3), geo.quat_zyx(math.pi, 0.0, -0.2)
    assert same_rotation(evalsx(reduced_attitude_setpoint, q, q_d, 0.4), q_d)


# --- one step of the block -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fntsm(blockkit):
    return blockkit(fntsm_tde_attitude, "tde")


def q_u(kit, q, q_sp, sp_w, gyro, thrust=7.4):
    return kit.u(sp_thrust=thrust, **{f"meas_q_{c}": v for c, v in zip("wxyz", q)},
                 **{f"sp_q_{c}": v for c, v in zip("wxyz", q_sp)}, **named("sp_w", sp_w), **named("meas_gyro", gyro))


def test_quaternion_step_by_hand(fntsm, geo, vehicle, arm):
    """att_form quaternion, raw estimate, no lag model: e = rotvec(q^-1 q_d'), q_d' the reduced set-point;
    ed = R(q^-1 q_d') w_d - w; s and w_cmd as on the page per body axis; tau = J_bar w_cmd + tau_mem -
    J_bar (w - w_prev) / L, through the mixer."""
    over = dict(att_form=FORM_QUATERNION, lag_model=0, tau_tde_a=0.0, That_max=10.0, yaw_w=0.4)
    v, beta, k1, k2, Jb = fntsm_gains(fntsm, **over)
    q, q_sp = geo.quat_zyx(0.1, -0.05, 0.3), geo.quat_zyx(0.13, -0.02, 0.36)
    sp_w, w = np.array([0.2, -0.1, 0.05]), np.array([0.05, -0.02, 0.01])
    w_prev = w - L_ATT * np.array([1.0, -0.5, 0.2])
    Fc = np.array([1.9, 1.8, 1.85, 1.82])
    x = fntsm.x(k=3, **{f"Fc_prev_{i + 1}": Fc[i] for i in range(4)}, **named("w_prev", w_prev))
    xn, y = fntsm.step(x, q_u(fntsm, q, q_sp, sp_w, w), fntsm.p(**over))
    q_e = geo.qmul(conj(q), reduced(geo, q, q_sp, 0.4))
    e, ed = rotvec(q_e), geo.quat_rot(q_e) @ sp_w - w
    s, wc = w_cmd_np(e, ed, beta, v["gamma_a"], k1, k2, v["rho_a"], geo)
    assert np.all(np.abs(wc) < v["wcmd_max"])
    tau = Jb * wc + motor_torques_np(Fc, arm, abs(vehicle["rotor_1_km"])) - Jb * (w - w_prev) / L_ATT
    np.testing.assert_allclose([y["s_phi"], y["s_theta"], y["s_psi"]], s, rtol=1e-10)
    check_motor_outputs(y, 7.4, tau, vehicle, arm)
    np.testing.assert_allclose(vec(xn, "w_prev"), w, rtol=1e-15)


@pytest.mark.parametrize("yaw_w", [1.0, 0.4])
def test_quaternion_yaw_error_is_continuous_across_the_wrap(fntsm, geo, yaw_w):
    """Level, set-point yaw 3.1 rad, measured yaw swept through +-pi: the body-z error is the short way
    (yaw_w of sp - meas wrapped), continuous where the measured yaw jumps from +pi to -pi."""
    p = fntsm.p(att_form=FORM_QUATERNION, yaw_w=yaw_w)
    got = []
    for meas in np.linspace(2.9, 3.4, 11):
        meas_w = math.atan2(math.sin(meas), math.cos(meas))        # as a sensor reports it, in (-pi, pi]
        xn, y = fntsm.step(fntsm.x(k=5), q_u(fntsm, geo.quat_zyx(0, 0, meas_w), geo.quat_zyx(0, 0, 3.1), (0, 0, 0),
                                             (0, 0, 0)), p)
        got.append(y["s_psi"])                                       # ed = 0: s = e
        assert y["s_psi"] == pytest.approx(yaw_w * (3.1 - meas), abs=1e-12)
    assert np.max(np.abs(np.diff(got))) < 0.06


@pytest.mark.parametrize("tilt", [(math.radians(80), 0.0), (math.radians(89.9), 0.0), (0.0, math.radians(90.0)),
                                  (math.radians(60), math.radians(60))])
def test_quaternion_form_at_80_to_90_deg_of_tilt_points_the_thrust_back(fntsm, geo, tilt):
    """Measured roll/pitch far from a level set-point (pitch 90 deg is the Euler singularity): every output
    is finite, the surfaces are the rotation vector back to level, and the torque turns the thrust axis
    back (its component along the error axis has the error's sign)."""
    p, yaw_w = fntsm.p(att_form=FORM_QUATERNION), fntsm.values()["yaw_w"]
    q = geo.quat_zyx(tilt[0], tilt[1], 0.2)
    q_sp = geo.quat_zyx(0.0, 0.0, 0.2)
    xn, y = fntsm.step(fntsm.x(k=5, **named("w_prev", (0, 0, 0))), q_u(fntsm, q, q_sp, (0, 0, 0), (0, 0, 0)), p)
    assert all(np.isfinite(list(y.values()))) and all(np.isfinite(list(xn.values())))
    e = np.array([y["s_phi"], y["s_theta"], y["s_psi"]])
    np.testing.assert_allclose(e, rotvec(geo.qmul(conj(q), reduced(geo, q, q_sp, yaw_w))), atol=1e-9)
    assert vec(y, "tau")[:2] @ e[:2] > 0


def test_small_errors_agree_with_the_euler_body_rate_form_to_first_order(fntsm, geo):
    """About hover, with errors of 0.01 rad and yaw_w = 1, the quaternion and the Euler body-rate forms
    command the same torques up to terms of second order in the errors."""
    att, sp = np.array([0.01, -0.008, 0.02]), np.array([0.018, -0.014, 0.026])
    rates = np.array([0.02, -0.01, 0.015])
    common = dict(lag_model=0, tau_tde_a=0.0, yaw_w=1.0)
    x = fntsm.x(k=5, **named("w_prev", (0, 0, 0)))
    _, y_e = fntsm.step(x, fntsm.u(sp_thrust=7.4, sp_phi=sp[0], sp_theta=sp[1], sp_psi=sp[2], meas_phi=att[0],
                                   meas_theta=att[1], meas_psi=att[2], **named("meas_gyro", (0, 0, 0)),
                                   sp_phid=rates[0], sp_thetad=rates[1], sp_psid=rates[2]),
                        fntsm.p(att_form=FORM_BODY_RATES, **common))
    _, y_q = fntsm.step(x, q_u(fntsm, geo.quat_zyx(*att), geo.quat_zyx(*sp), rates, (0, 0, 0)),
                        fntsm.p(att_form=FORM_QUATERNION, **common))
    te, tq = vec(y_e, "tau"), vec(y_q, "tau")
    assert np.max(np.abs(te)) > 1e-4                                # a real command, not zero against zero
    np.testing.assert_allclose(tq, te, rtol=0.05, atol=0.02 * np.max(np.abs(te)))
