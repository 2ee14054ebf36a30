"""Scenarios as data files: what a flight is, checked against what is physical.

A scenario file (TOML: the built-in ones in models/scenarios/, a project's in its
``[tool.mbd] scenarios`` folder, which win by name) says where the flight starts, what
the reference is, which gusts, faults, payload events and sensor errors act,
and which metrics window applies. ``mbd.sim.signals`` turns it and a seed
into rows of exogenous inputs per plant tick, so a run is a pure function of
its scenario and seed. Unknown keys and bad values are rejected naming the key.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from mbd.core import libm, paths
from mbd.core.errors import ModelError, shown
from mbd.core.inputfile import read_toml
from mbd.core.paramset import TRUTH, ParamSpace, section
from mbd.models.airframe import n_motors
from mbd.models.common import ACC_RANGE_M_S2, POS_RANGE_M, VEL_RANGE_M_S
from mbd.models.parameters import load_vehicle
from mbd.models.vehicle import vehicle_params, vehicle_table

SCENARIO_DIR = paths.package_dir("mbd.models") / "scenarios"   # the built-in ones (package data)

# Schema: key -> (type, validator description, check)
_NUM = (int, float)

# Bounds that keep a scenario physical and its signals inside what the models accept: positions
# within the controllers' input range and above the ground (z up, the ground at z = 0); forces far
# beyond any gust on a 0.75 kg vehicle (4 F_max = 26 N) but finite; sensor errors far beyond any real
# sensor yet inside the controllers' input ranges (models/common.py).
POS_XY_M, POS_Z_M = 10000.0, 10000.0
FORCE_N = 100.0
NOISE_MAX = {"position": 100.0, "velocity": 10.0, "attitude": 1.0, "gyro": 10.0, "accel": 50.0}
NOISE_UNITS = {"position": "m", "velocity": "m/s", "attitude": "rad", "gyro": "rad/s", "accel": "m/s^2"}
REF_LIMITS = {"pos": POS_RANGE_M, "vel": VEL_RANGE_M_S, "acc": ACC_RANGE_M_S2}
MIN_WINDOW_S = 0.01        # at least a few logged samples (the log runs at 400 Hz)
NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_@.-]{0,63}")
# the paper's experiments (design page section 7), flown by `make sil` (a project's default, unless its
# [tool.mbd] experiments names others)
PAPER_EXPERIMENTS = ("hover_gusts", "crash_recovery", "spiral", "motor_off_sweep")
SIGNAL_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
NAME_ALLOWED = ("1-64 letters, digits and _ @ . -, not starting with . or - "
                "(it names the output files: no path)")


def _vec(n, lo=-math.inf, hi=math.inf, unit=""):
    return ("list", n, lo, hi, unit)


POSITION = ("position",)


SCHEMA: dict[str, Any] = {
    "name": "name", "title": str, "paper_section": str, "duration_s": ("num", 0.02, 3600.0),
    "seed": ("int", 0, 2**32 - 1), "description": str, "plant_overrides": dict,
    "start": {"position_m": POSITION, "yaw_rad": ("num", -math.pi, math.pi)},
    "reference": {"kind": ("enum", ("hold", "spiral", "steps", "circle")),
                  "position_m": POSITION, "yaw_rad": ("num", -math.pi, math.pi),
                  "amplitude_m_per_s": ("num", 0.0, 10.0), "omega_rad_s": ("num", 0.0, 50.0),
                  "radius_m": ("num", 0.0, 1000.0), "height_m": ("num", 0.0, POS_Z_M),
                  "start_s": ("num", 0.0, 3600.0), "ramp_s": ("num", 0.0, 3600.0),
                  "steps": "steps"},
    "gust": {"enabled": bool, "mean_N": _vec(3, -FORCE_N, FORCE_N, "N"),
             "amplitude_N": _vec(3, -FORCE_N, FORCE_N, "N"), "omega_rad_s": ("num", 0.0, 100.0),
             "random_N": ("num", 0.0, FORCE_N), "hold_s": ("num", 0.0005, 100.0)},
    "motor_fault": "faults",
    "payload": "payloads",
    "sensors": {"preset": ("enum", ("none", "gps")), **{g: ("noise", g) for g in NOISE_MAX}},
    "metrics": {"window_s": _vec(2, 0.0, 3600.0, "s"), "fault_metrics": bool, "track_loss_m": ("num", 0.01, 1000.0),
                "settle_pos_m": ("num", 0.001, 100.0), "settle_vel_m_s": ("num", 0.001, 100.0)},
    "sweep": {"motor_off_s": "numlist"},
    # what is written of the flight (mbd.app.writers.npz.LogSpec); rate and names are checked against the loop's log
    "log": {"rate_hz": ("num", 0.001, 400.0), "signals": "names"},
}


def noise_keys(group: str) -> dict:
    top, unit = NOISE_MAX[group], NOISE_UNITS[group]
    return {"std": _vec(3, 0.0, top, unit), "offset": _vec(3, -top, top, unit), "hold_s": ("num", 0.0005, 10.0),
            "tau_s": ("num", 0.0, 100.0)}


# a motor fault: the motors stop (their thrust stuck at ``fraction`` of F_max, 0 by default) from start_s for
# duration_s;
# with ``detect_s`` the allocator is told (motor_ok_<i> = 0, as PX4's failure detector tells its allocator)
# that long after the start, for as long as the fault lasts
FAULT_KEYS = {"start_s": ("num", 0.0, 3600.0), "duration_s": ("num", 0.0, 3600.0), "motors": "motors",
              "fraction": ("num", 0.0, 1.0), "detect_s": ("num", 0.0, 3600.0)}
PAYLOAD_KEYS = {"time_s": ("num", 0.0, 3600.0), "mass_kg": ("num", -50.0, 50.0)}
STEP_KEYS = {"time_s": ("num", 0.0, 3600.0), "position_m": POSITION, "yaw_rad": ("num", -math.pi, math.pi)}
# keys every entry of an array of tables must have
REQUIRED = {"faults": ("start_s", "duration_s", "motors"), "payloads": ("time_s", "mass_kg"), "steps": ("time_s",)}

# GPS-like errors of the paper's HIL (its Sec. 4.1: "noise and offsets ... GPS"):
# std, constant offset, sample-and-hold interval (the sensor's rate) and the
# correlation time of a first-order Gauss-Markov process (0: white).
# GPS position and velocity at 10 Hz, correlated like a receiver's output;
# attitude estimate at 250 Hz; gyro and accelerometer white at 2 kHz.
GPS_PRESET = {
    "position": {"std": [0.05, 0.05, 0.08], "offset": [0.02, -0.02, 0.03], "hold_s": 0.1, "tau_s": 1.0},
    "velocity": {"std": [0.05, 0.05, 0.05], "offset": [0.0, 0.0, 0.0], "hold_s": 0.1, "tau_s": 0.2},
    "attitude": {"std": [0.002, 0.002, 0.005], "offset": [0.0, 0.0, 0.0], "hold_s": 0.004, "tau_s": 0.0},
    "gyro": {"std": [0.005, 0.005, 0.005], "offset": [0.0, 0.0, 0.0], "hold_s": 0.0005, "tau_s": 0.0},
    "accel": {"std": [0.05, 0.05, 0.05], "offset": [0.0, 0.0, 0.0], "hold_s": 0.0005, "tau_s": 0.0},
}
NOISE_GROUPS = {"position": ("noise_pos_x", "noise_pos_y", "noise_pos_z"),
                "velocity": ("noise_vel_x", "noise_vel_y", "noise_vel_z"),
                "attitude": ("noise_att_x", "noise_att_y", "noise_att_z"),
                "gyro": ("noise_gyro_x", "noise_gyro_y", "noise_gyro_z"),
                "accel": ("noise_acc_x", "noise_acc_y", "noise_acc_z")}


def _bad(where, msg):
    raise ModelError(f"{where}: {msg}")


def _finite(v) -> bool:
    """A real number (no bool) that is finite; a TOML integer too large for a float is not."""
    if isinstance(v, bool) or not isinstance(v, _NUM):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _check_value(where: str, spec, val):
    if spec is str:
        if not isinstance(val, str):
            _bad(where, f"must be a string, got {val!r}")
    elif spec == "name":
        if not isinstance(val, str) or not NAME_RE.fullmatch(val):
            _bad(where, f"= {val!r}; allowed: {NAME_ALLOWED}")
    elif spec is bool:
        if not isinstance(val, bool):
            _bad(where, f"must be true or false, got {val!r}")
    elif spec is dict:
        if not isinstance(val, dict):
            _bad(where, "must be a table")
        for k, v in val.items():
            if not _finite(v):
                _bad(f"{where}.{shown(k)}", f"must be a finite number, got {v!r}")
    elif isinstance(spec, dict):
        if not isinstance(val, dict):
            _bad(where, f"must be a table with keys {', '.join(sorted(spec))}")
        for k, v in val.items():
            if k not in spec:
                _bad(f"{where}.{shown(k)}", f"unknown key (allowed: {', '.join(sorted(spec))})")
            _check_value(f"{where}.{k}", spec[k], v)
    elif spec in ("faults", "payloads", "steps"):
        keys = {"faults": FAULT_KEYS, "payloads": PAYLOAD_KEYS, "steps": STEP_KEYS}[spec]
        if not isinstance(val, list) or not all(isinstance(e, dict) for e in val):
            _bad(where, "must be an array of tables ([[...]])")
        for i, e in enumerate(val):
            _check_value(f"{where}[{i}]", keys, e)
            for req in REQUIRED[spec]:
                if req not in e:
                    _bad(f"{where}[{i}]", f"missing key '{req}' (needed: {', '.join(REQUIRED[spec])})")
    elif isinstance(spec, tuple) and spec[0] == "noise":
        _check_value(where, noise_keys(spec[1]), val)
    elif spec == "motors":
        n = n_motors()
        if val != "all" and (not isinstance(val, list) or not val or not all(
                isinstance(m, int) and not isinstance(m, bool) and 1 <= m <= n for m in val)):
            _bad(where, f"must be \"all\" or a non-empty list of motor numbers 1..{n} (the airframe's), got {val!r}")
    elif spec == "names":
        if not isinstance(val, list) or not val or not all(isinstance(v, str) and SIGNAL_RE.fullmatch(v) for v in val):
            _bad(where, f"must be a non-empty list of signal names (letters, digits, _), got {val!r}")
    elif spec == "numlist":
        if not isinstance(val, list) or not val or not all(_finite(v) and 0 <= v <= 100 for v in val):
            _bad(where, f"must be a non-empty list of numbers in 0 .. 100, got {val!r}")
    elif spec == POSITION:
        if not isinstance(val, list) or len(val) != 3 or not all(_finite(v) for v in val):
            _bad(where, f"must be a list of 3 finite numbers [x, y, z] in m, got {val!r}")
        if not (abs(val[0]) <= POS_XY_M and abs(val[1]) <= POS_XY_M and 0.0 <= val[2] <= POS_Z_M):
            below = " (below the ground: z is up, the ground is at z = 0)" if val[2] < 0 else ""
            _bad(where, f"= {val!r}{below}; allowed: |x|, |y| <= {POS_XY_M:g} m and 0 <= z <= {POS_Z_M:g} m")
    elif isinstance(spec, tuple) and spec[0] == "list":
        n, lo, hi, unit = spec[1:]
        if not isinstance(val, list) or len(val) != n or not all(_finite(v) for v in val):
            _bad(where, f"must be a list of {n} finite numbers, got {val!r}")
        if not all(lo <= v <= hi for v in val):
            _bad(where, f"= {val!r}; allowed: each in {lo:g} .. {hi:g} {unit}".rstrip())
    elif isinstance(spec, tuple) and spec[0] in ("num", "int"):
        lo, hi = spec[1], spec[2]
        ok_type = (isinstance(val, int) if spec[0] == "int" else isinstance(val, _NUM)) and not isinstance(val, bool)
        if not ok_type or not (isinstance(val, int) or _finite(val)) or not lo <= val <= hi:
            _bad(where, f"= {val!r}; allowed: {'an integer' if spec[0] == 'int' else 'a number'} in {lo} .. {hi}")
    elif isinstance(spec, tuple) and spec[0] == "enum":
        if not isinstance(val, str) or val not in spec[1]:
            _bad(where, f"= {val!r}; allowed: {', '.join(spec[1])}")
    else:  # pragma: no cover - schema error
        raise AssertionError(spec)


@dataclass
class Scenario:
    name: str
    title: str
    data: dict
    path: Path | None = None
    duration_s: float = 10.0
    seed: int = 0
    # the truth plant's values of [plant_overrides] by qualified key (truth.<p>), parsed and checked once
    # at load (parse_scenario); a flight's values take them over the run's (mbd.sim.values)
    plant_overrides: dict[str, float] = field(default_factory=dict)

    def __post_init__(self):
        if self.data.get("plant_overrides") and not self.plant_overrides:
            raise ValueError(f"scenario '{self.name}': made without its parsed plant_overrides (use parse_scenario "
                             f"or dataclasses.replace of a loaded scenario)")

    def get(self, section: str, key: str, default=None):
        return self.data.get(section, {}).get(key, default)

    @property
    def start_position(self) -> tuple[float, float, float]:
        return tuple(self.get("start", "position_m", [0.0, 0.0, 1.0]))

    @property
    def start_yaw(self) -> float:
        return float(self.get("start", "yaw_rad", 0.0))

    @property
    def faults(self) -> list[dict]:
        return list(self.data.get("motor_fault", []))

    @property
    def sweep_values(self) -> list[float] | None:
        v = self.get("sweep", "motor_off_s")
        return list(v) if v else None

    def with_fault_duration(self, off_s: float) -> "Scenario":
        data = {k: v for k, v in self.data.items() if k != "sweep"}
        if not self.faults:
            raise ModelError(f"scenario '{self.name}': a sweep needs a [[motor_fault]] to vary")
        data["motor_fault"] = [dict(self.faults[0], duration_s=float(off_s))] + self.faults[1:]
        return replace(self, name=f"{self.name}@{off_s:g}s", data=data)


def parse_scenario(data: dict, where: str, truth_m: float | None = None) -> Scenario:
    """A checked scenario, or ModelError naming ``where``, the key and what is allowed. ``truth_m``: the
    vehicle's mass the payload changes act on (default: the vehicle file's with the plant overrides)."""
    if not isinstance(data, dict):
        _bad(where, "must be a table of scenario keys")
    for k in data:
        if k not in SCHEMA:
            _bad(f"{where}: '{shown(k)}'", f"unknown key (allowed: {', '.join(sorted(SCHEMA))})")
    for req in ("name", "duration_s"):
        if req not in data:
            _bad(where, f"missing key '{req}'")
    for k, v in data.items():
        _check_value(f"{where}: {k}", SCHEMA[k], v)
    if any(f["motors"] == "all" for f in data.get("motor_fault", [])):     # every motor of the airframe
        every = list(range(1, n_motors() + 1))
        data = dict(data, motor_fault=[dict(f, motors=every if f["motors"] == "all" else f["motors"])
                                       for f in data["motor_fault"]])
    truth_space = ParamSpace.of(vehicle_params(), (), ())
    overrides = {f"{TRUTH}.{k}": truth_space.parse(f"{TRUTH}.{k}", v, f"{where}: plant_overrides")
                 for k, v in data.get("plant_overrides", {}).items()}     # checked: known key, unit range
    sc = Scenario(data["name"], data.get("title", data["name"]), data, None,
                  float(data["duration_s"]), int(data.get("seed", 0)), overrides)
    _check_setup(sc, where, truth_m)
    return sc


def _check_setup(sc: Scenario, where: str, truth_m: float | None = None) -> None:
    """What the schema cannot see: events inside the flight, a metrics window that holds samples, a
    sweep with a fault to vary, a reference the controllers accept, a positive total mass at every
    instant."""
    data, T = sc.data, sc.duration_s
    ref = data.get("reference", {})
    if ref.get("kind") == "steps" and not ref.get("steps"):
        _bad(f"{where}: reference", "kind 'steps' needs [[reference.steps]]")
    events = [(f"motor_fault[{i}].start_s", f["start_s"]) for i, f in enumerate(data.get("motor_fault", []))]
    events += [(f"payload[{i}].time_s", e["time_s"]) for i, e in enumerate(data.get("payload", []))]
    events += [(f"reference.steps[{i}].time_s", e["time_s"]) for i, e in enumerate(ref.get("steps", []))]
    if ref.get("kind") in ("spiral", "circle") and "start_s" in ref:
        events.append(("reference.start_s", ref["start_s"]))
    for key, t in events:
        if t >= T:
            _bad(f"{where}: {key}", f"= {t!r} is not inside the flight (allowed: 0 <= t < duration_s = {T:g} s)")
    if "window_s" in data.get("metrics", {}):
        lo, hi = data["metrics"]["window_s"]
        if not (0.0 <= lo and lo + MIN_WINDOW_S <= hi <= T):
            _bad(f"{where}: metrics.window_s",
                 f"= {[lo, hi]!r} is not a window of the flight (allowed: 0 <= start, "
                 f"start + {MIN_WINDOW_S:g} s <= end <= duration_s = {T:g} s)")
    if "sweep" in data and not sc.faults:
        _bad(f"{where}: sweep", "a sweep varies the first [[motor_fault]]'s duration_s: add a [[motor_fault]]")
    _check_reference(sc, where)
    check_mass(sc, truth_values(sc)["m"] if truth_m is None else truth_m, where)


def _check_reference(sc: Scenario, where: str) -> None:
    """The reference stays inside the controllers' input ranges over the whole flight (sampled at 100 Hz,
    with the flight's last instant)."""
    if sc.data.get("reference", {}).get("kind", "hold") not in ("spiral", "circle"):
        return
    t = np.append(np.arange(0.0, sc.duration_s, 0.01), sc.duration_s)
    r = reference(sc, t)
    kind = sc.data["reference"]["kind"]
    for key, unit, what in (("pos", "m", "position"), ("vel", "m/s", "speed"), ("acc", "m/s^2", "acceleration")):
        peak, lim = float(np.max(np.abs(r[key]))), REF_LIMITS[key]
        if not peak <= lim:
            _bad(f"{where}: reference", f"the {kind} reaches a {what} of {peak:.3g} {unit} within the flight "
                                        f"(allowed: at most {lim:g} {unit}, the controllers' input range)")


