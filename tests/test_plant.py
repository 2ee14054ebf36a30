"""Plant physics (design page section 2): the truth plant and, where the fact
holds for it too, the paper's Euler design model, checked against closed-form
mechanics by evaluating ``ode``/``out`` directly or stepping RK4 at 0.5 ms.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

DT = 0.0005  # plant tick of the simulator


def hover_each(vehicle, dm=0.0):
    return (vehicle["m"] + dm) * vehicle["g"] / 4


def thrusts(**kw):
    return {f"F_{i + 1}": float(f) for i, f in enumerate(kw["F"])}


def commands(F):
    return {f"cmd_F_{i + 1}": float(f) for i, f in enumerate(F)}


# --- translational ------------------------------------------------------------
def test_free_fall_without_drag_is_parabolic(plant, vehicle):
    """Motors off, no drag, from rest at 100 m: z drop is g t^2 / 2, v_z = -g t (RK4 exact)."""
    g = vehicle["g"]
    x0 = plant.x(p_z=100.0)
    u = plant.u(motor_on_1=0, motor_on_2=0, motor_on_3=0, motor_on_4=0)
    p = plant.p(c1=0.0, c2=0.0, c3=0.0)
    n = 2000  # 1 s
    X = plant.integrate(x0, u, p, DT, n)
    t = np.arange(n + 1) * DT
    drop = 100.0 - X[:, plant.sidx("p_z")]
    np.testing.assert_allclose(drop, 0.5 * g * t ** 2, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(X[:, plant.sidx("v_z")], -g * t, rtol=1e-9, atol=1e-10)
    for name in ("p_x", "p_y", "v_x", "v_y"):
        assert np.abs(X[:, plant.sidx(name)]).max() < 1e-12
    assert abs(drop[-1] - g / 2) < 1e-9 * g


def test_free_fall_with_vertical_drag_follows_exponential_law(plant, vehicle):
    """m v' = -m g - c3 v from rest: v = -(m g / c3)(1 - exp(-c3 t / m)) and its integral."""
    g, m, c = vehicle["g"], vehicle["m"], vehicle["c3"]
    x0 = plant.x(p_z=100.0)
    u = plant.u(motor_on_1=0, motor_on_2=0, motor_on_3=0, motor_on_4=0)
    X = plant.integrate(x0, u, plant.p(), DT, 6000)  # 3 s
    t = np.arange(X.shape[0]) * DT
    vt = m * g / c
    v = -vt * (1 - np.exp(-c * t / m))
    z = 100.0 - vt * t + vt * m / c * (1 - np.exp(-c * t / m))
    np.testing.assert_allclose(X[:, plant.sidx("v_z")], v, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(X[:, plant.sidx("p_z")], z, rtol=1e-10, atol=1e-9)


def test_hover_thrust_balances_weight(plant, vehicle):
    """Each motor at m g / 4, ground effect off: zero acceleration; accelerometer reads +g up."""
    h = hover_each(vehicle)
    x = plant.x(p_z=10.0, **thrusts(F=[h] * 4))
    u = plant.u(**commands([h] * 4))
    p = plant.p(ground_effect=0.0)
    xd = plant.ode(x, u, p)
    for name in ("v_x", "v_y", "v_z", "F_1", "F_2", "F_3", "F_4"):
        assert abs(xd[name]) < 1e-12, name
    rates = ("w_x", "w_y", "w_z") if plant.is_truth else ("phid", "thetad", "psid")
    for name in rates:
        assert abs(xd[name]) < 1e-12, name
    y = plant.out(x, u, p)
    assert y["meas_acc_z"] == pytest.approx(vehicle["g"], rel=1e-12)
    assert abs(y["meas_acc_x"]) < 1e-12 and abs(y["meas_acc_y"]) < 1e-12


def test_accelerometer_reads_thrust_not_gravity(plant, vehicle):
    """Specific force in body axes is thrust/m along body z at any tilt, and zero in free fall."""
    h = hover_each(vehicle)
    x = plant.x(phi=0.3, theta=-0.2, psi=1.0, p_z=10.0, **thrusts(F=[h] * 4))
    p = plant.p(ground_effect=0.0)
    y = plant.out(x, plant.u(**commands([h] * 4)), p)
    np.testing.assert_allclose([y["meas_acc_x"], y["meas_acc_y"], y["meas_acc_z"]],
                               [0.0, 0.0, vehicle["g"]], atol=1e-12)
    y0 = plant.out(plant.x(p_z=10.0), plant.u(), p)
    np.testing.assert_allclose([y0["meas_acc_x"], y0["meas_acc_y"], y0["meas_acc_z"]], 0.0, atol=1e-12)


def test_tilted_thrust_direction_follows_zyx_rotation(plant, vehicle, geo):
    """Thrust acts along body z = R(phi, theta, psi) e3; theta > 0 pushes +x, phi > 0 pushes -y."""
    m, g = vehicle["m"], vehicle["g"]
    T = 9.0
    phi, theta, psi = 0.2, 0.3, -0.4
    x = plant.x(phi=phi, theta=theta, psi=psi, p_z=10.0, **thrusts(F=[T / 4] * 4))
    xd = plant.ode(x, plant.u(), plant.p(ground_effect=0.0))
    expected = T / m * geo.rot_zyx(phi, theta, psi)[:, 2] - np.array([0, 0, g])
    np.testing.assert_allclose([xd["v_x"], xd["v_y"], xd["v_z"]], expected, rtol=1e-12, atol=1e-12)
    xd_pitch = plant.ode(plant.x(theta=0.1, p_z=10.0, **thrusts(F=[2.0] * 4)), plant.u(), plant.p())
    xd_roll = plant.ode(plant.x(phi=0.1, p_z=10.0, **thrusts(F=[2.0] * 4)), plant.u(), plant.p())
    assert xd_pitch["v_x"] > 0 and abs(xd_pitch["v_y"]) < 1e-12
    assert xd_roll["v_y"] < 0 and abs(xd_roll["v_x"]) < 1e-12


def test_horizontal_drag_gives_terminal_speed_D_over_c(plant, vehicle):
    """Level, hover thrust, constant gust D: m v' = D - c v, so v -> D / c with time constant m / c."""
    m, c1, c2 = vehicle["m"], vehicle["c1"], vehicle["c2"]
    h = hover_each(vehicle)
    Dx, Dy = 1.0, -0.6
    x0 = plant.x(p_z=50.0, **thrusts(F=[h] * 4))
    u = plant.u(gust_x=Dx, gust_y=Dy, **commands([h] * 4))
    p = plant.p(ground_effect=0.0)
    n = 50000  # 25 s, about 13 time constants m / c
    X = plant.integrate(x0, u, p, DT, n)
    t = np.arange(n + 1) * DT
    vx, vy = X[:, plant.sidx("v_x")], X[:, plant.sidx("v_y")]
    np.testing.assert_allclose(vx, Dx / c1 * (1 - np.exp(-c1 * t / m)), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(vy, Dy / c2 * (1 - np.exp(-c2 * t / m)), rtol=1e-7, atol=1e-9)
    assert vx[-1] == pytest.approx(Dx / c1, rel=1e-5)
    assert vy[-1] == pytest.approx(Dy / c2, rel=1e-5)
    assert abs(X[-1, plant.sidx("v_z")]) < 1e-9  # hover thrust still cancels gravity exactly


def test_payload_changes_acceleration(plant, vehicle):
    """Thrust m g with payload dm: a_z = (m g - (m + dm) g) / (m + dm); accelerometer T / (m + dm)."""
    m, g = vehicle["m"], vehicle["g"]
    h = hover_each(vehicle)
    x = plant.x(p_z=10.0, **thrusts(F=[h] * 4))
    p = plant.p(ground_effect=0.0)
    for dm in (0.2, -0.1):
        u = plant.u(payload_dm=dm, **commands([h] * 4))
        xd, y = plant.ode(x, u, p), plant.out(x, u, p)
        assert xd["v_z"] == pytest.approx((m * g - (m + dm) * g) / (m + dm), rel=1e-12)
        assert y["meas_acc_z"] == pytest.approx(m * g / (m + dm), rel=1e-12)
    a_heavy = plant.ode(x, plant.u(payload_dm=0.2), p)["v_z"]
    assert a_heavy == pytest.approx(-0.2 * g / (m + 0.2), rel=1e-12)  # about -2.06 m/s^2


# --- actuators -----------------------------------------------------------------
def test_motor_lag_is_first_order_with_saturation_and_shutdown(plant, vehicle):
    """F' = (clip(cmd, 0, F_max) * on - F) / tau: 63.2 % after tau, F_max cap, exp decay when off."""
    tau, Fmax = vehicle["tau_motor"], vehicle["F_max"]
    x0 = plant.x(p_z=50.0, F_3=2.0)
    u = plant.u(cmd_F_1=3.0, cmd_F_2=10.0, cmd_F_3=3.0, cmd_F_4=-1.0, motor_on_3=0.0)
    n_tau = round(tau / DT)
    X = plant.integrate(x0, u, plant.p(), DT, 10 * n_tau)
    F = X[:, [plant.sidx(f"F_{i}") for i in range(1, 5)]]
    assert F[n_tau, 0] == pytest.approx(3.0 * (1 - math.exp(-1)), rel=1e-8)
    assert F[5 * n_tau, 0] == pytest.approx(3.0 * (1 - math.exp(-5)), rel=1e-8)
    assert F[10 * n_tau, 1] == pytest.approx(Fmax * (1 - math.exp(-10)), rel=1e-8)  # 10 N command capped
    assert F[n_tau, 2] == pytest.approx(2.0 * math.exp(-1), rel=1e-8)  # motor off: decays, ignores command
    assert np.abs(F[:, 3]).max() < 1e-15  # negative command: motors do not push down
    assert F.max() <= Fmax


def test_thrust_scale_weakens_one_motor_including_its_limit(plant, vehicle):
    """A motor with thrust scale k delivers k times its (saturated) command: a weak motor or propeller."""
    Fmax = vehicle["F_max"]
    u = plant.u(cmd_F_1=3.0, cmd_F_2=3.0, cmd_F_3=10.0, cmd_F_4=3.0)
    X = plant.integrate(plant.x(p_z=50.0), u, plant.p(thrust_scale_2=0.5, thrust_scale_3=0.8), DT,
                        round(20 * vehicle["tau_motor"] / DT))
    F = X[-1, [plant.sidx(f"F_{i}") for i in range(1, 5)]]
    np.testing.assert_allclose(F, [3.0, 1.5, 0.8 * Fmax, 3.0], rtol=1e-7)


def test_ground_effect_thrust_ratio(plant, vehicle):
    """Cheeseman-Bennett: thrust gain 1 / (1 - (R / 4z)^2), height clamped at ge_z_min; off -> 1."""
    g, R = vehicle["g"], vehicle["R_rotor"]
    h = hover_each(vehicle)

    def accel(z, ge):
        x = plant.x(p_z=z, **thrusts(F=[h] * 4))
        return plant.ode(x, plant.u(**commands([h] * 4)), plant.p(ground_effect=ge))["v_z"]

    for z in (0.1, 0.3):
        k = 1 / (1 - (R / (4 * z)) ** 2)
        assert accel(z, 0.0) == pytest.approx(0.0, abs=1e-12)
        assert (accel(z, 1.0) + g) / (accel(z, 0.0) + g) == pytest.approx(k, rel=1e-12)
    z_min = vehicle["ge_z_min"]
    k_min = 1 / (1 - (R / (4 * z_min)) ** 2)
    assert (accel(0.01, 1.0) + g) / g == pytest.approx(k_min, rel=1e-12)  # clamped, not singular
    assert (accel(0.1, 1.0) + g) / g == pytest.approx(1.02586, rel=1e-5)  # ~2.6 % more thrust at 10 cm


def test_ground_contact_holds_the_vehicle_with_static_deflection(plant, vehicle):
    """Motors off on the ground: the penalty spring settles at z = -m g / k_ground, at rest."""
    m, g, k = vehicle["m"], vehicle["g"], vehicle["k_ground"]
    X = plant.integrate(plant.x(p_z=0.0), plant.u(motor_on_1=0, motor_on_2=0, motor_on_3=0, motor_on_4=0),
                        plant.p(), DT, 2000)
    assert X[-1, plant.sidx("p_z")] == pytest.approx(-m * g / k, rel=1e-3)
    assert abs(X[-1, plant.sidx("v_z")]) < 1e-6


# --- rotational ----------------------------------------------------------------
@pytest.mark.parametrize("axis", ["roll", "pitch", "yaw"])
def test_motor_thrust_differences_give_tau_over_J(plant, vehicle, arm, axis):
    """Zero rates: roll a(F1-F2-F3+F4), pitch a(F1+F2-F3-F4), yaw c_tau(F1-F2+F3-F4) (c_tau: |rotor_1_km|); wdot = tau / J."""
    h, d = 1.5, 0.2
    pattern = {"roll": (1, -1, -1, 1), "pitch": (1, 1, -1, -1), "yaw": (1, -1, 1, -1)}[axis]
    F = [h + d * s for s in pattern]
    tau = {"roll": arm * 4 * d, "pitch": arm * 4 * d, "yaw": abs(vehicle["rotor_1_km"]) * 4 * d}[axis]
    J = {"roll": vehicle["Jxx"], "pitch": vehicle["Jyy"], "yaw": vehicle["Jzz"]}[axis]
    xd = plant.ode(plant.x(p_z=10.0, **thrusts(F=F)), plant.u(**commands(F)), plant.p())
    names = ("w_x", "w_y", "w_z") if plant.is_truth else ("phid", "thetad", "psid")
    got = dict(zip(("roll", "pitch", "yaw"), (xd[n] for n in names)))
    assert got[axis] == pytest.approx(tau / J, rel=1e-12)
    for other in set(got) - {axis}:
        assert abs(got[other]) < 1e-12
    assert arm == pytest.approx(vehicle["l"] / math.sqrt(2), rel=1e-15)   # the paper's quad


def test_motor_torques_match_x_frame_geometry(truth, vehicle, arm):
    """Torque = sum r_i x (0, 0, F_i) for motors 1 rear-left, 2 rear-right, 3 front-right, 4 front-left
    (x forward, y left); rotors 1 and 3 spin clockwise seen from above, so their reaction is +z."""
    r = np.array([[-arm, arm, 0], [-arm, -arm, 0], [arm, -arm, 0], [arm, arm, 0]])
    spin = np.array([1, -1, 1, -1])
    J = np.array([vehicle["Jxx"], vehicle["Jyy"], vehicle["Jzz"]])
    rng = np.random.default_rng(5)
    for _ in range(5):
        F = rng.uniform(0.5, 4.0, 4)
        tau = sum(np.cross(r[i], [0, 0, F[i]]) for i in range(4)) + [0, 0, abs(vehicle["rotor_1_km"]) * spin @ F]
        xd = truth.ode(truth.x(p_z=10.0, **thrusts(F=F)), truth.u(**commands(F)), truth.p())
        np.testing.assert_allclose([xd["w_x"], xd["w_y"], xd["w_z"]], tau / J, rtol=1e-12, atol=1e-12)


def test_rigid_body_gyroscopic_and_rotational_drag_terms(truth, vehicle):
    """J w' = -w x J w - l c w with equal thrusts (Euler's equations with linear rotational drag)."""
    J = np.array([vehicle["Jxx"], vehicle["Jyy"], vehicle["Jzz"]])
    c = np.array([vehicle["c4"], vehicle["c5"], vehicle["c6"]])
    w = np.array([1.0, -2.0, 3.0])
    h = 1.8
    x = truth.x(p_z=10.0, w_x=w[0], w_y=w[1], w_z=w[2], **thrusts(F=[h] * 4))
    xd = truth.ode(x, truth.u(**commands([h] * 4)), truth.p())
    expected = (-np.cross(w, J * w) - vehicle["l"] * c * w) / J
    np.testing.assert_allclose([xd["w_x"], xd["w_y"], xd["w_z"]], expected, rtol=1e-12, atol=1e-12)
    # roll/pitch inertia equal: the spin about z is unchanged except by drag
    assert xd["w_z"] == pytest.approx(-vehicle["l"] * c[2] * w[2] / J[2], rel=1e-12)


def test_quaternion_stays_unit_and_angular_momentum_is_conserved(truth, vehicle, geo):
    """Torque-free tumbling body (no rotational drag), 2 s of RK4 + projection: |q| = 1 at every step
    and the earth-frame angular momentum R(q) J w stays constant (sign of the gyroscopic term)."""
    J = np.array([vehicle["Jxx"], vehicle["Jyy"], vehicle["Jzz"]])
    p = truth.p(c4=0.0, c5=0.0, c6=0.0)
    x0 = truth.x(phi=0.2, theta=-0.1, psi=0.5, p_z=100.0, w_x=3.0, w_y=-2.0, w_z=5.0)
    X = truth.integrate(x0, truth.u(motor_on_1=0, motor_on_2=0, motor_on_3=0, motor_on_4=0), p, DT, 4000)
    q = X[:, 6:10]
    assert np.abs(np.linalg.norm(q, axis=1) - 1).max() < 1e-13
    H = np.array([geo.quat_rot(qk) @ (J * wk) for qk, wk in zip(q, X[:, 10:13])])
    assert np.abs(H - H[0]).max() < 1e-8 * np.linalg.norm(H[0])
    # the body rates really do precess (the test is not vacuous)
    assert abs(X[-1, 10] - 3.0) > 0.5
    # projection renormalises an off-unit quaternion
    xs = x0.copy()
    xs[6:10] *= 2.0
    xp = np.array(truth.block.project(xs)).ravel()
    assert np.linalg.norm(xp[6:10]) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(xp[6:10], x0[6:10], atol=1e-15)


def test_spin_about_z_matches_closed_form_quaternion(truth):
    """Constant yaw rate r (principal axis, no drag): q(t) = (cos(r t / 2), 0, 0, sin(r t / 2))."""
    r = 5.0
    X = truth.integrate(truth.x(p_z=100.0, w_z=r), truth.u(), truth.p(c4=0.0, c5=0.0, c6=0.0), DT, 4000)
    t = np.arange(X.shape[0]) * DT
    np.testing.assert_allclose(X[:, 6], np.cos(r * t / 2), atol=1e-10)
    np.testing.assert_allclose(X[:, 9], np.sin(r * t / 2), atol=1e-10)
    assert np.abs(X[:, 7:9]).max() < 1e-14
    y = truth.out(X[-1], truth.u(), truth.p())
    assert y["meas_psi"] == pytest.approx(math.atan2(math.sin(r * 2.0), math.cos(r * 2.0)), abs=1e-9)


# --- the two plants agree -----------------------------------------------------
def test_euler_and_truth_plants_agree_for_the_same_state(truth, euler, geo):
    """Same attitude, velocity, thrusts, gust and height: identical translational derivatives and
    sensor outputs (gyro: truth w = Euler W Thetad); angular accelerations agree at level attitude."""
    att = dict(phi=0.1, theta=-0.05, psi=0.3)
    w = np.array([0.2, -0.1, 0.3])
    thd = np.linalg.solve(geo.W(att["phi"], att["theta"]), w)
    F = [1.7, 1.9, 1.8, 2.0]
    common = dict(p_x=1.0, p_y=-2.0, p_z=0.3, v_x=1.0, v_y=-0.5, v_z=0.3, **thrusts(F=F))
    xt = truth.x(**att, w_x=w[0], w_y=w[1], w_z=w[2], **common)
    xe = euler.x(**att, phid=thd[0], thetad=thd[1], psid=thd[2], **common)
    u = truth.u(gust_x=0.3, gust_y=-0.2, gust_z=0.1, payload_dm=0.05, **commands([2.0] * 4))
    p = truth.p()
    dt_, de = truth.ode(xt, u, p), euler.ode(xe, u, p)
    for name in ("p_x", "p_y", "p_z", "v_x", "v_y", "v_z", "F_1", "F_2", "F_3", "F_4"):
        assert dt_[name] == pytest.approx(de[name], rel=1e-12, abs=1e-12), name
    yt, ye = truth.out(xt, u, p), euler.out(xe, u, p)
    for name in truth.output_names:
        assert yt[name] == pytest.approx(ye[name], rel=1e-12, abs=1e-12), name
    # level, zero rates: Euler accelerations equal body angular accelerations
    xt0, xe0 = truth.x(p_z=5.0, **thrusts(F=F)), euler.x(p_z=5.0, **thrusts(F=F))
    dt0, de0 = truth.ode(xt0, u, p), euler.ode(xe0, u, p)
    for wn, en in (("w_x", "phid"), ("w_y", "thetad"), ("w_z", "psid")):
        assert dt0[wn] == pytest.approx(de0[en], rel=1e-12), wn


# --- closed loop -----------------------------------------------------------------
def test_motor_shutdown_window_gives_free_fall(sim_tde, flight, vehicle):
    """Hover at 15 m, all motors off from t = 2 s for 1 s: from 5 tau_motor into the window the true
    vertical acceleration is -g - c3 v_z / m (only drag acts), although the controller keeps commanding."""
    g, m, c3, tau = vehicle["g"], vehicle["m"], vehicle["c3"], vehicle["tau_motor"]
    sc = flight.scenario(z=15.0, duration_s=4.0,
                         motor_fault=[{"start_s": 2.0, "duration_s": 1.0, "motors": [1, 2, 3, 4]}])
    res, _, _ = flight.fly(sim_tde, sc)
    t, vz = res.t, res["v_z"]
    dt_log = t[1] - t[0]
    a = (vz[2:] - vz[:-2]) / (2 * dt_log)
    tc = t[1:-1]
    win = (tc >= 2.0 + 5 * tau) & (tc <= 2.95)
    expected = -g - c3 * vz[1:-1] / m
    assert np.abs(a[win] - expected[win]).max() < 0.01 * g
    # the drag correction matters (|v_z| reaches ~7 m/s): plain -g alone would be off by up to ~35 %
    assert np.abs(a[win] + g).max() > 0.2 * g
    F = np.column_stack([res[f"F_{i}"] for i in range(1, 5)])
    inwin = (t >= 2.0 + 5 * tau) & (t < 3.0)
    assert F[inwin].max() < 0.01 * m * g / 4  # thrust gone although ...
    cmd = np.column_stack([res[f"cmd_F_{i}"] for i in range(1, 5)])
    assert cmd[inwin].sum(axis=1).min() > 1.0  # ... the controller keeps asking for it
    before = (t > 1.0) & (t < 2.0)
    assert np.abs(vz[before]).max() < 0.15  # hovering before the fault (start transient ~0.09 m/s)
    # speed after the fall: drag law from rest, started one motor time constant late (thrust decay)
    i = np.searchsorted(t, 2.95)
    vt = m * g / c3
    assert vz[i] == pytest.approx(-vt * (1 - math.exp(-c3 * (t[i] - 2.0 - tau) / m)), rel=0.02)
