"""Controller blocks against values worked out by hand from the design page
(sections 3, 4, 4a and 6): one step of each block with chosen states and
inputs, the expected value written from the page's formulas in numpy.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from mbd.models.fntsm_tde import fntsm_tde_attitude
from mbd.models.fpid_tde import fpid_tde_position
from mbd.models.math3d import abs_pow_pair, sig_pow, wrap_angle
from mbd.models.airframe import effectiveness_of, load
from mbd.models.allocation import allocate
from mbd.models.pid import pid_attitude, pid_position
from mbd.models.setpoint import attitude_from_force, limit_force

L_POS, L_ATT = 0.004, 0.0025


def vec(d, prefix, axes="xyz"):
    return np.array([d[f"{prefix}_{a}"] for a in axes])


def named(prefix, v, axes="xyz"):
    return {f"{prefix}_{a}": float(x) for a, x in zip(axes, v)}


def motor_torques_np(F, a, c):
    F = np.asarray(F)
    return np.array([a * (F[0] - F[1] - F[2] + F[3]), a * (F[0] + F[1] - F[2] - F[3]),
                     c * (F[0] - F[1] + F[2] - F[3])])


def unsaturated_mix_np(T, tau, a, c):
    """Inverse of the X-frame mixing: F_i = T/4 + (sx tau_x + sy tau_y) / (4a) + sz tau_z / (4c)."""
    signs = np.array([(1, 1, 1), (-1, 1, -1), (-1, -1, 1), (1, -1, -1)])
    return T / 4 + (signs[:, 0] * tau[0] + signs[:, 1] * tau[1]) / (4 * a) + signs[:, 2] * tau[2] / (4 * c)


# --- math3d ------------------------------------------------------------------------
def test_sig_is_signed_power(evalsx):
    """sig(a)^r = |a|^r sign(a) (as sign(a) exp(r log|a|)): odd, exactly 0 at 0."""
    for a, r, want in ((-8.0, 1 / 3, -2.0), (4.0, 0.5, 2.0), (0.0, 0.7, 0.0), (-0.25, 1.5, -0.125), (2.0, 1.0, 2.0),
                       (1e-30, 0.5, 1e-15)):
        got = evalsx(lambda x: sig_pow(x, r), a)[0]
        assert got == pytest.approx(want, rel=1e-14, abs=1e-300)
        assert got == 0.0 if a == 0 else got != 0.0


def test_power_pair_shares_one_logarithm(evalsx):
    """(|a|^r, |a|^(2-r)) with the second as a^2 / |a|^r: both right, both 0 at a = 0 (no 0/0)."""
    for a, r in ((0.3, 1.37), (-2.5, 1.1), (1e-20, 1.9), (0.0, 1.5)):
        p, q = evalsx(lambda x: abs_pow_pair(x, r), a)
        assert p == pytest.approx(abs(a) ** r, rel=1e-14, abs=1e-300)
        assert q == pytest.approx(abs(a) ** (2 - r), rel=1e-14, abs=1e-300)


def test_wrap_maps_into_half_open_interval(evalsx):
    """wrap(a) in (-pi, pi], equal to a modulo 2 pi, over the whole range of a difference of two valid angles."""
    for a, want in ((6.2, 6.2 - 2 * math.pi), (-6.2, 2 * math.pi - 6.2), (math.pi, math.pi), (-math.pi, math.pi),
                    (0.3, 0.3), (7 * math.pi / 2, -math.pi / 2), (14.0, 14.0 - 4 * math.pi),
                    (-14.0, 4 * math.pi - 14.0)):
        got = evalsx(wrap_angle, a)[0]
        assert -math.pi < got <= math.pi and got == pytest.approx(want, abs=1e-12)
    for a in np.linspace(-14, 14, 2001):
        got = evalsx(wrap_angle, a)[0]
        assert -math.pi < got <= math.pi and math.cos(got - a) == pytest.approx(1.0, abs=1e-12)


# --- set-point mapping ---------------------------------------------------------------
def limit(evalsx, F, T_min=1.0, T_max=22.0, tilt=1.0):
    Fl, lim = evalsx(lambda f: limit_force(f, T_min, T_max, tilt), F)
    return Fl, bool(lim[0])


def test_limit_force_passes_a_feasible_force(evalsx):
    Fl, lim = limit(evalsx, [1.0, -2.0, 8.0])
    np.testing.assert_allclose(Fl, [1.0, -2.0, 8.0], rtol=1e-15)
    assert not lim


def test_limit_force_tilt_limit_keeps_vertical_and_direction(evalsx):
    """Too much tilt: Fz kept, horizontal part scaled along its direction to Fz tan(tilt_max)."""
    Fl, lim = limit(evalsx, [3.0, 4.0, 2.0], tilt=0.5)
    h = 2.0 * math.tan(0.5)
    np.testing.assert_allclose(Fl, [0.6 * h, 0.8 * h, 2.0], rtol=1e-12)
    assert lim


def test_limit_force_vertical_priority_under_total_thrust_limit(evalsx):
    """|F| > T_max: Fz is served first; the horizontal part gets what is left, |F| = T_max."""
    Fl, lim = limit(evalsx, [20.0, 0.0, 20.0], T_max=22.0, tilt=1.309)
    np.testing.assert_allclose(Fl, [math.sqrt(22.0 ** 2 - 20.0 ** 2), 0.0, 20.0], rtol=1e-12)
    assert np.linalg.norm(Fl) == pytest.approx(22.0, rel=1e-12)
    assert lim
    Fl, lim = limit(evalsx, [1.0, 1.0, 30.0], T_max=22.0)
    np.testing.assert_allclose(Fl, [0.0, 0.0, 22.0], atol=1e-12)  # Fz clamped, nothing left
    assert lim


def test_limit_force_minimum_thrust(evalsx):
    Fl, lim = limit(evalsx, [0.0, 0.0, -3.0], T_min=1.0)
    np.testing.assert_allclose(Fl, [0.0, 0.0, 1.0], atol=1e-15)
    assert lim


@pytest.mark.parametrize("phi,theta,psi", [(0.3, -0.4, 1.1), (-1.2, 0.5, -2.8), (0.0, 0.9, 0.0),
                                           (1.24, 0.0, 0.7)])
def test_attitude_from_force_exact_inverts_thrust_direction(evalsx, geo, phi, theta, psi):
    """F = T R(phi, theta, psi) e3 maps back to (T, phi, theta) for the desired yaw (71 deg roll included)."""
    T = 9.0
    F = T * geo.rot_zyx(phi, theta, psi)[:, 2]
    got = evalsx(lambda f, pd, pm: attitude_from_force(f, pd, pm, 0.752, 9.8, 0), F, psi, psi + 0.5)
    np.testing.assert_allclose(np.concatenate(got), [T, phi, theta], rtol=1e-12, atol=1e-12)


def test_attitude_from_force_literal_small_angle_formula(evalsx):
    """Paper Eq. 19 corrected: phi = (Fx sin psi - Fy cos psi)/(m g), theta = (Fx cos psi + Fy sin psi)/(m g),
    u1 = Fz, with the measured yaw (not the desired one)."""
    m, g = 0.752, 9.8
    F = np.array([0.8, -0.5, 7.0])
    psi_d, psi_m = 0.2, 0.35
    T, phi, theta = evalsx(lambda f, pd, pm: attitude_from_force(f, pd, pm, m, g, 1), F, psi_d, psi_m)
    assert T[0] == pytest.approx(7.0, rel=1e-15)
    assert phi[0] == pytest.approx((F[0] * math.sin(psi_m) - F[1] * math.cos(psi_m)) / (m * g), rel=1e-12)
    assert theta[0] == pytest.approx((F[0] * math.cos(psi_m) + F[1] * math.sin(psi_m)) / (m * g), rel=1e-12)


# --- allocation on the quad X (mbd.models.allocation; other airframes: test_airframe.py) ---------------------
QUAD_B = effectiveness_of(load("quad_x"))


def mix(T, tau, Fmax, mode=1):
    return allocate(T, tau, QUAD_B, Fmax, mode)


@pytest.fixture(scope="module")
def mixer(evalsx, vehicle, arm):
    Fmax = vehicle["F_max"]

    def run(T, tau, mode=1):
        F, tau_out, sat = evalsx(lambda t_, ta: mix(t_, ta, Fmax, mode), T, tau)
        return F, tau_out, bool(sat[0])
    return run


def test_mixer_unsaturated_reproduces_thrust_and_torques(mixer, vehicle, arm):
    T, tau = 7.4, np.array([0.02, -0.03, 0.005])
    F, tau_out, sat = mixer(T, tau)
    np.testing.assert_allclose(F, unsaturated_mix_np(T, tau, arm, abs(vehicle["rotor_1_km"])), rtol=1e-12)
    np.testing.assert_allclose(tau_out, tau, rtol=1e-12, atol=1e-15)
    assert F.sum() == pytest.approx(T, rel=1e-12)
    assert not sat
    F0, tau0, sat0 = mixer(T, tau, mode=0)  # both modes agree when nothing saturates
    np.testing.assert_allclose(F0, F, rtol=1e-12)
    assert not sat0


def test_mixer_lowers_collective_to_keep_roll_pitch(mixer, vehicle, arm):
    """Motors 1, 4 would need 7 N > F_max = 6.45 N: the collective drops 0.55 N, the roll torque stays;
    plain clipping instead loses roll torque."""
    Fmax = vehicle["F_max"]
    tau = np.array([4 * arm * 1.0, 0.0, 0.0])  # +-1 N per motor
    F, tau_out, sat = mixer(24.0, tau)
    np.testing.assert_allclose(F, [Fmax, Fmax - 2, Fmax - 2, Fmax], rtol=1e-12)
    np.testing.assert_allclose(tau_out, tau, atol=1e-12)
    assert sat
    F0, tau0, sat0 = mixer(24.0, tau, mode=0)
    np.testing.assert_allclose(F0, [Fmax, 5.0, 5.0, Fmax], rtol=1e-12)
    assert tau0[0] == pytest.approx(arm * 2 * (Fmax - 5.0), rel=1e-12)  # 72.5 % of the request
    assert sat0


def test_mixer_reduces_yaw_first(mixer, vehicle, arm):
    """Roll 0.5 N/motor, yaw 2 N/motor at 5 N collective (PX4's sequence): roll kept whole; yaw may use 15 %
    of the range above F_max (7.4175 N: motor 1 at 7.5 gives 0.0825 N of each motor's yaw back), then the
    collective drops 0.9675 N to bring motor 1 to F_max: [6.45, 1.615, 5.45, 2.615]."""
    Fmax, c = vehicle["F_max"], abs(vehicle["rotor_1_km"])
    tau = np.array([4 * arm * 0.5, 0.0, 4 * c * 2.0])
    F, tau_out, sat = mixer(20.0, tau)
    np.testing.assert_allclose(F, [6.45, 1.615, 5.45, 2.615], rtol=1e-12)
    assert tau_out[0] == pytest.approx(tau[0], rel=1e-12)
    assert tau_out[1] == pytest.approx(0.0, abs=1e-12)
    assert tau_out[2] == pytest.approx(c * 7.67, rel=1e-12) and tau_out[2] < tau[2]
    assert F.sum() == pytest.approx(16.13, rel=1e-12)
    assert sat


def test_mixer_scales_roll_pitch_near_zero_thrust(mixer, arm):
    """Collective 0.5 N/motor with +-1 N of roll: roll/pitch scaled by 0.5 so no motor goes negative."""
    tau = np.array([4 * arm * 1.0, 0.0, 0.0])
    F, tau_out, sat = mixer(2.0, tau)
    np.testing.assert_allclose(F, [1.0, 0.0, 0.0, 1.0], atol=1e-12)
    assert tau_out[0] == pytest.approx(0.5 * tau[0], rel=1e-12)
    assert sat


@pytest.mark.parametrize("mode", [0, 1])
def test_mixer_outputs_always_within_motor_range(evalsx, vehicle, arm, mode):
    """Whatever is asked, every motor command lies in [0, F_max] and the torque output is what those give."""
    import casadi as ca
    Fmax, c = vehicle["F_max"], abs(vehicle["rotor_1_km"])
    T, tau = ca.SX.sym("T"), ca.SX.sym("tau", 3)
    F, tau_out, _ = mix(T, tau, Fmax, mode)
    f = ca.Function("m", [T, tau], [F, tau_out])
    rng = np.random.default_rng(3)
    for _ in range(300):
        Tn = rng.uniform(-5, 40)
        taun = rng.normal(0, [0.5, 0.5, 0.2]) * rng.choice([0.01, 0.1, 1.0])
        Fn, tn = (np.array(v).ravel() for v in f(Tn, taun))
        assert Fn.min() >= 0.0 and Fn.max() <= Fmax
        np.testing.assert_allclose(tn, motor_torques_np(Fn, arm, c), rtol=1e-12, atol=1e-15)


# --- FPID-TDE position loop --------------------------------------------------------------
@pytest.fixture(scope="module")
def fpid(blockkit):
    return blockkit(fpid_tde_position, "tde")


def fpid_gains(kit, **over):
    v = kit.values(**over)
    ax = lambda xy, z: np.array([v[xy], v[xy], v[z]])  # noqa: E731
    return v, ax("KP_xy", "KP_z"), ax("KI_xy", "KI_z"), ax("ks_xy", "ks_z"), ax("beta_p_xy", "beta_p_z")


FPID_INPUTS = dict(ref_pos=(1.0, -0.5, 5.2), ref_vel=(0.2, 0.0, 0.0), ref_acc=(0.3, -0.2, 0.1),
                   meas_pos=(0.9, -0.45, 5.0), meas_vel=(0.1, 0.05, -0.1), meas_acc=(3.0, -2.0, 15.0))


def fpid_u(kit, ref_psi=0.2, att=(0.03, -0.02, 0.25), **over):
    d = {**FPID_INPUTS, **over}
    kw = {}
    for key, val in d.items():
        kw.update(named(key, val))
    kw.update(ref_psi=ref_psi, meas_phi=att[0], meas_theta=att[1], meas_psi=att[2])
    return kit.u(**kw), d


def check_exact_mapping(geo, y, F, psi_d):
    """sp_thrust, sp_phi, sp_theta are the exact inversion of F = T R(phi, theta, psi_d) e3."""
    T = np.linalg.norm(F)
    assert y["sp_thrust"] == pytest.approx(T, rel=1e-12)
    np.testing.assert_allclose(y["sp_thrust"] * geo.rot_zyx(y["sp_phi"], y["sp_theta"], psi_d)[:, 2], F,
                               rtol=1e-11, atol=1e-12)


def refined_force(geo, v, KP, KI, ks, beta, d, Ie, mb, Phat):
    """The refined law's force set-point by hand: surface with the clamped integral, m_bar times the
    reaching law plus the estimate."""
    e = np.subtract(d["ref_pos"], d["meas_pos"])
    ed = np.subtract(d["ref_vel"], d["meas_vel"])
    s = ed + KP * e + np.clip(KI * Ie, -v["Ie_max"], v["Ie_max"])
    return mb * (np.array(d["ref_acc"]) + KP * ed + KI * e + ks * s + beta * geo.sig(s, v["rho_p"])) + Phat


def test_fpid_tde_step_is_the_papers_recursion(fpid, geo):
    """Literal switches (requested-force memory, no lag model, differenced velocity, raw estimate):
    s = ed + KP e + KI Ie and F[k] = F[k-1] + m_bar (a_d - a[k-1] + KP ed + KI e + ks s + beta sig(s)^rho),
    a[k-1] = (v[k] - v[k-1]) / L with L = 4 ms; then the exact thrust/attitude mapping."""
    over = dict(mem_mode=0, lag_model=0, acc_source=0, tau_tde_p=0.0, Ie_max=1000.0, sp_rate=1, m_bar_mode=0)
    v, KP, KI, ks, beta = fpid_gains(fpid, **over)
    mb, rho = v["m_bar"], v["rho_p"]
    F_prev = np.array([0.5, -0.3, 7.2])
    v_prev = np.array([0.098, 0.052, -0.104])
    Ie = np.array([0.01, -0.02, 0.03])
    x = fpid.x(k=1, **named("F_req", F_prev), T_prev=np.linalg.norm(F_prev), T_lag=3.0,
               **named("v_prev", v_prev), **named("Ie", Ie), **named("Phat", (9.0, 9.0, 9.0)),
               sp_prev_phi=0.01, sp_prev_theta=0.02, sp_prev_psi=0.19)
    u, d = fpid_u(fpid)
    xn, y = fpid.step(x, u, fpid.p(**over))

    e = np.subtract(d["ref_pos"], d["meas_pos"])
    ed = np.subtract(d["ref_vel"], d["meas_vel"])
    a = (np.array(d["meas_vel"]) - v_prev) / L_POS
    np.testing.assert_allclose(a, [0.5, -0.5, 1.0], rtol=1e-9)  # the hand-picked numbers
    s = ed + KP * e + KI * Ie
    F = F_prev + mb * (np.array(d["ref_acc"]) - a + KP * ed + KI * e + ks * s + beta * geo.sig(s, rho))

    np.testing.assert_allclose(vec(y, "s_pos"), s, rtol=1e-12)
    np.testing.assert_allclose(vec(y, "Phat_out"), F_prev - mb * a, rtol=1e-12)
    np.testing.assert_allclose(vec(xn, "F_req"), F, rtol=1e-12)
    check_exact_mapping(geo, y, F, 0.2)
    assert y["sp_psi"] == 0.2
    assert y["pos_limited"] == 0.0
    np.testing.assert_allclose(vec(xn, "Ie"), Ie + L_POS * e, rtol=1e-12)
    np.testing.assert_allclose(vec(xn, "v_prev"), d["meas_vel"], rtol=0)
    assert xn["T_prev"] == pytest.approx(np.linalg.norm(F), rel=1e-12)
    assert xn["k"] == 2
    # set-point rates (sp_rate = 1): differenced over one position period and held
    assert y["sp_phid"] == pytest.approx((y["sp_phi"] - 0.01) / L_POS, rel=1e-10)
    assert y["sp_thetad"] == pytest.approx((y["sp_theta"] - 0.02) / L_POS, rel=1e-10)
    assert y["sp_psid"] == pytest.approx(0.01 / L_POS, rel=1e-9)


def test_setpoint_rates_filtered_and_zero_modes(fpid):
    """sp_rate 2: one-pole filter of the held difference, alpha = L / (tau_sp + L); sp_rate 0: zero."""
    x = fpid.x(k=4, **named("F_req", (0.5, -0.3, 7.2)), T_prev=7.2, **named("v_prev", FPID_INPUTS["meas_vel"]),
               sp_prev_phi=0.01, sp_prev_theta=0.02, sp_prev_psi=0.19, spd_phi=0.5, spd_theta=-0.4, spd_psi=0.1)
    u, _ = fpid_u(fpid)
    _, y1 = fpid.step(x, u, fpid.p(sp_rate=1))
    _, y2 = fpid.step(x, u, fpid.p(sp_rate=2))
    _, y0 = fpid.step(x, u, fpid.p(sp_rate=0))
    alpha = L_POS / (fpid.values()["tau_sp"] + L_POS)
    for ax, prev in (("phid", 0.5), ("thetad", -0.4), ("psid", 0.1)):
        raw = y1[f"sp_{ax}"]
        assert y2[f"sp_{ax}"] == pytest.approx(prev + alpha * (raw - prev), rel=1e-12)
        assert y0[f"sp_{ax}"] == 0.0
    assert y1["sp_phi"] == y2["sp_phi"] == y0["sp_phi"]  # the attitude set-point itself is unaffected


def test_fpid_tde_first_step_uses_mbar_g_estimate(fpid, geo):
    """k = 0: F[-1] = (0, 0, m_bar g) and a[-1] = 0, whatever the memory states hold; rates zero."""
    over = dict(mem_mode=0, lag_model=0, acc_source=0, tau_tde_p=0.0, Ie_max=1000.0)
    v, KP, KI, ks, beta = fpid_gains(fpid, **over)
    mb, rho, g = v["m_bar"], v["rho_p"], v["g"]
    x = fpid.x(k=0, **named("F_req", (5.0, 5.0, 1.0)), T_prev=7.0, **named("v_prev", (3.0, 3.0, 3.0)),
               **named("Phat", (4.0, -4.0, 2.0)), sp_prev_phi=0.5)
    u, d = fpid_u(fpid)
    xn, y = fpid.step(x, u, fpid.p(**over))
    e = np.subtract(d["ref_pos"], d["meas_pos"])
    ed = np.subtract(d["ref_vel"], d["meas_vel"])
    s = ed + KP * e
    F = mb * (np.array(d["ref_acc"]) + KP * ed + KI * e + ks * s + beta * geo.sig(s, rho)) + [0, 0, mb * g]
    np.testing.assert_allclose(vec(y, "Phat_out"), [0, 0, mb * g], atol=1e-15)
    np.testing.assert_allclose(vec(xn, "F_req"), F, rtol=1e-12)
    check_exact_mapping(geo, y, F, 0.2)
    assert y["sp_phid"] == 0.0 and y["sp_thetad"] == 0.0 and y["sp_psid"] == 0.0
    assert xn["T_lag"] == pytest.approx(y["sp_thrust"], rel=1e-15)  # lag model starts at the command


def test_fpid_tde_integral_freezes_when_tilt_limited(fpid):
    """10 m of x error asks for more tilt than tilt_max: the force is limited and I_e is not integrated."""
    over = dict(mem_mode=0, lag_model=0, acc_source=0, tau_tde_p=0.0, Ie_max=1000.0)
    v = fpid.values(**over)
    Ie = np.array([0.01, -0.02, 0.03])
    F_prev = np.array([0.0, 0.0, 7.4])
    x = fpid.x(k=3, **named("F_req", F_prev), T_prev=7.4, **named("v_prev", (0, 0, 0)), **named("Ie", Ie))
    u, _ = fpid_u(fpid, ref_pos=(10.0, 0.0, 5.0), meas_pos=(0.0, 0.0, 5.0), meas_vel=(0, 0, 0),
                  ref_vel=(0, 0, 0), ref_acc=(0, 0, 0))
    xn, y = fpid.step(x, u, fpid.p(**over))
    assert y["pos_limited"] == 1.0
    np.testing.assert_allclose(vec(xn, "Ie"), Ie, rtol=0)
    F = vec(xn, "F_req")
    tilt = math.atan2(math.hypot(F[0], F[1]), F[2])
    assert tilt <= v["tilt_max"] + 1e-12
    assert np.linalg.norm(F) <= v["T_max_frac"] * 4 * v["F_max"] * (1 + 1e-12)
    assert F[2] == pytest.approx(7.4, rel=0.05)  # vertical priority: Fz barely touched


def test_fpid_tde_surface_integral_is_clamped(fpid):
    """|KI I_e| is clamped at Ie_max in the surface and I_e itself is held at Ie_max / KI (section 4a)."""
    v, KP, KI, ks, beta = fpid_gains(fpid, mem_mode=0, lag_model=0, acc_source=0, tau_tde_p=0.0)
    Ie = np.array([1.5 * v["Ie_max"] / KI[0], 0.0, 0.0])  # KI I_e beyond its clamp
    x = fpid.x(k=3, **named("F_req", (0, 0, 7.4)), T_prev=7.4, **named("v_prev", FPID_INPUTS["meas_vel"]),
               **named("Ie", Ie))
    u, d = fpid_u(fpid)
    xn, y = fpid.step(x, u, fpid.p(mem_mode=0, lag_model=0, acc_source=0, tau_tde_p=0.0))
    e = np.subtract(d["ref_pos"], d["meas_pos"])
    ed = np.subtract(d["ref_vel"], d["meas_vel"])
    assert y["s_pos_x"] == pytest.approx(ed[0] + KP[0] * e[0] + v["Ie_max"], rel=1e-12)
    assert xn["Ie_x"] == pytest.approx(v["Ie_max"] / KI[0], rel=1e-12)


def test_fpid_tde_refined_memory_along_measured_axis(fpid, geo):
    """Refined: memory T_seen R(measured) e3 with T_seen the lag model at the end of the period,
    acceleration R f_b - g e3 from the accelerometer, estimate low-passed with tau_tde_p (the TDE gain fixed:
    its schedule is tested below)."""
    refined = dict(mem_mode=1, lag_model=1, acc_source=1, m_bar_mode=0)
    v, KP, KI, ks, beta = fpid_gains(fpid, **refined)
    mb, g, tau_m, tau_p = v["m_bar"], v["g"], v["tau_motor"], v["tau_tde_p"]
    T_prev, T_lag = 7.6, 7.0
    Phat_prev = np.array([0.4, -0.2, 7.1])
    Ie = np.array([0.01, -0.02, 0.03])
    x = fpid.x(k=7, **named("F_req", (9.0, 9.0, 9.0)), T_prev=T_prev, T_lag=T_lag,
               **named("v_prev", (5.0, 5.0, 5.0)), **named("Ie", Ie), **named("Phat", Phat_prev))
    att = (0.03, -0.02, 0.25)
    u, d = fpid_u(fpid, att=att, meas_acc=(0.3, -0.2, 10.1))
    xn, y = fpid.step(x, u, fpid.p(**refined))
    R = geo.rot_zyx(*att)
    lag_end = T_prev + (T_lag - T_prev) * math.exp(-L_POS / tau_m)
    a = R @ np.array([0.3, -0.2, 10.1]) - [0, 0, g]
    alpha = L_POS / (tau_p + L_POS)
    Phat = Phat_prev + alpha * (lag_end * R[:, 2] - mb * a - Phat_prev)
    F = refined_force(geo, v, KP, KI, ks, beta, d, Ie, mb, Phat)
    np.testing.assert_allclose(vec(y, "Phat_out"), Phat, rtol=1e-12)
    np.testing.assert_allclose(vec(xn, "F_req"), F, rtol=1e-12)
    check_exact_mapping(geo, y, F, 0.2)
    assert xn["T_lag"] == pytest.approx(lag_end, rel=1e-12)


def test_fpid_tde_scheduled_gain_and_unrealised_lift(fpid, geo):
    """The refined default: m_bar scaled by the effective-mass ratio r, a gradient step toward
    T_seen / (m f_z) while the accelerometer feels at least g / 2 along the body z axis, clamped to
    [m_eff_lo, m_eff_hi]; the memory adds to the measured-axis thrust the low-passed vertical force the
    attitude loop did not realise, Dz += a (F_req_z[k-1] - T_seen R33 - Dz), both with tau_slow."""
    v, KP, KI, ks, beta = fpid_gains(fpid)
    mb0, g, m, tau_m, tau_p, tau_s = v["m_bar"], v["g"], v["m"], v["tau_motor"], v["tau_tde_p"], v["tau_slow"]
    T_prev, T_lag, r_prev, Dz_prev = 7.6, 7.0, 1.1, 0.3
    Phat_prev = np.array([0.4, -0.2, 7.1])
    Ie = np.array([0.01, -0.02, 0.03])
    F_prev = np.array([1.0, -0.5, 8.0])
    x = fpid.x(k=7, **named("F_req", F_prev), T_prev=T_prev, T_lag=T_lag, **named("v_prev", (5.0, 5.0, 5.0)),
               **named("Ie", Ie), **named("Phat", Phat_prev), m_ratio=r_prev, Dz=Dz_prev)
    att = (0.03, -0.02, 0.25)
    f_b = np.array([0.3, -0.2, 10.1])
    u, d = fpid_u(fpid, att=att, meas_acc=tuple(f_b))
    xn, y = fpid.step(x, u, fpid.p())
    R = geo.rot_zyx(*att)
    T_seen = T_prev + (T_lag - T_prev) * math.exp(-L_POS / tau_m)
    a_s = L_POS / (tau_s + L_POS)
    r = float(np.clip(r_prev + a_s / g * (T_seen / m - r_prev * f_b[2]), v["m_eff_lo"], v["m_eff_hi"]))
    assert r != r_prev and xn["m_ratio"] == pytest.approx(r, rel=1e-12)
    mb = mb0 * r
    Dz = Dz_prev + a_s * (F_prev[2] - T_seen * R[2, 2] - Dz_prev)
    assert xn["Dz"] == pytest.approx(Dz, rel=1e-12)
    a = R @ f_b - [0, 0, g]
    alpha = L_POS / (tau_p + L_POS)
    Phat = Phat_prev + alpha * (T_seen * R[:, 2] + [0, 0, Dz] - mb * a - Phat_prev)
    F = refined_force(geo, v, KP, KI, ks, beta, d, Ie, mb, Phat)
    np.testing.assert_allclose(vec(y, "Phat_out"), Phat, rtol=1e-12)
    np.testing.assert_allclose(vec(xn, "F_req"), F, rtol=1e-12)
    # free fall (a shutdown): the accelerometer feels less than g / 2 and the ratio holds
    u, _ = fpid_u(fpid, att=att, meas_acc=(0.0, 0.0, 0.4 * g))
    xn, _ = fpid.step(x, u, fpid.p())
    assert xn["m_ratio"] == r_prev
    # a thrust it cannot explain (far above anything the accelerometer feels): clamped at m_eff_hi
    x_hi = fpid.x(k=7, **named("F_req", F_prev), T_prev=80.0, T_lag=80.0, m_ratio=v["m_eff_hi"])
    xn, _ = fpid.step(x_hi, fpid_u(fpid, att=att, meas_acc=(0.0, 0.0, 0.6 * g))[0], fpid.p())
    assert xn["m_ratio"] == v["m_eff_hi"]


def test_fpid_tde_steady_hover_is_a_fixed_point(fpid, vehicle):
    """Level, no error, accelerometer reading +g, memory at hover thrust: the command stays m g level
    (gravity lives in the estimate, nowhere in the law)."""
    mg = vehicle["m"] * vehicle["g"]
    x = fpid.x(k=10, **named("F_req", (0, 0, mg)), T_prev=mg, T_lag=mg, **named("v_prev", (0, 0, 0)),
               **named("Phat", (0, 0, mg)), sp_prev_psi=0.3)
    u = fpid.u(ref_pos_z=5.0, meas_pos_z=5.0, meas_acc_z=vehicle["g"], ref_psi=0.3, meas_psi=0.3)
    xn, y = fpid.step(x, u, fpid.p())
    assert y["sp_thrust"] == pytest.approx(mg, rel=1e-12)
    assert abs(y["sp_phi"]) < 1e-12 and abs(y["sp_theta"]) < 1e-12
    np.testing.assert_allclose(vec(xn, "Phat"), [0, 0, mg], atol=1e-12)
    np.testing.assert_allclose(vec(y, "s_pos"), 0.0, atol=1e-15)


# --- FNTSM-TDE attitude loop ---------------------------------------------------------------
@pytest.fixture(scope="module")
def fntsm(blockkit):
    return blockkit(fntsm_tde_attitude, "tde")


def fntsm_gains(kit, **over):
    v = kit.values(**over)
    ax = lambda rp, y: np.array([v[rp], v[rp], v[y]])  # noqa: E731
    return (v, ax("beta_a_rp", "beta_a_y"), ax("k1_rp", "k1_y"), ax("k2_rp", "k2_y"),
            ax("J_bar_rp", "J_bar_y"))


def fntsm_u(kit, sp, sp_rates, att, gyro, thrust=7.4):
    return kit.u(sp_thrust=thrust, sp_phi=sp[0], sp_theta=sp[1], sp_psi=sp[2], sp_phid=sp_rates[0],
                 sp_thetad=sp_rates[1], sp_psid=sp_rates[2], meas_phi=att[0], meas_theta=att[1],
                 meas_psi=att[2], **named("meas_gyro", gyro))


def w_cmd_np(e, ed, beta, gam, k1, k2, rho, geo):
    s = e + beta * geo.sig(ed, gam)
    return s, geo.sig(ed, 2 - gam) / (beta * gam) + k1 * s + k2 * geo.sig(s, rho)


def check_motor_outputs(y, T, tau, vehicle, arm):
    F = np.array([y[f"cmd_F_{i}"] for i in range(1, 5)])
    np.testing.assert_allclose(vec(y, "tau"), tau, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(F, unsaturated_mix_np(T, tau, arm, abs(vehicle["rotor_1_km"])), rtol=1e-12)
    assert y["mix_sat"] == 0.0
    return F


def test_fntsm_tde_per_axis_step_by_hand(fntsm, geo, vehicle, arm):
    """att_form 0, no lag model, raw estimate: s = e + beta sig(ed)^gamma, w_cmd as on the page and
    tau = J_bar w_cmd + (tau_mem - J_bar (Thetad - Thetad_prev) / L), L = 2.5 ms, through the mixer."""
    over = dict(att_form=0, lag_model=0, tau_tde_a=0.0)
    v, beta, k1, k2, Jb = fntsm_gains(fntsm, **over)
    gam, rho = v["gamma_a"], v["rho_a"]
    sp, sp_rates = np.array([0.05, -0.03, 0.1]), np.array([0.1, 0.0, 0.0])
    att, w = np.array([0.0, 0.0, 0.12]), np.array([0.05, -0.02, 0.01])  # level: Thetad = w
    thdd = np.array([1.0, -0.5, 0.2])
    Fc = np.array([1.9, 1.8, 1.85, 1.82])
    Fl = np.array([1.0, 1.1, 1.2, 1.3])
    x = fntsm.x(k=3, **{f"Fc_prev_{i + 1}": Fc[i] for i in range(4)}, **{f"F_lag_{i + 1}": Fl[i] for i in range(4)},
                **named("w_prev", (7.0, 7.0, 7.0)), **named("thd_prev", w - L_ATT * thdd, ("phi", "theta", "psi")),
                **named("That", (1.0, 1.0, 1.0)))
    xn, y = fntsm.step(x, fntsm_u(fntsm, sp, sp_rates, att, w), fntsm.p(**over))
    e, ed = sp - att, sp_rates - w
    s, wc = w_cmd_np(e, ed, beta, gam, k1, k2, rho, geo)
    tau_mem = motor_torques_np(Fc, arm, abs(vehicle["rotor_1_km"]))
    tau = Jb * wc + tau_mem - Jb * thdd
    np.testing.assert_allclose([y["s_phi"], y["s_theta"], y["s_psi"]], s, rtol=1e-12)
    F = check_motor_outputs(y, 7.4, tau, vehicle, arm)
    # memory for the next step
    np.testing.assert_allclose([xn[f"Fc_prev_{i}"] for i in range(1, 5)], F, rtol=1e-15)
    decay = math.exp(-L_ATT / vehicle["tau_motor"])
    np.testing.assert_allclose([xn[f"F_lag_{i}"] for i in range(1, 5)], Fc + (Fl - Fc) * decay, rtol=1e-12)
    np.testing.assert_allclose(vec(xn, "That"), tau_mem - Jb * thdd, rtol=1e-10)
    np.testing.assert_allclose(vec(xn, "thd_prev", ("phi", "theta", "psi")), w, rtol=1e-15)
    assert xn["k"] == 4


def test_fntsm_tde_uses_euler_rates_from_W_inverse(fntsm, geo, vehicle, arm):
    """Tilted (phi 0.3, theta -0.2): Thetad = W^-1 w, so ed = Thetad_d - W^-1 w; first step: tau = J_bar w_cmd."""
    over = dict(att_form=0, lag_model=0, tau_tde_a=0.0)
    v, beta, k1, k2, Jb = fntsm_gains(fntsm, **over)
    att, w = np.array([0.3, -0.2, 0.4]), np.array([0.4, -0.3, 0.2])
    sp, sp_rates = np.array([0.35, -0.25, 0.45]), np.array([0.2, 0.1, -0.1])
    xn, y = fntsm.step(fntsm.x(k=0), fntsm_u(fntsm, sp, sp_rates, att, w), fntsm.p(**over))
    thd = np.linalg.solve(geo.W(att[0], att[1]), w)
    s, wc = w_cmd_np(sp - att, sp_rates - thd, beta, v["gamma_a"], k1, k2, v["rho_a"], geo)
    np.testing.assert_allclose([y["s_phi"], y["s_theta"], y["s_psi"]], s, rtol=1e-12)
    check_motor_outputs(y, 7.4, Jb * wc, vehicle, arm)
    np.testing.assert_allclose(vec(xn, "thd_prev", ("phi", "theta", "psi")), thd, rtol=1e-12)


@pytest.mark.parametrize("sp_psi,meas_psi", [(3.1, -3.1), (-3.1, 3.1)])
def test_fntsm_tde_yaw_error_wraps(fntsm, sp_psi, meas_psi):
    """Set-point 3.1 rad, measured -3.1 rad: the yaw error is 3.1 - (-3.1) - 2 pi = -0.083 rad
    (the short way round), not +6.2 rad; and the mirror case gives +0.083 rad."""
    xn, y = fntsm.step(fntsm.x(k=5), fntsm_u(fntsm, (0, 0, sp_psi), (0, 0, 0), (0, 0, meas_psi), (0, 0, 0)),
                       fntsm.p(att_form=2))
    want = sp_psi - meas_psi - math.copysign(2 * math.pi, sp_psi - meas_psi)
    assert abs(want) == pytest.approx(2 * math.pi - 6.2, rel=1e-12)
    assert y["s_psi"] == pytest.approx(want, rel=1e-10)  # ed_psi = 0, so s_psi = e_psi
    assert abs(y["tau_z"]) < 0.05  # a small correction, not a full-authority spin


@pytest.mark.parametrize("That_max", [None, 0.0005])
def test_fntsm_tde_body_rate_form_with_lag_model(fntsm, geo, vehicle, arm, That_max):
    """Refined defaults (att_form 2): tau = J_bar (W w_cmd + Wdot Thetad) + clamp(lowpass(tau_mem - J_bar
    (w - w_prev)/L), That_max) with tau_mem from the mean motor-lag thrust over the last period; with the
    tuned That_max and with one that binds."""
    refined = dict(att_form=2, lag_model=1, mixer=1, **({} if That_max is None else {"That_max": That_max}))
    v, beta, k1, k2, Jb = fntsm_gains(fntsm, **refined)
    tau_m, tau_a = vehicle["tau_motor"], v["tau_tde_a"]
    att, w = np.array([0.25, 0.15, -0.3]), np.array([0.3, 0.2, -0.1])
    w_prev = w - L_ATT * np.array([2.0, -1.0, 0.5])
    sp, sp_rates = np.array([0.3, 0.1, -0.25]), np.array([0.1, 0.0, 0.05])
    Fc = np.array([1.9, 1.8, 1.85, 1.82])
    Fl = np.array([1.7, 1.95, 1.8, 1.9])
    That_prev = np.array([0.002, -0.001, 0.0005])
    x = fntsm.x(k=9, **{f"Fc_prev_{i + 1}": Fc[i] for i in range(4)}, **{f"F_lag_{i + 1}": Fl[i] for i in range(4)},
                **named("w_prev", w_prev), **named("That", That_prev))
    xn, y = fntsm.step(x, fntsm_u(fntsm, sp, sp_rates, att, w), fntsm.p(**refined))
    thd = np.linalg.solve(geo.W(att[0], att[1]), w)
    s, wc = w_cmd_np(sp - att, sp_rates - thd, beta, v["gamma_a"], k1, k2, v["rho_a"], geo)
    h = 1e-6  # Wdot along Thetad by central differences
    Wdot = ((geo.W(att[0] + h * thd[0], att[1] + h * thd[1]) - geo.W(att[0] - h * thd[0], att[1] - h * thd[1]))
            / (2 * h))
    cmd_body = geo.W(att[0], att[1]) @ wc + Wdot @ thd
    F_mean = Fc + (Fl - Fc) * (tau_m / L_ATT) * (1 - math.exp(-L_ATT / tau_m))
    raw = motor_torques_np(F_mean, arm, abs(vehicle["rotor_1_km"])) - Jb * (w - w_prev) / L_ATT
    That = That_prev + L_ATT / (tau_a + L_ATT) * (raw - That_prev)
    if That_max is not None:
        assert np.any(np.abs(That) > That_max), "the tight clamp must bind on some axis"
    That = np.clip(That, -v["That_max"], v["That_max"])  # bounds its growth while the motors cannot respond
    tau = Jb * cmd_body + That
    np.testing.assert_allclose([y["s_phi"], y["s_theta"], y["s_psi"]], s, rtol=1e-12)
    np.testing.assert_allclose(vec(xn, "That"), That, rtol=1e-9, atol=1e-14)
    check_motor_outputs(y, 7.4, tau, vehicle, arm)


# --- PID baseline ----------------------------------------------------------------------------
def test_pid_position_step_by_hand(blockkit, geo):
    """Position P -> velocity PID (D on the filtered differenced velocity) -> F = m (a_sp + g e3) -> exact map."""
    kit = blockkit(pid_position, "pid")
    v = kit.values(acc_source=0)
    ax = lambda xy, z: np.array([v[xy], v[xy], v[z]])  # noqa: E731
    m, g, L = v["m"], v["g"], L_POS
    ref, pos, vel = np.array([1.0, 0.0, 5.0]), np.array([0.8, 0.1, 4.9]), np.array([0.1, 0.0, -0.05])
    v_prev, a_f_prev = np.array([0.096, 0.002, -0.05]), np.array([0.5, 0.0, 0.2])
    vint = np.array([0.3, -0.2, 0.4]) / ax("Ki_vel_xy", "Ki_vel_z")  # Ki vint in m/s^2, inside the clamp
    assert np.all(np.abs(ax("Ki_vel_xy", "Ki_vel_z") * (vint + 0.01)) < v["int_max"])
    x = kit.x(k=1, **named("v_prev", v_prev), **named("a_f", a_f_prev), **named("vint", vint))
    u = kit.u(**named("ref_pos", ref), **named("meas_pos", pos), **named("meas_vel", vel), ref_psi=0.1,
              meas_psi=0.05, **named("meas_acc", (9.0, 9.0, 9.0)))
    xn, y = kit.step(x, u, kit.p(acc_source=0))
    v_sp = ax("Kp_pos_xy", "Kp_pos_z") * (ref - pos)
    ev = v_sp - vel
    a_f = a_f_prev + L / (v["tau_d"] + L) * ((vel - v_prev) / L - a_f_prev)
    a_sp = ax("Kp_vel_xy", "Kp_vel_z") * ev + ax("Ki_vel_xy", "Ki_vel_z") * vint - ax("Kd_vel_xy", "Kd_vel_z") * a_f
    F = m * (a_sp + [0, 0, g])
    np.testing.assert_allclose(vec(y, "vel_sp"), v_sp, rtol=1e-12)
    np.testing.assert_allclose(vec(xn, "a_f"), a_f, rtol=1e-12)
    np.testing.assert_allclose(vec(xn, "vint"), vint + L * ev, rtol=1e-12)
    check_exact_mapping(geo, y, F, 0.1)
    assert y["pos_limited"] == 0.0
    # velocity set-point limited around the reference velocity
    u2 = kit.u(ref_pos_z=20.0, meas_pos_z=0.0, ref_vel_z=0.5)
    _, y2 = kit.step(kit.x(k=1), u2, kit.p())
    assert y2["vel_sp_z"] == pytest.approx(0.5 + v["vel_max_z"], rel=1e-12)


@pytest.mark.parametrize("meas,sp", [((0.0, 0.0, 0.0), (0.1, 0.0, 0.0)),
                                     ((0.0, 0.0, 0.0), (0.1, -0.05, 0.08)),
                                     ((0.1, 0.05, -0.3), (0.2, -0.1, -0.25))])
def test_pid_attitude_step_by_hand(blockkit, geo, vehicle, arm, meas, sp):
    """Quaternion attitude P: rate_sp = 2 K sgn(qe_w) qe_vec + W sp_rates, qe = q^-1 q_sp' with q_sp' PX4's
    reduced attitude (roll/pitch first, yaw_w of the yaw); then the rate
    PID with D on the filtered differenced gyro, torque = J acc_cmd, through the mixer."""
    kit = blockkit(pid_attitude, "pid")
    v = kit.values()
    ax = lambda rp, y: np.array([v[rp], v[rp], v[y]])  # noqa: E731
    L = L_ATT
    w, w_prev = np.array([0.2, -0.1, 0.05]), np.array([0.19, -0.1, 0.06])
    wd_prev = np.array([1.0, 0.0, 0.0])
    rint = np.array([0.5, 0.0, -0.3]) / ax("Ki_rate_rp", "Ki_rate_y")  # Ki rint in rad/s^2, inside the clamp
    assert np.all(np.abs(ax("Ki_rate_rp", "Ki_rate_y") * (rint + 0.01)) < v["rate_int_max"])
    sp_rates = np.array([0.05, 0.0, -0.02])
    x = kit.x(k=2, **named("w_prev", w_prev), **named("wd_f", wd_prev), **named("rint", rint))
    u = kit.u(sp_thrust=7.4, sp_phi=sp[0], sp_theta=sp[1], sp_psi=sp[2], sp_phid=sp_rates[0],
              sp_thetad=sp_rates[1], sp_psid=sp_rates[2], meas_phi=meas[0], meas_theta=meas[1],
              meas_psi=meas[2], **named("meas_gyro", w))
    xn, y = kit.step(x, u, kit.p())
    q, q_sp = geo.quat_zyx(*meas), geo.quat_zyx(*sp)
    qe = geo.qmul(q * [1, -1, -1, -1], geo.reduced(q, q_sp, v["yaw_w"]))
    rate_sp = 2 * ax("K_att_rp", "K_att_y") * np.sign(qe[0]) * qe[1:] + geo.W(meas[0], meas[1]) @ sp_rates
    assert np.all(np.abs(rate_sp) < ax("rate_max_rp", "rate_max_y"))  # not clamped in this case
    er = rate_sp - w
    wd_f = wd_prev + L / (v["tau_rate_d"] + L) * ((w - w_prev) / L - wd_prev)
    acc = (ax("Kp_rate_rp", "Kp_rate_y") * er + ax("Ki_rate_rp", "Ki_rate_y") * rint
           - ax("Kd_rate_rp", "Kd_rate_y") * wd_f)
    tau = np.array([vehicle["Jxx"], vehicle["Jyy"], vehicle["Jzz"]]) * acc
    np.testing.assert_allclose(vec(y, "rate_sp"), rate_sp, rtol=1e-12)
    np.testing.assert_allclose(vec(xn, "wd_f"), wd_f, rtol=1e-12)
    check_motor_outputs(y, 7.4, tau, vehicle, arm)  # unsaturated, so the integrator runs:
    np.testing.assert_allclose(vec(xn, "rint"), rint + L * er, rtol=1e-12, atol=1e-15)
    if sp == (0.1, 0.0, 0.0):  # pure roll error from level: rate_sp_x = 2 K sin(0.05) ~ K * 0.1
        assert y["rate_sp_x"] == pytest.approx(2 * v["K_att_rp"] * math.sin(0.05) + sp_rates[0], rel=1e-12)
        assert y["rate_sp_y"] == pytest.approx(0.0, abs=1e-15) and y["rate_sp_z"] == pytest.approx(-0.02)
