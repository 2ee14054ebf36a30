"""Airframes as data (mbd.models.airframe) and the allocation on them (mbd.models.allocation): each preset's
effectiveness matrix against one worked by hand, PX4's own test vectors of its sequential desaturation,
property tests over random demands, bad airframe files, and the quad X flying as it did before."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbd.core.blocks import Symbols
from mbd.core.errors import ModelError
from mbd.models import airframe
from mbd.models.allocation import MIXER_CLIP, allocate

PINNED = Path(__file__).resolve().parent / "pinned" / "quad_x_before_airframes.npz"

# --- each preset's matrix, worked by hand from its drawing (rows: thrust, roll, pitch, yaw in FLU) ----------
a, c = 0.125 / np.sqrt(2.0), 0.016          # the paper's quad: arm l / sqrt 2, c_tau
L, C, S = 0.125, 0.125 * np.cos(np.radians(30)), 0.125 * np.sin(np.radians(30))
B8, s8 = 0.125 * np.cos(np.radians(22.5)), 0.125 * np.sin(np.radians(22.5))
BY_HAND = {
    # the paper's Eq. 3 (corrected): roll a(F1 - F2 - F3 + F4), pitch a(F1 + F2 - F3 - F4), yaw c(F1 - F2 + F3 - F4)
    "quad_x": [[1, 1, 1, 1], [a, -a, -a, a], [a, a, -a, -a], [c, -c, c, -c]],
    # 1 right, 2 left (CCW: yaw -c), 3 front, 4 rear (CW: yaw +c); a rotor on the left rolls right-side up
    "quad_plus": [[1, 1, 1, 1], [-L, L, 0, 0], [0, 0, -L, L], [-c, -c, c, c]],
    # 1 right CW, 2 left CCW, 3 front left CW, 4 rear right CCW, 5 front right CCW, 6 rear left CW
    "hexa_x": [[1] * 6, [-L, L, S, -S, -S, S], [0, 0, -C, C, -C, C], [c, -c, c, -c, -c, c]],
    # headings 22.5 CW, 202.5 CW, 67.5 CCW, 157.5 CCW, 337.5 CCW, 247.5 CCW, 292.5 CW, 112.5 CW
    "octo_x": [[1] * 8, [-s8, s8, -B8, -s8, s8, B8, B8, -B8], [-B8, B8, -s8, B8, -B8, s8, -s8, s8],
               [c, c, -c, -c, -c, -c, c, c]],
}


def _symbolic(af):
    """The matrix as the models build it: of the geometry parameters, evaluated at the file's values."""
    params = airframe.rotor_params(af.n)
    P = Symbols("p", params)
    f = ca.Function("B", [P.vec], [airframe.effectiveness(P, af.n)])
    vals = af.values()
    return np.array(f([vals[p.name] for p in params]))


@pytest.mark.parametrize("name", sorted(BY_HAND))
def test_each_preset_has_the_effectiveness_matrix_worked_by_hand(name):
    af = airframe.load(name)
    assert af.n == len(BY_HAND[name][0])
    np.testing.assert_allclose(_symbolic(af), np.array(BY_HAND[name], dtype=float), rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.array(airframe.effectiveness_of(af)), np.array(BY_HAND[name], dtype=float),
                               rtol=0, atol=1e-15)


def test_the_presets_are_the_four_of_the_issue():
    assert set(airframe.presets()) >= {"quad_x", "quad_plus", "hexa_x", "octo_x"}
    assert airframe.load("quad_x").px4_order == (3, 1, 4, 2)      # PX4: front right, rear left, front left, rear right


# --- PX4's ControlAllocationSequentialDesaturationTest (airmode disabled), its quad and its numbers -----------
# PX4's test quad (FRD, range [0, 1]): rotors at (1, 1), (-1, -1) with KM 0.05 and (1, -1), (-1, 1) with -0.05.
PX4_GEOMETRY = ((1, 1, 0.05), (-1, -1, 0.05), (1, -1, -0.05), (-1, 1, -0.05))
PX4_B = ca.DM([[1] * 4, [-py for _, py, _ in PX4_GEOMETRY], [-px for px, _, _ in PX4_GEOMETRY],
               [-km for _, _, km in PX4_GEOMETRY]])


