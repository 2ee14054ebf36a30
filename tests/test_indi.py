"""The INDI attitude loop (models/indi.py, Smeur, Chu and de Croon 2016) against values worked by hand with
numpy and scipy: the second-order filter, the synchronisation of the filtered angular acceleration with the
filtered actuator state, one whole step (attitude error, outer law, increment, effectiveness inverse through
the mixer), the torque-space form against the paper's per-motor ``u = u_f + G^+ (nu - wdot_f)``, the attitude
error at the yaw wrap and at 80-90 deg of tilt; then a closed-loop hover in gusts and determinism.

The law is registered by this repository's project (``mbd.models.indi`` in pyproject.toml's [tool.mbd]
models), so the back-to-back checks that run over every registered law (tests/test_codegen.py, test_fmu.py,
test_pil.py ...) take it as they take PID and TDE; here only what is particular to INDI."""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal
from test_controllers import L_ATT, motor_torques_np, named, vec
from test_quaternion_attitude import conj, rotvec

from mbd.models.controllers import CONTROLLERS
from mbd.models.indi import LAWS, indi_attitude, lowpass2, lowpass2_coefficients

SIGNS = np.array([(1, 1, 1), (-1, 1, -1), (-1, -1, 1), (1, -1, -1)], float)   # X frame (models/vehicle.py)


@pytest.fixture(scope="module")
def registered():
    """The law as the project registers it (its blocks built and checked against the contract)."""
    assert "indi" in CONTROLLERS, "mbd.models.indi is not among the project's models"
    law = CONTROLLERS["indi"]
    assert law.name == LAWS[0].name and law.motor == "indi"
    return law


@pytest.fixture(scope="module")
def kit(registered, blockkit):
    return blockkit(indi_attitude, "indi")


# --- numpy by hand -----------------------------------------------------------------------------------
def biquad_np(omega, zeta, L):
    """(b, a) of omega^2 / (s^2 + 2 zeta omega s + omega^2), bilinear transform pre-warped at omega (scipy)."""
    fs = omega / (2 * math.tan(omega * L / 2))        # s = 2 fs (z - 1) / (z + 1) maps j omega exactly
    return scipy.signal.bilinear([omega ** 2], [1.0, 2 * zeta * omega, omega ** 2], fs)


def B_np(a, c):
    """Torque per motor thrust of the X frame (3 x 4)."""
    return np.vstack([a * (SIGNS[:, 0]), a * SIGNS[:, 1], c * SIGNS[:, 2]])


def lag_np(cmd, state, L, tau):
    """(end, mean over the period) of a first-order lag from ``state`` driven by ``cmd`` held over L."""
    d = math.exp(-L / tau)
    return cmd + (state - cmd) * d, cmd + (state - cmd) * (tau / L) * (1 - d)


def gains(kit, **over):
    v = kit.values(**over)
    J = np.array([v["Jxx"], v["Jyy"], v["Jzz"]])
    return v, J, np.array([v["K_att_rp"]] * 2 + [v["K_att_y"]]), np.array([v["K_rate_rp"]] * 2 + [v["K_rate_y"]])


def u_of(kit, q, q_sp, gyro, sp_rates=(0, 0, 0), thrust=7.4):
    return kit.u(sp_thrust=thrust, **{f"meas_q_{c}": v for c, v in zip("wxyz", q)},
                 **{f"sp_q_{c}": v for c, v in zip("wxyz", q_sp)}, **named("meas_gyro", gyro),
                 sp_phid=sp_rates[0], sp_thetad=sp_rates[1], sp_psid=sp_rates[2])


def taps_x(prefix, taps):
    """Filter memory as states: ``taps`` = (in1, in2, out1, out2), each a 3-vector."""
    return {f"{prefix}_{t}_{a}": float(v[i]) for t, v in zip(("in1", "in2", "out1", "out2"), taps)
            for i, a in enumerate("xyz")}


