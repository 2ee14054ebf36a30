"""Flights as ULog files: the writer against pyulog's reader, the frames at the border (ENU/FLU -> NED/FRD),
and every flight of `make sil` read back with pyulog, `ulog_info` and `ulog2csv` and matched against its NPZ."""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import re
import struct
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from pyulog import ULog
from pyulog.info import show_info

from mbd.app.sil import run_sil
from mbd.app.writers.ulog import frd, ned, px4_motor_order, quat_ned_frd, quat_zyx
from mbd.core.ulogfile import ULogWriter
from mbd.models.controllers import CONTROLLERS
from mbd.models.parameters import default_values
from mbd.models.airframe import effectiveness_of, load
from mbd.models.vehicle import motor_torques

QUAD_B = effectiveness_of(load("quad_x"))


ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
PX4_TOPICS = ("vehicle_local_position", "vehicle_local_position_setpoint", "vehicle_attitude",
              "vehicle_attitude_setpoint", "vehicle_angular_velocity", "actuator_motors", "sensor_combined",
              "vehicle_local_position_groundtruth", "vehicle_attitude_groundtruth",
              "vehicle_angular_velocity_groundtruth")
# the law topics: one mbd_<block> per block of every registered law
LAW_TOPICS = {k: tuple(f"mbd_{b.name}" for b in CONTROLLERS[k].blocks()) for k in CONTROLLERS}


# --- independent numpy geometry (vectorised; not the module under test) ----------------------
def rotations(q):
    """(n, 3, 3) body -> earth rotation matrices of (n, 4) w-first quaternions."""
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def euler_rotations(phi, theta, psi):
    """(n, 3, 3) R = Rz(psi) Ry(theta) Rx(phi)."""
    c, s = np.cos, np.sin
    out = np.empty((len(phi), 3, 3))
    out[:, 0] = np.stack([c(psi) * c(theta), c(psi) * s(theta) * s(phi) - s(psi) * c(phi),
                          c(psi) * s(theta) * c(phi) + s(psi) * s(phi)], -1)
    out[:, 1] = np.stack([s(psi) * c(theta), s(psi) * s(theta) * s(phi) + c(psi) * c(phi),
                          s(psi) * s(theta) * c(phi) - c(psi) * s(phi)], -1)
    out[:, 2] = np.stack([-s(theta), c(theta) * s(phi), c(theta) * c(phi)], -1)
    return out


ENU_TO_NED = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])
FLU_TO_FRD = np.diag([1.0, -1, -1])


def ned_frd(r_enu_flu):
    """The same rotation seen from NED and FRD: v_ned = P R v_flu with v_flu = D v_frd."""
    return ENU_TO_NED @ r_enu_flu @ FLU_TO_FRD


# --- the writer ------------------------------------------------------------------------------
def _messages(raw: bytes):
    """(type, payload) of every message after the 16-byte header, parsed by hand from the spec."""
    assert raw[:7] == b"ULog\x01\x12\x35" and raw[7] == 1
    pos, out = 16, []
    while pos < len(raw):
        size, kind = struct.unpack_from("<HB", raw, pos)
        out.append((chr(kind), raw[pos + 3:pos + 3 + size]))
        pos += 3 + size
    assert pos == len(raw)
    return out