def _fn(B, F_max, mode=None):
    T, tau = ca.SX.sym("T"), ca.SX.sym("tau", 3)
    F, ach, sat = allocate(T, tau, B, F_max) if mode is None else allocate(T, tau, B, F_max, mode)
    return ca.Function("alloc", [T, tau], [F, ach, sat])


PX4_ALLOC = _fn(PX4_B, 1.0)


def _px4(roll, pitch, yaw, thrust_z):
    """PX4's control set-point (FRD torques, thrust_z < 0 up) through our allocator (FLU, thrust up)."""
    F, _, _ = PX4_ALLOC(-thrust_z, ca.vertcat(roll, -pitch, -yaw))
    return np.array(F).ravel()


@pytest.mark.parametrize("control, want", [
    ((0, 0, 1, 0), [0, 0, 0, 0]),                                          # AirmodeDisabledOnlyYaw
    ((0, 0, 0, -0.75), [0.1875] * 4),                                      # AirmodeDisabledThrustZ
    ((0, 0, 0.02, -0.75), [0.2875, 0.2875, 0.0875, 0.0875]),               # ...ThrustAndYaw (yaw factor 5)
    ((0, 0, 0.25, -0.75), [0.375, 0.375, 0, 0]),                           # ...ThrustAndSaturatedYaw
    ((0, 0.1, 0, -0.75), [0.2125, 0.1625, 0.2125, 0.1625]),                # ...ThrustAndPitch
    ((0, 0, 1, -3.2), [1.0, 1.0, 0.3, 0.3]),                               # ...ReducedThrustAndYaw (15 % margin)
    ((0, 2, 0, -3.0), [1.0, 0.0, 1.0, 0.0]),                               # ...ReducedThrustAndPitch
])
def test_px4_sequential_desaturation_test_vectors(control, want):
    np.testing.assert_allclose(_px4(*control), want, atol=1e-4)          # PX4's EXPECT_NEAR_TOL


# --- properties over random demands on every preset ------------------------------------------------------------
F_MAX = 6.45
ALLOC = {name: _fn(ca.DM(BY_HAND[name]), F_MAX) for name in BY_HAND}
CLIP = {name: _fn(ca.DM(BY_HAND[name]), F_MAX, MIXER_CLIP) for name in BY_HAND}
demands = st.tuples(st.sampled_from(sorted(BY_HAND)), st.floats(-5.0, 60.0), st.floats(-1.5, 1.5),
                    st.floats(-1.5, 1.5), st.floats(-0.4, 0.4))


def _run(name, T, tx, ty, tz, table=ALLOC):
    F, ach, sat = table[name](T, ca.vertcat(tx, ty, tz))
    return np.array(F).ravel(), np.array(ach).ravel(), float(sat)


@settings(max_examples=400, deadline=None)
@given(demands)
def test_allocation_is_the_pseudo_inverse_when_it_fits_and_within_the_limits_always(d):
    name, T, tx, ty, tz = d
    B = np.array(BY_HAND[name], dtype=float)
    plain = np.linalg.pinv(B) @ np.array([T, tx, ty, tz])
    F, ach, sat = _run(name, T, tx, ty, tz)
    assert np.all(F >= 0.0) and np.all(F <= F_MAX)
    if np.all(plain >= 1e-9) and np.all(plain <= F_MAX - 1e-9):
        np.testing.assert_allclose(F, plain, rtol=0, atol=1e-12)
        assert sat == 0.0
    elif np.any(plain < -1e-9) or np.any(plain > F_MAX + 1e-9):
        assert sat == 1.0
    np.testing.assert_allclose(ach, B[1:] @ F, atol=1e-12)
    Fc, _, _ = _run(name, T, tx, ty, tz, CLIP)
    np.testing.assert_allclose(Fc, np.clip(plain, 0, F_MAX), atol=1e-12)


