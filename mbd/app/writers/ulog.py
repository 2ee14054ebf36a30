"""A flight as a ULog file for PX4's tools (pyulog, PlotJuggler, Flight Review).

PX4's topics with PX4's field names and conventions at the border: NED earth
frame, FRD body frame, Hamilton quaternions w-first (body -> earth), time in
microseconds since the start of the flight (t = 0 is timestamp 0), at the rates
the topics have on a vehicle:

==================================== ======= ==================================================
topic                                rate    from (our names; earth ENU z up, body FLU)
==================================== ======= ==================================================
vehicle_local_position               100 Hz  meas_pos_*, meas_vel_*, yaw of meas_q_*: what the law sees
vehicle_local_position_groundtruth   100 Hz  p_*, v_*, q_*: the truth plant
vehicle_local_position_setpoint      100 Hz  the scenario's reference (position, velocity (a law's
                                             velocity set-point vel_sp_* where it has one),
                                             acceleration, yaw), sp_psid, the thrust vector of sp_*
vehicle_attitude                     400 Hz  meas_q_* (the attitude sensor's quaternion)
vehicle_attitude_groundtruth         400 Hz  q_w..q_z
vehicle_attitude_setpoint            100 Hz  sp_q_*, sp_thrust, sp_psid (NaN where a law has none)
vehicle_angular_velocity             400 Hz  meas_gyro_* (the law's rate feedback)
vehicle_angular_velocity_groundtruth 400 Hz  w_*
vehicle_rates_setpoint               400 Hz  rate_sp_* (where a law outputs them)
actuator_motors                      400 Hz  cmd_F_i / nominal.F_max, PX4's motor order of the airframe
sensor_combined                      400 Hz  meas_gyro_*, meas_acc_* (specific force)
mbd_<block>                          400 Hz  every output of each controller block, in the
                                             model's own names, units and frames
mbd_truth                            400 Hz  F_1..F_N: the truth plant's motor thrusts [N]
==================================== ======= ==================================================

Position-level topics at 100 Hz as EKF2 and the multicopter position controller
publish them on a vehicle; attitude-level topics and the IMU at the 400 Hz of our
attitude loop and log. Every value is a float32 as in PX4's messages.

Parameters: every value of the flight by its qualified key (``truth.*`` with the
scenario's plant overrides, ``nominal.*``, ``<block>.<gain|limit>`` as float,
``<block>.<switch>`` as int32). Information: ``sys_name``, ``ver_sw`` (git commit,
else the package version), ``ver_sw_release``, ``ver_hw``, and ``mbd_*``: scenario,
controller, variant, plant, backend, seed, switches, the model hashes of the
generated controller and plant that fly this switch set (as in their headers), the
motor order, the frames, and the units of each ``mbd_*`` topic. Logged strings mark
the scenario's motor faults and payload changes.
"""
from __future__ import annotations

import math
import platform
from pathlib import Path

import numpy as np

from mbd.app.writers.runinfo import software_version
from mbd.codegen.generate import committed
from mbd.core import libm, paths
from mbd.core.ulogfile import ULogWriter
from mbd.models.airframe import current as current_airframe
from mbd.models.controllers import CONTROLLERS, motor_commands
from mbd.models.parameters import space
from mbd.sim.result import SimResult
from mbd.sim.scenario import Scenario, load_scenario, reference
from mbd.sim.views import setpoint_quaternion

POSITION_RATE_HZ = 100.0
ATTITUDE_RATE_HZ = 400.0
SYS_NAME = "mbd-multirotor"
FRAMES_NOTE = ("PX4 topics: earth NED, body FRD, quaternions Hamilton w-first body->earth, time [us] from the "
               "flight's start; mbd_* topics: the model's own names and units, earth ENU (z up), body FLU")


# --- frames ------------------------------------------------------------------
def ned(v: np.ndarray) -> np.ndarray:
    """Earth ENU (n, 3) -> NED: (y, x, -z)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def frd(v: np.ndarray) -> np.ndarray:
    """Body FLU (n, 3) -> FRD: (x, -y, -z)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