def test_writer_round_trips_through_pyulog(tmp_path):
    w = ULogWriter()
    w.info("sys_name", "unit test")
    w.info("ver_sw_release", 0x01020304, "uint32_t")
    w.info("n", -5)
    w.param("a.gain", 0.25)
    w.param("a.switch", 2)
    t_fast = np.arange(8) * 2500
    w.topic("fast", t_fast, {"q": ("float", np.arange(32.0).reshape(8, 4)), "u8": ("uint8_t", np.arange(8)),
                             "i32": ("int32_t", -np.arange(8)), "d": ("double", np.linspace(0, 1, 8) / 3),
                             "ok": ("bool", np.arange(8) % 2)})
    w.topic("slow", t_fast[::4], {"x": ("float", [1.5, -2.5])})
    w.log(5000, "halfway", "warning")
    path = w.write(tmp_path / "x.ulg")
    assert path.read_bytes() == w.to_bytes()
    u = ULog(str(path))
    assert not u.file_corruption
    assert u.msg_info_dict["sys_name"] == "unit test" and u.msg_info_dict["ver_sw_release"] == 0x01020304
    assert u.msg_info_dict["n"] == -5
    assert u.initial_parameters == {"a.gain": 0.25, "a.switch": 2}
    fast = u.get_dataset("fast").data
    assert np.array_equal(fast["timestamp"], t_fast)
    for i in range(4):
        assert np.array_equal(fast[f"q[{i}]"], np.arange(32.0).reshape(8, 4)[:, i])
    assert np.array_equal(fast["u8"], np.arange(8)) and np.array_equal(fast["i32"], -np.arange(8))
    assert np.array_equal(fast["d"], np.linspace(0, 1, 8) / 3) and np.array_equal(fast["ok"], np.arange(8) % 2)
    assert np.array_equal(u.get_dataset("slow").data["x"], np.float32([1.5, -2.5]))
    (msg,) = u.logged_messages
    assert (msg.timestamp, msg.log_level_str(), msg.message) == (5000, "WARNING", "halfway")
    # the layout of the spec: flag bits first, definitions before the data, data in time order
    msgs = _messages(path.read_bytes())
    kinds = "".join(k for k, _ in msgs)
    assert kinds[0] == "B" and len(msgs[0][1]) == 40
    assert re.fullmatch(r"BF+I+P+A+[DL]+", kinds), kinds
    stamps = []
    for k, body in msgs:
        if k == "D":
            stamps.append(struct.unpack_from("<Q", body, 2)[0])
        elif k == "L":
            assert body[0] == ord("4")     # ASCII log level: warning
            stamps.append(struct.unpack_from("<Q", body, 1)[0])
    assert stamps == sorted(stamps) and len(stamps) == 8 + 2 + 1


def test_writer_refuses_what_the_format_cannot_hold():
    w = ULogWriter()
    with pytest.raises(ValueError, match="must not decrease"):
        w.topic("t", [0, 2500, 1000], {"x": ("float", [0, 0, 0])})
    with pytest.raises(ValueError, match="values for"):
        w.topic("t", [0, 2500], {"x": ("float", [0, 0, 0])})
    with pytest.raises(ValueError, match="255"):
        w.info("k" * 300, "v")
    w.info("big", "x" * 70_000)
    with pytest.raises(ValueError, match="at most"):
        w.to_bytes()


# --- frames at the border ----------------------------------------------------------------------
def test_quaternion_conversion_rotates_vectors_as_the_frames_say(geo):
    rng = np.random.default_rng(3)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q_ned = quat_ned_frd(q)
    assert np.allclose(np.linalg.norm(q_ned, axis=1), 1.0)
    v_frd = rng.normal(size=(200, 3))
    # rotate a body vector both ways: FRD -> FLU -> ENU -> NED, and FRD -> NED with the converted quaternion
    via_enu = ned(np.einsum("nij,nj->ni", rotations(q), frd(v_frd)))
    direct = np.einsum("nij,nj->ni", rotations(q_ned), v_frd)
    assert np.allclose(via_enu, direct, atol=1e-12)
    # facing east in ENU (yaw 0) is heading 90 degrees in NED; nose up in FLU (pitch < 0) is pitch > 0 in FRD
    assert np.allclose(quat_ned_frd(np.array([[1.0, 0, 0, 0]])), [[math.sqrt(0.5), 0, 0, math.sqrt(0.5)]])
    nose_up = quat_ned_frd(quat_zyx(np.array([0.0]), np.array([-0.3]), np.array([math.pi / 2])))
    r = rotations(nose_up)[0]
    assert np.allclose(r @ [1, 0, 0], [math.cos(0.3), 0, -math.sin(0.3)])   # north and up (z down)
    # the Euler helper is the design page's ZYX convention
    for ang in rng.uniform(-1.5, 1.5, size=(5, 3)):
        assert np.allclose(quat_zyx(*ang), geo.quat_zyx(*ang))