@settings(max_examples=400, deadline=None)
@given(demands)
def test_roll_and_pitch_come_before_thrust_and_yaw(d):
    """Where thrust, roll and pitch fit without yaw, roll and pitch are delivered whole unless the motors span
    the whole range [0, F_max] (PX4's last step, lowering the thrust after the yaw's 15 % margin, may push a
    motor below zero, which the final clip cuts); yaw gives way, never reversed; thrust is never raised."""
    name, T, tx, ty, tz = d
    B = np.array(BY_HAND[name], dtype=float)
    M = np.linalg.pinv(B)
    no_yaw = M @ np.array([T, tx, ty, 0.0])
    F, ach, _ = _run(name, T, tx, ty, tz)
    assert F.sum() <= max(T, 0.0) + 1e-9
    if np.all(no_yaw >= 1e-9) and np.all(no_yaw <= F_MAX - 1e-9):
        whole = np.allclose(ach[:2], [tx, ty], rtol=0, atol=1e-9)
        assert whole or (F.min() <= 1e-12 and F.max() >= F_MAX - 1e-12)
        assert ach[2] * tz >= -1e-12
        if tz == 0.0:
            assert whole


# --- bad airframe files: one line naming the file and key ---------------------------------------------------------
@pytest.mark.parametrize("text, says", [
    ('name = "x"\n', "rotor"),
    ('name = "x"\n[[rotor]]\npx = 0.1\npy = 0.1\n', "km missing"),
    ('name = "x"\n' + "".join(f"[[rotor]]\npx = {p}\npy = 0.0\nkm = 0.01\n" for p in (0.1, -0.1, 0.2, -0.2)), "rank"),
    ('name = "x"\n[[rotor]]\npx = 0.1\npy = 0.1\nkm = 0.01\naxis = [1, 0, 0]\n', "axis"),
    ('name = "x"\n[[rotor]]\npx = "far"\npy = 0.1\nkm = 0.01\n', "px"),
    ('name = "x"\nrotors = 4\n', "unknown key 'rotors'"),
    ('name = "x"\npx4_order = [1, 1, 2, 3]\n' + "".join(
        f"[[rotor]]\npx = {x}\npy = {y}\nkm = {k}\n" for x, y, k in ((1, 1, .01), (-1, -1, .01), (1, -1, -.01), (-1, 1, -.01))),
     "px4_order"),
    ('name = "x"\n[[rotor]]\npx = 0.1\npy = 0.1\nkm = 0.01\nf_max_scale = 1.2\n', "rotor 1: f_max_scale = 1.2; allowed: a number in [0.1, 1]"),
    ('name = "x"\n[[rotor]]\npx = 0.1\npy = 0.1\nkm = 0.01\ntau_scale = 0\n', "rotor 1: tau_scale = 0"),
])
def test_a_bad_airframe_file_is_one_line_naming_it(tmp_path, text, says):
    f = tmp_path / "frame.toml"
    f.write_text(text)
    with pytest.raises(ModelError) as err:
        airframe.load(str(f))
    msg = str(err.value)
    assert "\n" not in msg and str(f) in msg and says in msg


QUAD_X_FILE = airframe.PRESETS_DIR / "quad_x.toml"


def _quad_with(tmp_path, motor: int, **scales) -> str:
    """The quad X preset with ``scales`` (f_max_scale, tau_scale) added to one motor's [[rotor]] table."""
    text = QUAD_X_FILE.read_text().replace('name = "quad_x"', 'name = "quad_x_mixed"')
    parts = text.split("[[rotor]]")
    parts[motor] = parts[motor].rstrip("\n") + "\n" + "".join(f"{k} = {v}\n" for k, v in scales.items()) + "\n"
    f = tmp_path / "mixed.toml"
    f.write_text("[[rotor]]".join(parts))
    return str(f)


def test_per_rotor_limit_and_time_constant_come_from_the_airframe_file(tmp_path):
    af = airframe.load(_quad_with(tmp_path, 2, f_max_scale=0.6, tau_scale=2.0))
    assert [(r.f_max_scale, r.tau_scale) for r in af.rotors] == [(1.0, 1.0), (0.6, 2.0), (1.0, 1.0), (1.0, 1.0)]
    v = af.values()
    assert (v["rotor_2_f_max_scale"], v["rotor_2_tau_scale"], v["rotor_1_tau_scale"]) == (0.6, 2.0, 1.0)