@paths.per_project
def _vehicle() -> tuple:
    return tuple(sorted(load_vehicle().items()))


def truth_values(sc: Scenario) -> dict[str, float]:
    """The truth plant of ``sc`` by plain name: the vehicle file with the scenario's ``plant_overrides``."""
    return dict(_vehicle()) | section(sc.plant_overrides, TRUTH)


def check_mass(sc: Scenario, m_kg: float, where: str) -> None:
    """The vehicle's mass plus every payload change so far stays within the mass the plant allows."""
    prm = vehicle_table()["m"]
    total = m_kg
    for i, e in sorted(enumerate(sc.data.get("payload", [])), key=lambda ie: ie[1]["time_s"]):
        total += e["mass_kg"]
        if not prm.lo <= total <= prm.hi:
            _bad(f"{where}: payload[{i}].mass_kg", f"= {e['mass_kg']!r} makes the total mass {total:g} kg at "
                                                   f"t = {e['time_s']:g} s (vehicle {m_kg:g} kg; allowed: a total "
                                                   f"of {prm.lo:g} .. {prm.hi:g} kg)")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A scenario by name (the project's scenarios folder, then the built-in models/scenarios/) or by the
    path of a .toml file."""
    text = str(name_or_path)
    files = scenario_files()
    known = sorted(files)
    path = files[text] if text in files else Path(text)
    if text not in known and (not path.suffix or not path.exists()):
        raise ModelError(f"scenario '{shown(text)}' not found (known: {', '.join(known)}; "
                         f"or the path of a .toml file)")
    sc = parse_scenario(read_toml(path), str(path))
    sc.path = path
    return sc


def load_scenarios(names) -> list[Scenario]:
    """Every scenario of a run, checked up front; two with one ``name`` would write the same outputs."""
    out, seen = [], {}
    for n in names:
        sc = load_scenario(n)
        if sc.name in seen:
            raise ModelError(f"{n}: scenario name '{sc.name}' is also the name of {seen[sc.name]} "
                             f"(each scenario of a run needs its own name: it names the output files)")
        seen[sc.name] = n
        out.append(sc)
    return out


def scenario_files() -> dict[str, Path]:
    """Every scenario file by name: the built-in ones, then the project's (which win by name)."""
    folders = [SCENARIO_DIR] + ([paths.project().scenarios] if paths.project().scenarios else [])
    return {p.stem: p for d in folders for p in sorted(d.glob("*.toml"))}


def list_scenarios() -> list[str]:
    return sorted(scenario_files())


def experiments() -> tuple[str, ...]:
    """What `mbd sil` flies by default: the project's ``[tool.mbd] experiments``, else the paper's."""
    return paths.project().experiments or PAPER_EXPERIMENTS


# --- signals ---------------------------------------------------------------
def reference(sc: Scenario, t: np.ndarray) -> dict[str, np.ndarray]:
    """Reference position, velocity, acceleration and yaw at times t."""
    ref = sc.data.get("reference", {"kind": "hold"})
    kind = ref.get("kind", "hold")
    n = t.size
    p = np.zeros((n, 3)); v = np.zeros((n, 3)); a = np.zeros((n, 3))
    psi = np.full(n, float(ref.get("yaw_rad", 0.0)))
    base = np.asarray(ref.get("position_m", sc.start_position), dtype=float)
    p[:] = base
    if kind == "spiral":
        A, w = float(ref.get("amplitude_m_per_s", 0.04)), float(ref.get("omega_rad_s", 0.8 * math.pi))
        ts = np.maximum(t - float(ref.get("start_s", 0.0)), 0.0)
        on = (t >= float(ref.get("start_s", 0.0))).astype(float)
        c, s = libm.cos(w * ts), libm.sin(w * ts)
        p[:, 0] = base[0] + A * ts * c
        p[:, 1] = base[1] + A * ts * s
        v[:, 0] = on * (A * c - A * ts * w * s)
        v[:, 1] = on * (A * s + A * ts * w * c)
        a[:, 0] = on * (-2 * A * w * s - A * ts * w * w * c)
        a[:, 1] = on * (2 * A * w * c - A * ts * w * w * s)
        if "height_m" in ref:
            p[:, 2] = float(ref["height_m"])
    elif kind == "circle":
        # angular speed ramps linearly from 0 to omega over ramp_s, so the
        # reference starts at rest and its acceleration stays bounded
        r, w = float(ref.get("radius_m", 1.0)), float(ref.get("omega_rad_s", 1.0))
        ramp = float(ref.get("ramp_s", 0.0))
        ts = np.maximum(t - float(ref.get("start_s", 0.0)), 0.0)
        if ramp > 0:
            ph = np.where(ts < ramp, w * ts * ts / (2 * ramp), w * (ts - ramp / 2))
            phd = np.where(ts < ramp, w * ts / ramp, w)
            phdd = np.where(ts < ramp, w / ramp, 0.0) * (t >= float(ref.get("start_s", 0.0)))
        else:
            ph, phd, phdd = w * ts, np.full_like(ts, w) * (t >= float(ref.get("start_s", 0.0))), np.zeros_like(ts)
        c, s = libm.cos(ph), libm.sin(ph)
        p[:, 0] = base[0] + r * (c - 1)
        p[:, 1] = base[1] + r * s
        v[:, 0] = -r * phd * s
        v[:, 1] = r * phd * c
        a[:, 0] = -r * phdd * s - r * phd * phd * c
        a[:, 1] = r * phdd * c - r * phd * phd * s
    elif kind == "steps":
        for st in sorted(ref["steps"], key=lambda s: s["time_s"]):
            m = t >= st["time_s"]
            if "position_m" in st:
                p[m] = st["position_m"]
            if "yaw_rad" in st:
                psi[m] = st["yaw_rad"]
    return {"pos": p, "vel": v, "acc": a, "psi": psi}