def test_motors_are_numbered_as_px4s_quad_x():
    """PX4's quad-X: motor 1 front right, 2 rear left, 3 front left, 4 rear right; a motor's position follows
    from the roll and pitch torque its thrust makes (in FRD: a front motor pitches up, a right one rolls left)."""
    order = px4_motor_order()
    assert order == [3, 1, 4, 2]
    px4_positions = [(1, 1), (-1, -1), (1, -1), (-1, 1)]   # (front, right)
    for j, mot in enumerate(order):
        F = ca.DM.zeros(4)
        F[mot - 1] = 1.0
        tau_flu = np.array(motor_torques(F, QUAD_B)).ravel()
        tau_frd = frd(tau_flu)
        front, right = px4_positions[j]
        assert np.sign(tau_frd[1]) == front and np.sign(tau_frd[0]) == -right
    # our propellers turn the other way round than PX4's default quad-X (whose motor 1 turns CCW, seen from
    # above, and so yaws the body clockwise: positive FRD yaw); the ULog guide says so
    F = ca.DM.zeros(4)
    F[order[0] - 1] = 1.0
    assert frd(np.array(motor_torques(F, QUAD_B)).ravel())[2] < 0


# --- every flight of `make sil` ------------------------------------------------------------------
@pytest.fixture(scope="module")
def flights(sil_paper):
    """stem -> (NPZ, meta, ULog) for every flight of `make sil`."""
    out, _ = sil_paper
    res = {}
    for npz_path in sorted(out.glob("*.npz")):
        with np.load(npz_path) as f:
            npz = {k: f[k] for k in f.files}
        res[npz_path.stem] = (npz, json.loads(str(npz["meta"])), ULog(str(out / "ulog" / f"{npz_path.stem}.ulg")))
    return res


def test_make_sil_writes_one_ulog_per_flight(sil_paper):
    out, _ = sil_paper
    npz = sorted(p.stem for p in out.glob("*.npz"))
    ulg = sorted(p.stem for p in (out / "ulog").glob("*.ulg"))
    assert npz == ulg and len(ulg) == 10 * len(CONTROLLERS)     # per law: 3 flights and the sweep's 7
    assert not list((out / "ulog").glob(".*")), "temporary files left behind"
    make = (ROOT / "Makefile").read_text()
    assert re.search(r"^sil:.*\n\t.*mbd sil --ulog", make, re.M), "`make sil` writes the ULog files"