def test_the_truth_plant_saturates_and_lags_each_motor_at_its_own_limit_and_time_constant():
    from mbd.models.vehicle import _actuators
    n = 4
    P = {"F_max": 6.0, "tau_motor": 0.05, **{f"thrust_scale_{i}": 1.0 for i in range(1, n + 1)},
         **{f"rotor_{i}_f_max_scale": s for i, s in zip(range(1, n + 1), (1.0, 0.5, 1.0, 1.0))},
         **{f"rotor_{i}_tau_scale": s for i, s in zip(range(1, n + 1), (1.0, 1.0, 3.0, 1.0))}}
    U = {**{f"motor_on_{i}": 1.0 for i in range(1, n + 1)}, **{f"motor_stuck_{i}": 0.0 for i in range(1, n + 1)},
         **{f"cmd_F_{i}": 10.0 for i in range(1, n + 1)}}                 # every command above every limit
    Fdot = np.array(ca.evalf(_actuators(P, U, ca.DM.zeros(n)))).ravel()
    # from rest: dF/dt = limit / time constant
    np.testing.assert_array_equal(Fdot, [6.0 / 0.05, 3.0 / 0.05, 6.0 / (0.05 * 3.0), 6.0 / 0.05])


def test_the_allocation_keeps_each_motor_within_its_own_limit_in_flight(monkeypatch, tmp_path):
    import mbd
    from mbd.core import paths
    monkeypatch.setenv(airframe.ENV, _quad_with(tmp_path, 2, f_max_scale=0.6))
    try:
        law = next(iter(airframe_laws()))
        f = mbd.fly("crash_recovery", law)
        F_max = f.values["nominal.F_max"]
        assert f.values["nominal.rotor_2_f_max_scale"] == f.values["truth.rotor_2_f_max_scale"] == 0.6
        cmd = {i: f[f"cmd_F_{i}"] for i in range(1, 5)}
        assert cmd[2].max() <= 0.6 * F_max                       # its own limit holds ...
        assert max(cmd[i].max() for i in (1, 3, 4)) > 0.6 * F_max  # ... where the others go beyond it
    finally:
        monkeypatch.delenv(airframe.ENV)
        paths.forget()