# --- the filter ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("omega, zeta", [(50.27, 0.7071), (20.0, 0.4), (150.0, 1.1)])
def test_filter_is_the_prewarped_bilinear_transform(evalsx, omega, zeta):
    b, a = biquad_np(omega, zeta, L_ATT)
    b0, b1, b2, a1, a2 = (float(c[0]) for c in evalsx(lambda w, z: lowpass2_coefficients(w, z, L_ATT), omega, zeta))
    np.testing.assert_allclose([b0, b1, b2], b, rtol=1e-12)
    np.testing.assert_allclose([1.0, a1, a2], a, rtol=1e-12, atol=1e-15)
    gain = lambda w: abs(np.polyval(b[::-1], np.exp(-1j * w * L_ATT)) / np.polyval(a[::-1], np.exp(-1j * w * L_ATT)))
    assert gain(0.0) == pytest.approx(1.0, rel=1e-12)                  # no bias on a steady signal
    if zeta == 0.7071:                                                 # Butterworth: -3 dB at the cut-off
        assert gain(omega) == pytest.approx(1 / math.sqrt(2), rel=1e-4)
    # one step of the direct form I with arbitrary memory
    x, taps = 0.7, (0.1, -0.3, 0.25, 0.05)
    got = evalsx(lambda *t: lowpass2(t[0], t[1:], (b0, b1, b2, a1, a2)), x, *taps)[0]
    assert got == pytest.approx(b[0] * x + b[1] * taps[0] + b[2] * taps[1] - a[1] * taps[2] - a[2] * taps[3],
                                rel=1e-14)


# --- one whole step --------------------------------------------------------------------------------------
def test_one_step_by_hand(kit, geo, vehicle, arm):
    """e = rotvec(q^-1 q_d'), w_sp = K_att e + W(q) Thetad_d, nu = K_rate (w_sp - w); w_f = H(w), wdot_f =
    (w_f - w_f[k-1]) / L; tau_f = H(mean of the lag of tau_c); F = [1..1; B]^-1 [T; tau_f + J (nu - wdot_f)]."""
    v, J, K_att, K_rate = gains(kit)
    att, att_sp, sp_rates = (0.1, -0.05, 0.3), (0.13, -0.02, 0.36), np.array([0.1, -0.05, 0.02])
    q, q_sp = geo.quat_zyx(*att), geo.quat_zyx(*att_sp)
    w = np.array([0.05, -0.02, 0.01])
    wt = [np.array([0.04, -0.01, 0.012]), np.array([0.035, 0.0, 0.011]), np.array([0.041, -0.012, 0.0115]),
          np.array([0.036, -0.002, 0.0108])]
    tt = [np.array([0.01, -0.02, 0.003]), np.array([0.008, -0.018, 0.002]), np.array([0.009, -0.019, 0.0025]),
          np.array([0.007, -0.017, 0.0021])]
    tau_c, tau_a = np.array([0.02, -0.03, 0.004]), np.array([0.012, -0.022, 0.003])
    x = kit.x(k=7, **named("tau_c", tau_c), **named("tau_a", tau_a), **taps_x("wf", wt), **taps_x("tf", tt))
    xn, y = kit.step(x, u_of(kit, q, q_sp, w, sp_rates), kit.p())

    e = rotvec(geo.qmul(conj(q), geo.reduced(q, q_sp, v["yaw_w"])))
    w_sp = K_att * e + geo.W(att[0], att[1]) @ sp_rates
    assert np.all(np.abs(w_sp) < [v["rate_max_rp"]] * 2 + [v["rate_max_y"]])
    nu = K_rate * (w_sp - w)
    assert np.all(np.abs(nu) < v["nu_max"])
    b, a = biquad_np(v["omega_f"], v["zeta_f"], L_ATT)
    filt = lambda x0, t: b[0] * x0 + b[1] * t[0] + b[2] * t[1] - a[1] * t[2] - a[2] * t[3]
    w_f = filt(w, wt)
    wdot_f = (w_f - wt[2]) / L_ATT
    end, mean = lag_np(tau_c, tau_a, L_ATT, v["tau_motor"])
    tau_f = filt(mean, tt)
    dtau = J * (nu - wdot_f)
    M = np.vstack([np.ones(4), B_np(arm, abs(vehicle["rotor_1_km"]))])
    F = np.linalg.solve(M, np.concatenate([[7.4], tau_f + dtau]))

    for name, want in (("rate_sp", w_sp), ("nu", nu), ("wdot_f", wdot_f), ("tau_f", tau_f), ("dtau", dtau)):
        np.testing.assert_allclose(vec(y, name), want, rtol=1e-10, atol=1e-13, err_msg=name)
    np.testing.assert_allclose([y[f"cmd_F_{i}"] for i in range(1, 5)], F, rtol=1e-12)
    assert y["mix_sat"] == 0.0
    np.testing.assert_allclose(vec(xn, "tau_c"), motor_torques_np(F, arm, abs(vehicle["rotor_1_km"])), rtol=1e-10)
    np.testing.assert_allclose(vec(xn, "tau_a"), end, rtol=1e-13)
    for pre, x0, t, out in (("wf", w, wt, w_f), ("tf", mean, tt, tau_f)):   # the memory shifts by one
        for name, want in (("in1", x0), ("in2", t[0]), ("out1", out), ("out2", t[2])):
            np.testing.assert_allclose(vec(xn, f"{pre}_{name}"), want, rtol=1e-13, err_msg=f"{pre}_{name}")