def quat_ned_frd(q: np.ndarray) -> np.ndarray:
    """Hamilton quaternions (n, 4) w-first, body FLU -> earth ENU, to body FRD -> earth NED.

    q_ned_frd = q(ENU->NED) * q_enu_flu * q(FLU->FRD) with q(ENU->NED) = (0, 1, 1, 0)/sqrt 2 (half a turn
    about the north-east diagonal) and q(FLU->FRD) = (0, 1, 0, 0) (half a turn about x), up to the sign."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = (q[..., i] for i in range(4))
    return np.stack([w + z, x + y, x - y, w - z], axis=-1) / math.sqrt(2.0)


def quat_zyx(phi, theta, psi) -> np.ndarray:
    """Unit quaternions (n, 4) w-first of ZYX Euler angles: q = qz(psi) qy(theta) qx(phi)."""
    cr, sr = libm.cos(np.asarray(phi) / 2), libm.sin(np.asarray(phi) / 2)
    cp, sp = libm.cos(np.asarray(theta) / 2), libm.sin(np.asarray(theta) / 2)
    cy, sy = libm.cos(np.asarray(psi) / 2), libm.sin(np.asarray(psi) / 2)
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v (n, 3) in the body frame of q (n, 4) expressed in the earth frame: R(q) v."""
    w, x, y, z = (q[..., i] for i in range(4))
    u = np.stack([x, y, z], axis=-1)
    t = 2.0 * np.cross(u, v)
    return v + w[..., None] * t + np.cross(u, t)


def yaw_of(q: np.ndarray) -> np.ndarray:
    """ZYX yaw of quaternions (n, 4) w-first [rad]."""
    w, x, y, z = (q[..., i] for i in range(4))
    return libm.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def px4_motor_order() -> list[int]:
    """Our motor number (1-based) for each of PX4's motors 1..N of the airframe (its ``px4_order``: for the
    quad X, PX4 numbers front right, rear left, front left, rear right)."""
    return list(current_airframe().px4_order)


# --- software and model identity ---------------------------------------------
@paths.per_project
def _description():
    """The project's tree's description (generated/description.json), or None where there is none."""
    if not (paths.generated() / "description.json").exists():
        return None
    return committed().desc


def model_hashes(controller: str, plant: str, switches: tuple) -> tuple[str, str] | None:
    """Model hashes of the generated controller with this switch set and of the plant, as their headers
    state them: from the description of the committed tree (generated/description.json); None when it
    holds no model of this switch set (the literal laws, a study's switches) or there is no tree."""
    desc = _description()
    if desc is None:
        return None
    ctrl = desc.controller_with(controller, dict(switches))
    return None if ctrl is None else (ctrl.model_hash, desc.plant(plant).model_hash)


# --- the flight as topics ------------------------------------------------------
def _cols(res: SimResult, names) -> np.ndarray:
    return np.column_stack([res[n] for n in names])


def _f32(a) -> tuple[str, np.ndarray]:
    return "float", np.asarray(a, dtype=np.float32)


def _flag(n: int, value: bool = True) -> tuple[str, np.ndarray]:
    return "bool", np.full(n, 1 if value else 0, dtype=np.uint8)


def _every(res: SimResult, rate_hz: float) -> int:
    dt = float(res.t[1] - res.t[0]) if res.t.size > 1 else 1.0 / ATTITUDE_RATE_HZ
    return max(1, int(round(1.0 / (rate_hz * dt))))


@paths.per_project
def _law_outputs(controller: str) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """(block, its output names) of each block of the controller, in run order."""
    return tuple((b.name, tuple(s.name for s in b.outputs)) for b in CONTROLLERS[controller].blocks())


def _switch_indices(controller: str, switches: dict) -> tuple:
    sp = space(controller)
    return tuple(sorted((k, int(sp.parse(k, v, "switches"))) for k, v in switches.items()))


def flight_ulog(res: SimResult, sc: Scenario | None = None, values: dict | None = None) -> ULogWriter:
    """The flight ``res`` as a ULogWriter; ``sc`` for the reference (else loaded by the flight's scenario
    name), ``values`` the flight's qualified values for the parameters (else the truth and nominal model
    recorded in its meta)."""
    meta = res.meta
    if sc is None:
        try:
            sc = load_scenario(meta["scenario"])
        except Exception:   # a scenario file not at hand: no reference
            sc = None
    w = ULogWriter()
    _information(w, meta)
    _parameters(w, meta, values)
    if sc is not None:
        _events(w, meta, sc)
    t = _Times(res)
    f_max = float(meta.get("model", {}).get("nominal", {}).get("F_max", np.nan))
    thrust_body = _position_topics(w, res, sc, t, f_max)
    _attitude_topics(w, res, t, thrust_body)
    _motor_topics(w, res, t, f_max)
    _law_topics(w, res, t, meta.get("controller", ""))
    return w