def test_ulog_info_lists_every_flight_cleanly(sil_paper, flights):
    for stem, (npz, meta, u) in flights.items():
        assert not u.file_corruption, stem
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            show_info(u, False)
        text = buf.getvalue()
        assert "Warning" not in text and "SW Version: v0.1.0" in text, stem
        for topic in PX4_TOPICS + LAW_TOPICS[meta["controller"]] + ("mbd_truth",):
            assert re.search(rf"^ {topic} \(0, \d+\)\s+\d+", text, re.M), (stem, topic)
        assert ("vehicle_rates_setpoint" in text) == ("rate_sp_x" in npz["names"])       # where a law outputs it
    out, _ = sil_paper
    for stem in ("spiral_tde", "motor_off_sweep_pid_off0.5"):    # the command itself, as a user runs it
        r = subprocess.run([str(BIN / "ulog_info"), str(out / "ulog" / f"{stem}.ulg")], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0 and not r.stderr, r.stderr
        assert " vehicle_attitude (0, " in r.stdout and "sys_name: mbd-multirotor" in r.stdout


def _at(u, topic, npz):
    """The topic's data and the NPZ rows of its timestamps (which must be the log's)."""
    d = u.get_dataset(topic).data
    t_us = np.round(npz["t"] * 1e6).astype(np.int64)
    rows = np.searchsorted(t_us, d["timestamp"].astype(np.int64))
    assert np.array_equal(t_us[rows], d["timestamp"]), topic
    return d, rows


def _vec(d, field, n=3):
    return np.column_stack([d[f"{field}[{i}]"] for i in range(n)])


def test_positions_attitude_and_motors_match_the_npz(flights):
    """Every flight: the PX4 topics are the NPZ's signals after the frame conversion, to float32 precision."""
    for stem, (npz, meta, u) in flights.items():
        col = {n: npz["log"][:, i] for i, n in enumerate(npz["names"])}
        f32 = np.float32
        # rates: position-level topics at 100 Hz, attitude-level and the IMU at 400 Hz, from t = 0
        for topic, step in (("vehicle_local_position", 10_000), ("vehicle_attitude_setpoint", 10_000),
                            ("vehicle_attitude", 2_500), ("actuator_motors", 2_500), ("sensor_combined", 2_500)):
            ts = u.get_dataset(topic).data["timestamp"].astype(np.int64)
            assert ts[0] == 0 and np.all(np.diff(ts) == step), (stem, topic)
        # positions and velocities: NED
        for topic, p, v in (("vehicle_local_position_groundtruth", "p_", "v_"),
                            ("vehicle_local_position", "meas_pos_", "meas_vel_")):
            d, r = _at(u, topic, npz)
            assert np.array_equal(d["x"], f32(col[p + "y"][r])) and np.array_equal(d["y"], f32(col[p + "x"][r]))
            assert np.array_equal(d["z"], f32(-col[p + "z"][r])), (stem, topic)
            assert np.array_equal(d["vx"], f32(col[v + "y"][r])) and np.array_equal(d["vz"], f32(-col[v + "z"][r]))
        # attitude: the same rotation, seen from NED / FRD
        d, r = _at(u, "vehicle_attitude_groundtruth", npz)
        q_npz = np.column_stack([col[f"q_{c}"][r] for c in "wxyz"])
        assert np.allclose(rotations(_vec(d, "q", 4)), ned_frd(rotations(q_npz)), atol=1e-6), stem
        d, r = _at(u, "vehicle_attitude", npz)
        r_meas = euler_rotations(col["meas_phi"][r], col["meas_theta"][r], col["meas_psi"][r])
        assert np.allclose(rotations(_vec(d, "q", 4)), ned_frd(r_meas), atol=1e-6), stem
        d, r = _at(u, "vehicle_attitude_setpoint", npz)
        r_sp = euler_rotations(col["sp_phi"][r], col["sp_theta"][r], col["sp_psi"][r])
        assert np.allclose(rotations(_vec(d, "q_d", 4)), ned_frd(r_sp), atol=1e-6), stem
        f_max = meta["model"]["nominal"]["F_max"]
        assert np.allclose(d["thrust_body[2]"], -col["sp_thrust"][r] / (4 * f_max), rtol=1e-6, atol=1e-7)
        # body rates and the IMU: FRD
        d, r = _at(u, "vehicle_angular_velocity_groundtruth", npz)
        assert np.array_equal(_vec(d, "xyz"), f32(np.column_stack([col["w_x"], -col["w_y"], -col["w_z"]])[r]))
        d, r = _at(u, "sensor_combined", npz)
        gyro = np.column_stack([col["meas_gyro_x"], -col["meas_gyro_y"], -col["meas_gyro_z"]])[r]
        acc = np.column_stack([col["meas_acc_x"], -col["meas_acc_y"], -col["meas_acc_z"]])[r]
        assert np.array_equal(_vec(d, "gyro_rad"), f32(gyro)) and np.array_equal(_vec(d, "accelerometer_m_s2"), f32(acc))
        # motors: normalised by the controller's F_max, in PX4's quad-X order, the unused ones NaN
        d, r = _at(u, "actuator_motors", npz)
        for j, mot in enumerate((3, 1, 4, 2)):
            assert np.array_equal(d[f"control[{j}]"], f32(col[f"cmd_F_{mot}"][r] / f_max)), (stem, j)
        assert all(np.isnan(d[f"control[{j}]"]).all() for j in range(4, 12))
        if "rate_sp_x" in col:
            d, r = _at(u, "vehicle_rates_setpoint", npz)
            assert np.array_equal(d["pitch"], f32(-col["rate_sp_y"][r])) and np.array_equal(d["roll"], f32(col["rate_sp_x"][r]))
        # the law's own signals, every sample, in its own names
        for topic in LAW_TOPICS[meta["controller"]]:
            d, r = _at(u, topic, npz)
            assert r.size == npz["t"].size
            for name in d:
                if name != "timestamp":
                    assert np.array_equal(d[name], f32(col[name])), (stem, topic, name)


def test_hover_reads_as_px4_would(flights):
    """At the trimmed start of the crash recovery (15 m up, level, yaw 0 = east): PX4's signs."""
    npz, meta, u = flights["crash_recovery_tde"]
    lp = u.get_dataset("vehicle_local_position_groundtruth").data
    assert lp["z"][0] == pytest.approx(-15.0) and lp["heading"][0] == pytest.approx(math.pi / 2, abs=1e-3)
    sc = u.get_dataset("sensor_combined").data
    g = meta["model"]["truth"]["g"]
    assert np.mean(sc["accelerometer_m_s2[2]"][:200]) == pytest.approx(-g, abs=0.5)   # FRD: about -g in hover
    sp = u.get_dataset("vehicle_local_position_setpoint").data
    assert sp["z"][0] == pytest.approx(-15.0) and sp["yaw"][0] == pytest.approx(math.pi / 2)
    motors = u.get_dataset("actuator_motors").data
    hover = meta["model"]["truth"]["m"] * g / 4 / meta["model"]["nominal"]["F_max"]
    assert np.mean(motors["control[0]"][:200]) == pytest.approx(hover, rel=0.05)


def test_parameters_info_and_messages(flights):
    npz, meta, u = flights["crash_recovery_tde"]
    p = u.initial_parameters
    assert p["fntsm_tde.att_form"] == 3 and isinstance(p["fntsm_tde.att_form"], int)   # quaternion
    assert p["truth.m"] == pytest.approx(meta["model"]["truth"]["m"]) and "nominal.F_max" in p
    values = default_values("tde", "refined")
    assert set(p) == set(values)           # every value of the flight, nothing else
    assert all(p[k] == pytest.approx(v, rel=1e-6) for k, v in values.items()), "float32 of each value"
    info = u.msg_info_dict
    assert info["sys_name"] == "mbd-multirotor" and info["mbd_scenario"] == "crash_recovery"
    assert info["mbd_controller"] == "tde" and info["mbd_seed"] == meta["seed"] and info["mbd_variant"] == "refined"
    assert re.fullmatch(r"[0-9a-f]{40}|\d+\.\d+\.\d+.*", info["ver_sw"])
    header = (ROOT / "generated" / "tde" / "tde.h").read_text()
    assert f'TDE_MODEL_HASH "{info["mbd_model_hash"]}"' in header   # the generated controller that flew
    assert "cmd_F_3, cmd_F_1, cmd_F_4, cmd_F_2" in info["mbd_motor_map"]
    assert info["mbd_units_mbd_fntsm_tde"].startswith("cmd_F_1:N;")
    levels = [(m.timestamp, m.log_level_str()) for m in u.logged_messages]
    assert (5_000_000, "WARNING") in levels and (5_500_000, "INFO") in levels
    # the trajectory set-point is the scenario's reference: the spiral's
    _, _, u = flights["spiral_pid"]
    sp = u.get_dataset("vehicle_local_position_setpoint").data
    gt = u.get_dataset("vehicle_local_position_groundtruth").data
    err = np.hypot(sp["x"] - gt["x"], sp["y"] - gt["y"])
    assert np.ptp(sp["x"]) > 5 and np.median(err) < 0.2


def test_ulog2csv_converts_a_flight(sil_paper, flights, tmp_path):
    out, _ = sil_paper
    stem = "motor_off_sweep_tde_off0.5"
    r = subprocess.run([str(BIN / "ulog2csv"), "-m", "vehicle_attitude_groundtruth,actuator_motors", "-o",
                        str(tmp_path), str(out / "ulog" / f"{stem}.ulg")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0 and not r.stderr, r.stderr
    npz, meta, _ = flights[stem]
    col = {n: npz["log"][:, i] for i, n in enumerate(npz["names"])}
    with open(tmp_path / f"{stem}_vehicle_attitude_groundtruth_0.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([int(r["timestamp"]) for r in rows])
    assert np.array_equal(t, np.round(npz["t"] * 1e6).astype(int))
    q = np.array([[float(r[f"q[{i}]"]) for i in range(4)] for r in rows])
    q_npz = np.column_stack([col[f"q_{c}"] for c in "wxyz"])
    assert np.allclose(rotations(q), ned_frd(rotations(q_npz)), atol=1e-6)
    with open(tmp_path / f"{stem}_actuator_motors_0.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert np.allclose([float(r["control[1]"]) for r in rows], col["cmd_F_1"] / meta["model"]["nominal"]["F_max"],
                       rtol=1e-6, atol=1e-7)


def test_sil_writes_no_ulog_unless_asked(tmp_path):
    run_sil(scenarios=("crash_recovery",), controllers=("pid",), out=tmp_path / "r", make_plots=False,
            echo=lambda *a: None)
    assert (tmp_path / "r" / "crash_recovery_pid.npz").exists() and not (tmp_path / "r" / "ulog").exists()