def test_airframe_option_refuses_an_unknown_name_with_exit_2_and_one_line(tmp_path):
    env = dict(os.environ)
    env.pop(airframe.ENV, None)
    res = subprocess.run([sys.executable, "-m", "mbd", "sil", "--airframe", "hexa_y", "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, env=env)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    assert "hexa_y" in res.stderr and "hexa_x" in res.stderr
    assert not (tmp_path / "o").exists()


def test_set_airframe_chooses_it_as_the_airframe_option_and_two_choices_are_refused(monkeypatch):
    from mbd.app import cli
    from mbd.core import paths
    monkeypatch.setenv(airframe.ENV, "quad_x")          # restored when the test ends
    try:
        cli._airframe(["sil", "--set", "airframe=hexa_x", "--no-plots"])
        assert airframe.n_motors() == 6
        cli._airframe(["sil", "--set=airframe=octo_x"])
        assert airframe.n_motors() == 8
        cli._airframe(["sil", "--airframe", "hexa_x", "--set", "airframe=hexa_x"])     # the same twice: fine
        assert airframe.n_motors() == 6
        with pytest.raises(ModelError, match=r"--set airframe=hexa_x: the airframe is also chosen by --airframe quad_x"):
            cli._airframe(["sil", "--airframe", "quad_x", "--set", "airframe=hexa_x"])
    finally:
        os.environ[airframe.ENV] = "quad_x"
        paths.forget()


def test_set_airframe_rotor_keys_set_truth_and_nominal_alike_and_a_side_of_its_own_wins():
    from mbd.sim.values import controller_values
    law = next(iter(airframe_laws()))
    v = controller_values((law,), overrides={"airframe.rotor_2_km": "0.02", "airframe.rotor_3_px": "-0.1",
                                            "truth.rotor_3_px": "-0.11"})[law]
    assert v["truth.rotor_2_km"] == v["nominal.rotor_2_km"] == 0.02
    assert (v["truth.rotor_3_px"], v["nominal.rotor_3_px"]) == (-0.11, -0.1)
    with pytest.raises(ModelError, match=r"unknown key 'airframe.rotor_5_km'.*airframe.rotor_4_km"):
        controller_values((law,), overrides={"airframe.rotor_5_km": "0.02"})       # the quad has four
    with pytest.raises(ModelError, match=r"--set airframe.rotor_1_km: .* outside the allowed range -0.2"):
        controller_values((law,), overrides={"airframe.rotor_1_km": "0.5"})
    with pytest.raises(ModelError, match=r"airframe=hexa_x: this run flies the airframe quad_x.*--airframe hexa_x"):
        controller_values((law,), overrides={"airframe": "hexa_x"})
    assert controller_values((law,), overrides={"airframe": "quad_x"})[law] == controller_values((law,))[law]


def airframe_laws():
    from mbd.models.controllers import CONTROLLERS
    return CONTROLLERS


def test_the_airframe_sets_the_motor_count_of_the_laws_and_plant(monkeypatch):
    from mbd.core import paths
    from mbd.models.controllers import registry
    from mbd.models.vehicle import truth_plant
    monkeypatch.setenv(airframe.ENV, "hexa_x")
    try:
        assert airframe.n_motors() == 6
        for law in registry().laws.values():
            motor = [b for b in law.blocks() if b.name == law.motor][0]
            assert [s.name for s in motor.outputs if s.name.startswith("cmd_F_")] == [f"cmd_F_{i}" for i in range(1, 7)]
            assert not any(p.name.startswith("rotor_7") for p in motor.params)
        plant = truth_plant()
        assert [s.name for s in plant.states if s.name.startswith("F_")] == [f"F_{i}" for i in range(1, 7)]
        assert "motor_on_6" in {s.name for s in plant.inputs}
    finally:
        monkeypatch.delenv(airframe.ENV)
        paths.forget()


# --- the quad X flies as it did before airframes were data, wherever no motor saturated ---------------------------
def test_quad_x_flights_agree_with_the_quad_before_airframes_while_no_motor_saturates(sil_paper):
    """tests/pinned/quad_x_before_airframes.npz: every logged signal of every `make sil` flight of the quad-only
    toolchain (branch merge21, commit c8ee174), every 200th row up to the flight's first saturated step (mix_sat,
    its priority mixer's flag). Flights are deterministic: the allocator is the pseudo-inverse there, so every
    signal agrees within 1e-9 (rounding of a different summation order, ~1e-13, grows no further)."""
    out, _ = sil_paper
    ref = np.load(PINNED)
    index = json.loads(str(ref["index"]))
    assert len(index) == 20
    for key, info in index.items():
        got = np.load(out / f"{key}.npz")
        names = [str(n) for n in got["names"]]
        assert set(info["names"]) <= set(names), key
        k = info["first_saturated_row"]
        rows = np.arange(0, k, 200)
        np.testing.assert_array_equal(got["t"][rows], ref[f"{key}.t"])
        cols = [names.index(n) for n in info["names"]]
        diff = np.abs(got["log"][rows][:, cols] - ref[key])
        worst = np.unravel_index(np.argmax(diff), diff.shape) if diff.size else None
        assert diff.size == 0 or diff.max() <= 1e-9, (f"{key}: {info['names'][worst[1]]} differs by {diff.max():.3g} "
                                                      f"at row {rows[worst[0]]}")


# --- flying on after a motor is lost --------------------------------------------------------------------------
def _fn_ok(B, F_max, ok):
    from mbd.models.allocation import keeps_yaw
    T, tau = ca.SX.sym("T"), ca.SX.sym("tau", 3)
    F, ach, sat = allocate(T, tau, B, F_max, ok=ca.DM(ok), yaw_kept=keeps_yaw(B))
    return ca.Function("alloc_ok", [T, tau], [F, ach, sat])


def test_which_airframes_hold_yaw_after_losing_a_motor():
    """A quad cannot hover holding yaw on three rotors; a hexa X (alternating spins) can, with no room (the
    rotor opposite the lost one at zero); an octo X can with room."""
    from mbd.models.allocation import keeps_yaw
    assert keeps_yaw(BY_HAND["quad_x"]) == (False,) * 4 and keeps_yaw(BY_HAND["quad_plus"]) == (False,) * 4
    assert keeps_yaw(BY_HAND["hexa_x"]) == (True,) * 6 and keeps_yaw(BY_HAND["octo_x"]) == (True,) * 8


@pytest.mark.parametrize("name", sorted(BY_HAND))
@pytest.mark.parametrize("lost", [0, 2])
def test_a_lost_motor_is_commanded_zero_and_the_others_hover(name, lost):
    from mbd.models.allocation import keeps_yaw
    B = np.array(BY_HAND[name], dtype=float)
    n = B.shape[1]
    ok = [1.0] * n
    ok[lost] = 0.0
    f = _fn_ok(ca.DM(B), F_MAX, ok)
    T = 0.4 * n * F_MAX * 0.5
    F, ach, _ = (np.array(v).ravel() for v in f(T, ca.vertcat(0.0, 0.0, 0.0)))
    assert F[lost] == 0.0 and np.all(F >= 0.0) and np.all(F <= F_MAX)
    assert F.sum() == pytest.approx(T, rel=1e-12)
    np.testing.assert_allclose(ach[:2], [0.0, 0.0], atol=1e-12)               # level
    if keeps_yaw(B)[lost]:
        assert abs(ach[2]) < 1e-12                                            # and no yaw torque
    else:
        assert abs(ach[2]) > 1e-4                                             # a quad gives up yaw


@pytest.mark.parametrize("name, lost", [("hexa_x", (0, 1)), ("hexa_x", (0, 2)), ("octo_x", (0, 1)),
                                        ("octo_x", (0, 3)), ("octo_x", (1, 4)), ("quad_x", (0, 1))])
def test_two_lost_motors_are_taken_out_together_and_the_others_hover(name, lost):
    """Two or more lost: the inverse of the running rotors (computed in the tick), both lost ones commanded 0,
    the thrust held; where the rest span all four axes they deliver the demand whole (the first lost one's
    inverse alone would still command the second), where they span three, level, and a quad on two rotors
    holds the thrust only."""
    B = np.array(BY_HAND[name], dtype=float)
    n = B.shape[1]
    ok = [0.0 if i in lost else 1.0 for i in range(n)]
    f = _fn_ok(ca.DM(B), F_MAX, ok)
    T = 0.2 * n * F_MAX
    F, ach, _ = (np.array(v).ravel() for v in f(T, ca.vertcat(0.0, 0.0, 0.0)))
    assert all(F[i] == 0.0 for i in lost) and np.all(F >= 0.0) and np.all(F <= F_MAX)
    running = np.delete(B, lost, axis=1)
    if np.linalg.matrix_rank(running) == 4 and np.all(np.linalg.pinv(running) @ [T, 0, 0, 0] >= 0):
        np.testing.assert_allclose(ach, [0.0, 0.0, 0.0], atol=1e-12)           # level, and no yaw torque
        ok1 = [0.0 if i == lost[0] else 1.0 for i in range(n)]                 # the first one only, as before
        F_first, _, _ = (np.array(v).ravel() for v in _fn_ok(ca.DM(B), F_MAX, ok1)(T, ca.vertcat(0.0, 0.0, 0.0)))
        assert F_first[lost[1]] > 0.0
    elif np.linalg.matrix_rank(running[:3]) == 3:                              # level, yaw as it comes
        np.testing.assert_allclose(ach[:2], [0.0, 0.0], atol=1e-12)
    else:                                                                      # a quad on two rotors
        assert np.abs(ach).max() > 1e-4                                        # holds the thrust only
    assert F.sum() == pytest.approx(T, rel=1e-12)


def test_an_octo_flies_on_after_losing_two_motors(monkeypatch, tmp_path):
    """The motor-loss hover with motors 1 and 4 of the octo X lost at 10 s: every law stays in the air within
    1 m (with the first lost one's inverse alone, before, every law lost it)."""
    import mbd
    from mbd.core import paths
    from mbd.sim.scenario import SCENARIO_DIR, load_scenario
    text = (SCENARIO_DIR / "hover_gusts_motor_loss.toml").read_text()
    assert "motors = [1]" in text
    f = tmp_path / "two_lost.toml"
    f.write_text(text.replace("motors = [1]", "motors = [1, 4]").replace('name = "hover_gusts_motor_loss"',
                                                                          'name = "two_lost"'))
    monkeypatch.setenv(airframe.ENV, "octo_x")
    try:
        sc = load_scenario(str(f))
        for law in airframe_laws():
            m = mbd.fly(sc, law).metrics
            assert m["max_error"] < 1.0 and not m["crashed"], (law, m["max_error"])
    finally:
        monkeypatch.delenv(airframe.ENV)
        paths.forget()


@settings(max_examples=200, deadline=None)
@given(demands, st.integers(0, 7))
def test_after_a_loss_yaw_goes_before_roll_and_pitch(d, lost):
    """With a motor lost, the others stay in [0, F_max], the lost one at 0; where roll and pitch with the
    thrust fit on the remaining rotors without any yaw, they are delivered whole (yaw gives way first)."""
    from mbd.models.allocation import keeps_yaw
    name, T, tx, ty, tz = d
    B = np.array(BY_HAND[name], dtype=float)
    n = B.shape[1]
    lost %= n
    ok = [1.0] * n
    ok[lost] = 0.0
    F, ach, _ = (np.array(v).ravel() for v in _fn_ok(ca.DM(B), F_MAX, ok)(T, ca.vertcat(tx, ty, tz)))
    assert F[lost] == 0.0 and np.all(F >= 0.0) and np.all(F <= F_MAX)
    Bk = B.copy()
    Bk[:, lost] = 0.0
    rows = 4 if keeps_yaw(B)[lost] else 3
    no_yaw = np.linalg.pinv(Bk[:rows]) @ np.array([T, tx, ty, 0.0][:rows])
    if np.all(no_yaw[np.arange(n) != lost] >= 1e-9) and np.all(no_yaw <= F_MAX - 1e-9):
        np.testing.assert_allclose(ach[:2], [tx, ty], atol=1e-9)


def test_a_campaign_draws_which_motor_fails_within_the_airframe(monkeypatch):
    """hexa_motor_loss draws motor 1..6; on the hexa each drawn flight loses that one motor (detected 0.1 s
    later); a motor number the airframe lacks is one line naming it."""
    from mbd.core import paths
    from mbd.sim.campaign import design, drawn, load_campaign
    from mbd.sim.campaign.draws import draw_scenario
    from mbd.sim.scenario import load_scenario
    monkeypatch.setenv(airframe.ENV, "hexa_x")
    try:
        c = load_campaign("hexa_motor_loss")
        u = design(c)
        sc = load_scenario("hover_gusts_motor_loss")
        seen = set()
        for d in range(c.draws):
            dr = drawn(c, u[d])
            f = draw_scenario(c, sc, dr, 0.752).faults[0]
            assert f["motors"] == [int(dr["motor_fault.motor"])] and f["detect_s"] == 0.1
            seen.add(f["motors"][0])
        assert seen == set(range(1, 7))
        monkeypatch.setenv(airframe.ENV, "quad_x")
        with pytest.raises(ModelError) as err:
            draw_scenario(c, sc, dict(drawn(c, u[0]), **{"motor_fault.motor": 6.0}), 0.752)
        assert "1..4" in str(err.value) and "\n" not in str(err.value)
    finally:
        monkeypatch.delenv(airframe.ENV)
        paths.forget()


def test_all_motors_of_a_fault_are_the_airframes(monkeypatch):
    """crash_recovery stops "all" motors: four on the quad, six on the hexa."""
    from mbd.core import paths
    from mbd.sim.scenario import load_scenario
    assert load_scenario("crash_recovery").faults[0]["motors"] == [1, 2, 3, 4]
    monkeypatch.setenv(airframe.ENV, "hexa_x")
    try:
        assert load_scenario("crash_recovery").faults[0]["motors"] == [1, 2, 3, 4, 5, 6]
    finally:
        monkeypatch.delenv(airframe.ENV)
        paths.forget()


def test_the_python_api_flies_the_airframe_chosen():
    import mbd
    from mbd.core import paths
    before = os.environ.pop(airframe.ENV, None)
    try:
        assert mbd.use_airframe("hexa_x").n == 6
        f = mbd.fly("hover_gusts_motor_loss", "pid")
        assert f["cmd_F_6"].shape == f["p_z"].shape and np.all(f["F_1"][f.t > 11.0] < 1e-3)    # motor 1 lost
        assert f["p_z"].min() > 4.0 and np.hypot(f["p_x"], f["p_y"]).max() < 1.0
        with pytest.raises(ModelError, match="hexa_y"):
            mbd.use_airframe("hexa_y")
    finally:        # use_airframe sets the process's choice, as --airframe: put the old one back
        os.environ.pop(airframe.ENV, None)
        if before is not None:
            os.environ[airframe.ENV] = before
        paths.forget()


# --- campaigns over every rotor of the airframe ----------------------------------------------------------------

CAMPAIGN_HEAD = 'name = "rotors"\nscenarios = ["hover_gusts"]\ndraws = 8\nseed = 1\n'


def _campaign(tmp_path, body: str, name: str = "c.toml"):
    from mbd.sim.campaign import load_campaign
    f = tmp_path / name
    f.write_text(CAMPAIGN_HEAD + body)
    return load_campaign(str(f))


def test_a_star_key_is_every_rotor_each_drawn_on_its_own_as_if_listed(tmp_path):
    star = _campaign(tmp_path, '[vary.truth."thrust_scale_*"]\ndist = "uniform"\nlow = 0.9\nhigh = 1.0\n'
                               '[vary.truth.rotor_1_km]\ndist = "uniform"\nlow = 0.8\nhigh = 1.2\nrelative = true\n'
                               '[vary.truth."rotor_*_km"]\nsame_as = "truth.rotor_1_km"\n', "star.toml")
    listed = _campaign(tmp_path, "".join(f'[vary.truth.thrust_scale_{i}]\ndist = "uniform"\nlow = 0.9\nhigh = 1.0\n'
                                         for i in range(1, 5))
                       + '[vary.truth.rotor_1_km]\ndist = "uniform"\nlow = 0.8\nhigh = 1.2\nrelative = true\n'
                       + "".join(f'[vary.truth.rotor_{i}_km]\nsame_as = "truth.rotor_1_km"\n' for i in range(2, 5)))
    assert star.content()["vary"] == listed.content()["vary"]
    assert star.dists["truth.rotor_1_km"].kind == "uniform"          # the numbered key wins over its * form


def test_a_star_key_follows_the_airframe_and_ties_each_rotor_to_its_own(monkeypatch, tmp_path):
    from mbd.core import paths
    monkeypatch.setenv(airframe.ENV, "hexa_x")
    try:
        c = _campaign(tmp_path, '[vary.truth."rotor_*_tau_scale"]\ndist = "uniform"\nlow = 0.8\nhigh = 1.5\n'
                                '[vary.nominal."rotor_*_tau_scale"]\nsame_as = "truth.rotor_*_tau_scale"\n')
        assert sorted(k for k in c.dists if k.startswith("truth.")) == [f"truth.rotor_{i}_tau_scale" for i in range(1, 7)]
        assert all(c.dists[f"nominal.rotor_{i}_tau_scale"].same_as == f"truth.rotor_{i}_tau_scale" for i in range(1, 7))
    finally:
        monkeypatch.delenv(airframe.ENV)
        paths.forget()


@pytest.mark.parametrize("key, says", [('"rotor_*_*_km"', "one * stands for the rotor number"),
                                       ('"rotor_*_spin"', "unknown key 'truth.rotor_*_spin'")])
def test_a_bad_star_key_is_one_line(tmp_path, key, says):
    with pytest.raises(ModelError) as err:
        _campaign(tmp_path, f'[vary.truth.{key}]\ndist = "uniform"\nlow = 0.9\nhigh = 1.0\n')
    assert says in str(err.value) and "\n" not in str(err.value)


# PX4's own octorotor X (src/lib/mixer/MultirotorMixer/geometries/octa_x.toml): unit positions FRD, spin
PX4_OCTA_X = [((0.9238795, 0.3826834), "CW"), ((-0.9238795, -0.3826834), "CW"), ((0.3826834, 0.9238795), "CCW"),
              ((-0.9238795, 0.3826834), "CCW"), ((0.9238795, -0.3826834), "CCW"), ((-0.3826834, -0.9238795), "CCW"),
              ((0.3826834, -0.9238795), "CW"), ((-0.3826834, 0.9238795), "CW")]


def test_octo_x_numbers_and_spins_its_rotors_as_px4s_octa_x():
    af = airframe.load("octo_x")
    assert af.n == 8
    for i, (r, ((x, y), spin)) in enumerate(zip(af.rotors, PX4_OCTA_X), 1):
        assert (r.px, r.py) == pytest.approx((0.125 * x, 0.125 * y), abs=1e-7), i
        assert (r.km > 0) == (spin == "CCW"), i         # CA_ROTORn_KM > 0: counter-clockwise