def _information(w: ULogWriter, meta: dict) -> None:
    """Who wrote the log and what flew: software, scenario, controller, seed, switches, model hashes, frames."""
    ctrl = meta.get("controller", "")
    ver, commit, release = software_version()
    w.info("sys_name", SYS_NAME)
    w.info("ver_sw", commit)
    w.info("ver_sw_release", release, "uint32_t")
    w.info("ver_hw", "MBD_SIL")
    w.info("sys_os_name", platform.system())
    w.info("sys_toolchain", "CasADi")
    w.info("mbd_version", ver)
    for key in ("scenario", "controller", "variant", "plant", "backend"):
        if key in meta:
            w.info(f"mbd_{key}", str(meta[key]))
    if ctrl in CONTROLLERS:
        w.info("mbd_controller_label", CONTROLLERS[ctrl].label)
    if meta.get("seed") is not None:
        w.info("mbd_seed", int(meta["seed"]))
    switches = meta.get("switches", {})
    if switches:
        w.info("mbd_switches", ",".join(f"{k}={v}" for k, v in sorted(switches.items())))
    hashes = (model_hashes(ctrl, meta["plant"], _switch_indices(ctrl, switches))
              if ctrl in CONTROLLERS and meta.get("plant") else None)
    if hashes is not None:
        w.info("mbd_model_hash", hashes[0])
        w.info("mbd_plant_hash", hashes[1])
    order = px4_motor_order()
    af = current_airframe()
    w.info("mbd_motor_map", f"actuator_motors.control[0..{len(order) - 1}] = " + ", ".join(f"cmd_F_{i}" for i in order)
           + f" / nominal.F_max (PX4's motor order of the airframe {af.name})")
    w.info("mbd_frames", FRAMES_NOTE)


def _parameters(w: ULogWriter, meta: dict, values: dict | None) -> None:
    """Every value of the flight by its qualified key (switches as int32); without ``values`` the truth
    and nominal model recorded in the meta."""
    ctrl = meta.get("controller", "")
    if values is None:
        model = meta.get("model", {})
        values = {f"{sec}.{k}": v for sec in ("truth", "nominal") for k, v in model.get(sec, {}).items()}
    table = space(ctrl).table if ctrl in CONTROLLERS else {}
    for k, v in values.items():
        if k in table and table[k].kind == "switch":
            w.param(k, int(v))
        else:
            w.param(k, float(v))


def _events(w: ULogWriter, meta: dict, sc: Scenario) -> None:
    """Logged strings: the flight, the scenario's motor faults and payload changes."""
    w.log(0, f"mbd: {meta.get('scenario')} flown by {meta.get('controller', '')} ({meta.get('variant', '')}, "
             f"{meta.get('plant', '')} plant, seed {meta.get('seed')})")
    for f in sc.faults:
        mot = ", ".join(str(m) for m in f["motors"])
        w.log(int(round(f["start_s"] * 1e6)), f"motor(s) {mot} off for {f['duration_s']:g} s", "warning")
        w.log(int(round((f["start_s"] + f["duration_s"]) * 1e6)), f"motor(s) {mot} back on", "info")
    for ev in sc.data.get("payload", []):
        w.log(int(round(ev["time_s"] * 1e6)), f"payload {ev['mass_kg']:+g} kg", "notice")


class _Times:
    """The log's timestamps [us], every sample and thinned to the position and attitude rates."""

    def __init__(self, res: SimResult):
        self.us = np.round(res.t * 1e6).astype(np.uint64)
        self.n = self.us.size
        self.ip = slice(None, None, _every(res, POSITION_RATE_HZ))
        self.ia = slice(None, None, _every(res, ATTITUDE_RATE_HZ))
        self.tp, self.ta = self.us[self.ip], self.us[self.ia]
        self.np, self.na = self.tp.size, self.ta.size


def _yaw_rate_sp(res: SimResult) -> np.ndarray:
    """The law's yaw-rate set-point ``sp_psid`` [rad/s], NaN (PX4's "not set") for a law without one."""
    return res["sp_psid"] if res.has("sp_psid") else np.full(res.t.size, np.nan)