def _flight_of_steps(kit, geo, n, disturbance=(0.0, 0.0, 0.0), moving=True, seed=3):
    """The block in a loop with an exact one-axis-per-axis rigid body (J w' = tau + d, no gyroscopic term)
    and the nominal motor lag applied to the torques it commands; set-points move at random (``moving``) or
    stay level, the attitude input stays level (the filters and the increment are what is looked at).
    Returns the outputs of every step."""
    rng = np.random.default_rng(seed)
    v, J, _, _ = gains(kit)
    p = kit.p()
    x = kit.x()
    w, torque = np.zeros(3), np.zeros(3)            # body rate and the motors' torque (the lag's state)
    d = np.asarray(disturbance, float)
    out = []
    for _ in range(n):
        q_sp = geo.quat_zyx(*(rng.normal(0, 0.05, 3) if moving else (0, 0, 0)))
        xd, y = kit.step(x, u_of(kit, geo.quat_zyx(0, 0, 0), q_sp, w), p)
        x = np.array([xd[s] for s in kit.state_names])
        out.append(y)
        cmd = vec(y, "tau")
        end, mean = lag_np(cmd, torque, L_ATT, v["tau_motor"])
        w = w + L_ATT * (mean + d) / J                  # exact: the mean torque over the period
        torque = end
    return out, J


def test_filtered_acceleration_and_actuator_state_are_synchronised(kit, geo):
    """With the actuator model right, the filtered angular acceleration is the filtered actuator torque over J
    at every step (the same filter on the same physics): 1e-9 of the signal, from the first step on."""
    out, J = _flight_of_steps(kit, geo, 400)
    wdot = np.array([vec(y, "wdot_f") for y in out])
    tau_f = np.array([vec(y, "tau_f") for y in out])
    assert np.max(np.abs(wdot)) > 0.5                      # the loop moves: not zero against zero
    np.testing.assert_allclose(wdot, tau_f / J, atol=1e-9 * np.max(np.abs(wdot)))


def test_increment_takes_out_a_constant_disturbance_torque(kit, geo):
    """A constant torque d on the body, from rest: at every step the filtered angular acceleration exceeds the
    filtered actuator torque over J by exactly the filtered d / J (its step response), and once settled the
    commanded torque is -d and the body at rest: the increment replaces the model of d (no integrator)."""
    d = np.array([0.03, -0.02, 0.005])
    out, J = _flight_of_steps(kit, geo, 4000, disturbance=d, moving=False)
    v = kit.values()
    b, a = biquad_np(v["omega_f"], v["zeta_f"], L_ATT)
    # d acts from the first step on, the gyro sees it one step later: the filter's step response, delayed
    step = np.concatenate([[0.0], scipy.signal.lfilter(b, a, np.ones(len(out) - 1))])
    seen = np.array([vec(y, "wdot_f") - vec(y, "tau_f") / J for y in out])
    np.testing.assert_allclose(seen, np.outer(step, d / J), rtol=1e-9, atol=1e-9 * np.max(np.abs(d / J)))
    np.testing.assert_allclose(vec(out[-1], "tau"), -d, rtol=1e-4)
    np.testing.assert_allclose(vec(out[-1], "nu"), 0.0, atol=1e-3)


def test_torque_space_is_the_papers_per_motor_increment(kit, geo, vehicle, arm):
    """The paper's form per motor: every motor's command through its own nominal lag and the same filter,
    u = u_f + G^+ (nu - wdot_f) with G = J^-1 B, the collective thrust from the position loop. Over a flight
    of steps it is the block's command to 1e-12 (the block filters the three torques instead)."""
    v, J, _, _ = gains(kit)
    B = B_np(arm, abs(vehicle["rotor_1_km"]))
    G_pinv = np.linalg.pinv(B / J[:, None])
    b, a = biquad_np(v["omega_f"], v["zeta_f"], L_ATT)
    x, p = kit.x(), kit.p()
    Fc, Fa, ftaps = np.zeros(4), np.zeros(4), [np.zeros(4)] * 4    # at rest: the plant's trim is torque-free
    w, wtaps = np.zeros(3), None
    for k in range(120):
        thrust = 7.4 + 0.5 * math.sin(0.1 * k)
        q_sp = geo.quat_zyx(0.03 * math.sin(0.05 * k), 0.03 * math.cos(0.04 * k), 0.1 + 0.05 * math.sin(0.02 * k))
        xd, y = kit.step(x, u_of(kit, geo.quat_zyx(0.02, -0.01, 0.1), q_sp, w, thrust=thrust), p)
        x = np.array([xd[s] for s in kit.state_names])
        wtaps = wtaps or [w.copy()] * 4
        w_f = b[0] * w + b[1] * wtaps[0] + b[2] * wtaps[1] - a[1] * wtaps[2] - a[2] * wtaps[3]
        wdot_f = (w_f - wtaps[2]) / L_ATT
        wtaps = [w.copy(), wtaps[0], w_f, wtaps[2]]
        end, mean = lag_np(Fc, Fa, L_ATT, v["tau_motor"])
        u_f = b[0] * mean + b[1] * ftaps[0] + b[2] * ftaps[1] - a[1] * ftaps[2] - a[2] * ftaps[3]
        ftaps = [mean, ftaps[0], u_f, ftaps[2]]
        u = u_f + G_pinv @ (vec(y, "nu") - wdot_f) + (thrust - u_f.sum()) / 4
        F = np.array([y[f"cmd_F_{i}"] for i in range(1, 5)])
        assert y["mix_sat"] == 0.0
        np.testing.assert_allclose(F, u, rtol=1e-12, atol=1e-12, err_msg=f"step {k}")
        Fc, Fa = F, end
        w = 0.05 * np.array([math.sin(0.05 * k), math.cos(0.07 * k) - 1, math.sin(0.03 * k)])   # arbitrary inputs


# --- the attitude error ----------------------------------------------------------------------------------
@pytest.mark.parametrize("yaw_w", [1.0, 0.4])
def test_yaw_error_takes_the_short_way_across_the_wrap(kit, geo, yaw_w):
    """Level, set-point yaw 3.1 rad, measured yaw swept through +-pi (as a sensor reports it): the body-z
    rate set-point is K_att_y yaw_w (3.1 - yaw) the short way, continuous where the measurement jumps."""
    v, _, K_att, _ = gains(kit, yaw_w=yaw_w)
    p = kit.p(yaw_w=yaw_w, rate_max_y=50.0)
    got = []
    for meas in np.linspace(2.9, 3.4, 11):
        meas_w = math.atan2(math.sin(meas), math.cos(meas))
        _, y = kit.step(kit.x(k=5), u_of(kit, geo.quat_zyx(0, 0, meas_w), geo.quat_zyx(0, 0, 3.1), (0, 0, 0)), p)
        assert y["rate_sp_z"] == pytest.approx(K_att[2] * yaw_w * (3.1 - meas), abs=1e-12)
        got.append(y["rate_sp_z"])
    assert np.max(np.abs(np.diff(got))) < K_att[2] * 0.06