def _local_position(t: _Times, pos, vel, yaw) -> dict:
    ip, n = t.ip, t.np
    p, v = ned(pos)[ip], ned(vel)[ip]
    return {"timestamp_sample": ("uint64_t", t.tp), "x": _f32(p[:, 0]), "y": _f32(p[:, 1]), "z": _f32(p[:, 2]),
            "vx": _f32(v[:, 0]), "vy": _f32(v[:, 1]), "vz": _f32(v[:, 2]), "z_deriv": _f32(v[:, 2]),
            "heading": _f32(yaw[ip]), "dist_bottom": _f32(pos[ip, 2]), "xy_valid": _flag(n),
            "z_valid": _flag(n), "v_xy_valid": _flag(n), "v_z_valid": _flag(n),
            "heading_good_for_control": _flag(n), "dist_bottom_valid": _flag(n),
            "xy_global": _flag(n, False), "z_global": _flag(n, False)}


def _position_topics(w: ULogWriter, res: SimResult, sc: Scenario | None, t: _Times, f_max: float) -> np.ndarray:
    """Local position (the law's view and the truth) and its set-point; returns the thrust set-point in
    the body frame (FRD, normalised), which the attitude topics share."""
    q_true = quat_ned_frd(_cols(res, ("q_w", "q_x", "q_y", "q_z")))
    q_meas = quat_ned_frd(_cols(res, ("meas_q_w", "meas_q_x", "meas_q_y", "meas_q_z")))   # the sensor's own
    w.topic("vehicle_local_position", t.tp, _local_position(
        t, _cols(res, ("meas_pos_x", "meas_pos_y", "meas_pos_z")),
        _cols(res, ("meas_vel_x", "meas_vel_y", "meas_vel_z")), yaw_of(q_meas)))
    w.topic("vehicle_local_position_groundtruth", t.tp, _local_position(
        t, _cols(res, ("p_x", "p_y", "p_z")), _cols(res, ("v_x", "v_y", "v_z")), yaw_of(q_true)))
    n, ip = t.n, t.ip
    q_sp = quat_ned_frd(setpoint_quaternion(res))
    thrust_n = res["sp_thrust"] / (len(motor_commands()) * f_max)
    thrust_body = np.column_stack([np.zeros(n), np.zeros(n), -thrust_n])
    if sc is not None:
        ref = reference(sc, res.t)
        ref_pos, ref_vel, ref_acc = ned(ref["pos"]), ned(ref["vel"]), ned(ref["acc"])
        ref_yaw = yaw_of(quat_ned_frd(quat_zyx(np.zeros(n), np.zeros(n), ref["psi"])))
    else:
        ref_pos = ref_vel = ref_acc = np.full((n, 3), np.nan)
        ref_yaw = np.full(n, np.nan)
    if res.has("vel_sp_x"):
        ref_vel = ned(_cols(res, ("vel_sp_x", "vel_sp_y", "vel_sp_z")))
    w.topic("vehicle_local_position_setpoint", t.tp, {
        "x": _f32(ref_pos[ip, 0]), "y": _f32(ref_pos[ip, 1]), "z": _f32(ref_pos[ip, 2]), "yaw": _f32(ref_yaw[ip]),
        "yawspeed": _f32(-_yaw_rate_sp(res)[ip]), "vx": _f32(ref_vel[ip, 0]), "vy": _f32(ref_vel[ip, 1]),
        "vz": _f32(ref_vel[ip, 2]), "acceleration": _f32(ref_acc[ip]), "jerk": _f32(np.full((t.np, 3), np.nan)),
        "thrust": _f32(quat_rotate(q_sp, thrust_body)[ip])})
    return thrust_body


def _attitude(t: _Times, q) -> dict:
    return {"timestamp_sample": ("uint64_t", t.ta), "q": _f32(q[t.ia]), "delta_q_reset": _f32(np.zeros((t.na, 4))),
            "quat_reset_counter": ("uint8_t", np.zeros(t.na))}


def _angular_velocity(t: _Times, rates) -> dict:
    r = frd(rates)[t.ia]
    dt_a = 1.0 / ATTITUDE_RATE_HZ
    return {"timestamp_sample": ("uint64_t", t.ta), "xyz": _f32(r),
            "xyz_derivative": _f32(np.gradient(r, dt_a, axis=0) if t.na > 1 else np.zeros_like(r))}


def _attitude_topics(w: ULogWriter, res: SimResult, t: _Times, thrust_body: np.ndarray) -> None:
    """Attitude (sensor and truth) and its set-point, angular velocity (gyro and truth), rate set-points."""
    q_true = quat_ned_frd(_cols(res, ("q_w", "q_x", "q_y", "q_z")))
    q_meas = quat_ned_frd(_cols(res, ("meas_q_w", "meas_q_x", "meas_q_y", "meas_q_z")))
    q_sp = quat_ned_frd(setpoint_quaternion(res))
    ip = t.ip
    w.topic("vehicle_attitude", t.ta, _attitude(t, q_meas))
    w.topic("vehicle_attitude_groundtruth", t.ta, _attitude(t, q_true))
    w.topic("vehicle_attitude_setpoint", t.tp, {
        "yaw_sp_move_rate": _f32(-_yaw_rate_sp(res)[ip]), "q_d": _f32(q_sp[ip]), "thrust_body": _f32(thrust_body[ip]),
        "reset_integral": _flag(t.np, False), "fw_control_yaw_wheel": _flag(t.np, False)})
    w.topic("vehicle_angular_velocity", t.ta, _angular_velocity(t, _cols(res, ("meas_gyro_x", "meas_gyro_y",
                                                                                 "meas_gyro_z"))))
    w.topic("vehicle_angular_velocity_groundtruth", t.ta, _angular_velocity(t, _cols(res, ("w_x", "w_y", "w_z"))))
    if res.has("rate_sp_x"):
        rs = frd(_cols(res, ("rate_sp_x", "rate_sp_y", "rate_sp_z")))[t.ia]
        w.topic("vehicle_rates_setpoint", t.ta, {"roll": _f32(rs[:, 0]), "pitch": _f32(rs[:, 1]),
                                                 "yaw": _f32(rs[:, 2]), "thrust_body": _f32(thrust_body[t.ia]),
                                                 "reset_integral": _flag(t.na, False)})


def _motor_topics(w: ULogWriter, res: SimResult, t: _Times, f_max: float) -> None:
    """The motor commands in PX4's motor order of the airframe (normalised by nominal.F_max) and the IMU."""
    ia, na = t.ia, t.na
    control = np.full((na, 12), np.nan)
    for j, mot in enumerate(px4_motor_order()):
        control[:, j] = res[f"cmd_F_{mot}"][ia] / f_max
    w.topic("actuator_motors", t.ta, {"timestamp_sample": ("uint64_t", t.ta),
                                      "reversible_flags": ("uint16_t", np.zeros(na)), "control": _f32(control)})
    dt_us = np.full(na, int(round(1e6 / ATTITUDE_RATE_HZ)), dtype=np.uint32)
    gyro = frd(_cols(res, ("meas_gyro_x", "meas_gyro_y", "meas_gyro_z")))
    w.topic("sensor_combined", t.ta, {
        "gyro_rad": _f32(gyro[ia]), "gyro_integral_dt": ("uint32_t", dt_us),
        "accelerometer_timestamp_relative": ("int32_t", np.zeros(na)),
        "accelerometer_m_s2": _f32(frd(_cols(res, ("meas_acc_x", "meas_acc_y", "meas_acc_z")))[ia]),
        "accelerometer_integral_dt": ("uint32_t", dt_us), "accelerometer_clipping": ("uint8_t", np.zeros(na)),
        "gyro_clipping": ("uint8_t", np.zeros(na)), "accel_calibration_count": ("uint8_t", np.zeros(na)),
        "gyro_calibration_count": ("uint8_t", np.zeros(na))})


def _law_topics(w: ULogWriter, res: SimResult, t: _Times, ctrl: str) -> None:
    """The law's own signals and the truth plant's motors, in the model's names, units and frames."""
    units = dict(zip(res.names, res.units))
    groups = [(f"mbd_{b}", list(outs)) for b, outs in _law_outputs(ctrl)] if ctrl in CONTROLLERS else []
    groups.append(("mbd_truth", [f"F_{i + 1}" for i in range(len(motor_commands()))]))
    for topic, names in groups:
        names = [nm for nm in names if res.has(nm)]
        if names:
            w.topic(topic, t.us, {nm: _f32(res[nm]) for nm in names})
            w.info(f"mbd_units_{topic}", ";".join(f"{nm}:{units[nm]}" for nm in names))


def write_flight_ulog(path: Path, res: SimResult, sc: Scenario | None = None, values: dict | None = None) -> Path:
    """Write the flight as ``path`` (.ulg), atomically."""
    return flight_ulog(res, sc, values).write(Path(path))