@pytest.mark.parametrize("tilt", [(math.radians(80), 0.0), (math.radians(89.9), 0.0), (0.0, math.radians(90.0)),
                                  (math.radians(60), math.radians(60))])
def test_high_tilt_points_the_thrust_back(kit, geo, tilt):
    """Measured roll/pitch far from a level set-point (90 deg of pitch is the Euler singularity): every output
    finite, the rate set-point K_att times the rotation vector back to level, and the torque turns the thrust
    axis back (along the error's roll/pitch axis), saturated or not."""
    v, _, K_att, _ = gains(kit)
    p = kit.p(rate_max_rp=50.0, rate_max_y=50.0)
    q, q_sp = geo.quat_zyx(tilt[0], tilt[1], 0.2), geo.quat_zyx(0.0, 0.0, 0.2)
    xn, y = kit.step(kit.x(k=5), u_of(kit, q, q_sp, (0, 0, 0)), p)
    assert all(np.isfinite(list(y.values()))) and all(np.isfinite(list(xn.values())))
    e = rotvec(geo.qmul(conj(q), geo.reduced(q, q_sp, v["yaw_w"])))
    np.testing.assert_allclose(vec(y, "rate_sp"), K_att * e, rtol=1e-9, atol=1e-12)
    assert vec(y, "tau")[:2] @ e[:2] > 0


def test_folded_block_takes_no_euler_angle(registered):
    """Its set-point is the quaternion with the Euler rates as feed-forward; no Euler angle enters (beside
    them only what the failure detector says of each motor)."""
    from mbd.models.common import motor_health
    names = {s.name for s in indi_attitude().fold().inputs} - {s.name for s in motor_health()}
    assert names == {"sp_thrust", "sp_phid", "sp_thetad", "sp_psid", "meas_q_w", "meas_q_x", "meas_q_y", "meas_q_z",
                     "sp_q_w", "sp_q_x", "sp_q_y", "sp_q_z", "meas_gyro_x", "meas_gyro_y", "meas_gyro_z"}


# --- closed loop -------------------------------------------------------------------------------------------
def _hover(flight):
    return flight.scenario(z=3.0, duration_s=20.0, gust=True, preset="gps")


def test_closed_loop_hover_in_gusts_holds(registered, sim_factory, flight):
    """The paired PID position loop and the INDI attitude loop hold a 20 s hover in gusts with GPS-like errors
    on the truth plant: no ground contact, every value finite, position within 0.15 m RMS and 0.5 m at worst."""
    from mbd.sim.metrics import flight_metrics

    sc = _hover(flight)
    sim = sim_factory("truth", "indi")
    res, exo, _ = flight.fly(sim, sc, seed=4)
    m = flight_metrics(res, sc)
    assert m["finite"] and not m["crashed"]
    assert max(m["rmse_x"], m["rmse_y"], m["rmse_z"]) < 0.15, m
    assert m["max_error"] < 0.5 and m["rmse_thrust_axis"] < 15.0, m
    assert np.mean(exo[:, sim.loop.exo.names.index("gust_x")]) > 1.0       # the gusts were there


def test_same_seed_same_bytes(registered, sim_factory, flight):
    sc = _hover(flight)
    sim = sim_factory("truth", "indi")
    a, b, c = (flight.fly(sim, sc, seed=s)[0].log for s in (7, 7, 8))
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()


# --- generated C (the committed tree; test_codegen.py flies it back to back with every registered law) -----
def test_committed_tree_runs_the_blocks_at_their_rates_and_takes_no_euler_angle(registered):
    from mbd.codegen.generate import committed

    d = committed().desc.controller("indi")
    assert [(s.block, s.every_ticks) for s in d.steps] == [("pid_pos", 8), ("indi", 5)]     # 250 / 400 Hz
    names = [n for n, _ in d.step("indi").inputs]
    assert not {"sp_phi", "sp_theta", "sp_psi", "meas_phi", "meas_theta", "meas_psi"} & set(names)
