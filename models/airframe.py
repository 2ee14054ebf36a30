"""Airframes as data: where the rotors are, which way they push and spin (docs/airframes.md).

An airframe file describes its rotors in PX4's control-allocation geometry (``CA_ROTORn_PX/PY/PZ``,
``CA_ROTORn_KM``, the thrust axis), in PX4's body frame (FRD: x forward, y right, z down) so that a
PX4 vehicle's parameters copy over unchanged::

    name = "hexa_x"
    doc = "..."
    px4_order = [1, 2, 3, 4, 5, 6]     # optional: our motor numbers in PX4's output order (ULog)
    [[rotor]]                          # one table per motor, in motor order (motor 1 first)
    px = 0.0                           # position [m], FRD
    py = 0.125
    pz = 0.0
    km = -0.016                        # moment ratio [m]: yaw torque per newton; > 0 spins CCW seen from above
    axis = [0.0, 0.0, -1.0]            # optional: thrust axis, FRD (only the vertical one is modelled)
    f_max_scale = 1.0                  # optional: its thrust limit, a share of the vehicle's F_max (the largest motor's)
    tau_scale = 1.0                    # optional: its time constant, a multiple of the vehicle's tau_motor

The motor count is structure (signals, states, generated C); the geometry is parameters: the truth
plant reads ``truth.rotor_<i>_px ...`` and the laws ``nominal.rotor_<i>_px ...`` (both from the
airframe file unless set), so a controller knows only its nominal geometry. The toolchain works in
FLU (x forward, y left, z up): a rotor at FRD (px, py) is at FLU (px, -py), and its torque per newton
of thrust is ``(-py, -px, -km)`` (roll, pitch, yaw).

The airframe of a run: ``--airframe NAME|FILE`` (sets ``MBD_AIRFRAME`` for the processes a run starts),
else ``MBD_AIRFRAME``, else the vehicle file's ``airframe = "..."``, else quad_x (the paper's).
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from mbd.core import paths
from mbd.core.errors import ModelError, shown
from mbd.core.inputfile import read_toml
from mbd.core.params import Param, physical

ENV = "MBD_AIRFRAME"
SET_KEY = "airframe"              # --set airframe=NAME|FILE, --set airframe.rotor_<i>_<p>=VALUE (mbd.sim.values)
DEFAULT = "quad_x"
MAX_ROTORS = 12                   # PX4's actuator_motors has 12 outputs
PRESETS_DIR = paths.package_dir("mbd.models") / "airframes"
VEHICLE_FILE = paths.package_dir("mbd.models") / "params" / "vehicle.toml"     # the built-in vehicle
VERTICAL = (0.0, 0.0, -1.0)       # FRD: thrust up
KEYS = {"name": "a name (letters, digits, _)", "doc": "a one-line description",
        "px4_order": "a list of every motor number once, in PX4's output order", "rotor": "[[rotor]] tables"}
ROTOR_KEYS = {"px": "m", "py": "m", "pz": "m", "km": "m", "axis": "[x, y, z]", "f_max_scale": "1", "tau_scale": "1"}
POS_MAX_M, KM_MAX_M = 5.0, 0.2
F_MAX_SCALE = (0.1, 1.0)          # a motor's limit: at most the vehicle's F_max, which every [0, F_max] check reads
TAU_SCALE = (0.2, 5.0)
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,31}$")


@dataclass(frozen=True)
class Rotor:
    px: float            # FRD position [m]
    py: float
    pz: float
    km: float            # moment ratio [m], PX4's sign (> 0: CCW seen from above)
    f_max_scale: float = 1.0     # its thrust limit / the vehicle's F_max
    tau_scale: float = 1.0       # its time constant / the vehicle's tau_motor


@dataclass(frozen=True)
class Airframe:
    name: str
    doc: str
    rotors: tuple[Rotor, ...]
    px4_order: tuple[int, ...]    # our motor numbers (1-based) in PX4's output order
    source: str                   # the file it was read from

    @property
    def n(self) -> int:
        return len(self.rotors)

    def values(self) -> dict[str, float]:
        """The rotors as parameter values by plain name (``rotor_1_px`` ...)."""
        out = {}
        for i, r in enumerate(self.rotors, 1):
            out.update({f"rotor_{i}_px": r.px, f"rotor_{i}_py": r.py, f"rotor_{i}_pz": r.pz, f"rotor_{i}_km": r.km,
                        f"rotor_{i}_f_max_scale": r.f_max_scale, f"rotor_{i}_tau_scale": r.tau_scale})
        return out


def _num(v, where: str, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise ModelError(f"{where} = {shown(repr(v))}; allowed: a number in [{lo:g}, {hi:g}]")
    return float(v)


def parse(data: dict, source: str) -> Airframe:
    """An airframe from a parsed file; every fault one line naming the file and key."""
    for k in data:
        if k not in KEYS:
            raise ModelError(f"{source}: unknown key '{shown(k)}' (allowed: {', '.join(KEYS)})")
    name = data.get("name")
    if not isinstance(name, str) or not _NAME.match(name):
        raise ModelError(f"{source}: name = {shown(repr(name))}; allowed: {KEYS['name']}, 1-32 characters")
    doc = data.get("doc", "")
    if not isinstance(doc, str):
        raise ModelError(f"{source}: doc = {shown(repr(doc))}; allowed: {KEYS['doc']}")
    rows = data.get("rotor")
    if not isinstance(rows, list) or not 1 <= len(rows) <= MAX_ROTORS or not all(isinstance(r, dict) for r in rows):
        raise ModelError(f"{source}: rotor: allowed: 1 to {MAX_ROTORS} [[rotor]] tables (keys "
                         f"{', '.join(ROTOR_KEYS)})")
    rotors = []
    for i, r in enumerate(rows, 1):
        where = f"{source}: rotor {i}"
        for k in r:
            if k not in ROTOR_KEYS:
                raise ModelError(f"{where}: unknown key '{shown(k)}' (allowed: {', '.join(ROTOR_KEYS)})")
        for k in ("px", "py", "km"):
            if k not in r:
                raise ModelError(f"{where}: {k} missing (allowed keys: {', '.join(ROTOR_KEYS)}; pz, axis, f_max_scale "
                                 f"and tau_scale optional)")
        axis = r.get("axis", list(VERTICAL))
        if not isinstance(axis, list) or [float(a) if isinstance(a, (int, float)) and not isinstance(a, bool)
                                          else None for a in axis] != list(VERTICAL):
            raise ModelError(f"{where}: axis = {shown(repr(axis))}; allowed: [0, 0, -1] (thrust up; tilted rotors "
                             f"are not modelled)")
        rotors.append(Rotor(_num(r["px"], f"{where}: px", -POS_MAX_M, POS_MAX_M),
                            _num(r["py"], f"{where}: py", -POS_MAX_M, POS_MAX_M),
                            _num(r.get("pz", 0.0), f"{where}: pz", -POS_MAX_M, POS_MAX_M),
                            _num(r["km"], f"{where}: km", -KM_MAX_M, KM_MAX_M),
                            _num(r.get("f_max_scale", 1.0), f"{where}: f_max_scale", *F_MAX_SCALE),
                            _num(r.get("tau_scale", 1.0), f"{where}: tau_scale", *TAU_SCALE)))
    n = len(rotors)
    order = data.get("px4_order", list(range(1, n + 1)))
    if not isinstance(order, list) or sorted(o for o in order if isinstance(o, int) and not isinstance(o, bool)) \
            != list(range(1, n + 1)):
        raise ModelError(f"{source}: px4_order = {shown(repr(order))}; allowed: {KEYS['px4_order']} (1..{n})")
    af = Airframe(name, doc, tuple(rotors), tuple(order), source)
    rank = _rank(af)
    if rank < 4:
        raise ModelError(f"{source}: the rotors cannot control thrust, roll, pitch and yaw independently (the "
                         f"effectiveness matrix has rank {rank}; allowed: rank 4)")
    return af


def _rank(af: Airframe) -> int:
    import numpy as np
    return int(np.linalg.matrix_rank(np.array(effectiveness_of(af))))


def presets() -> tuple[str, ...]:
    """The names of the built-in airframes (package data)."""
    return tuple(sorted(p.stem for p in PRESETS_DIR.glob("*.toml")))


def load(spec: str, where: str = "--airframe") -> Airframe:
    """The airframe ``spec`` names: a preset's name or a .toml file."""
    spec = str(spec)
    if spec in presets():
        path = PRESETS_DIR / f"{spec}.toml"
    elif spec.endswith(".toml"):
        path = Path(spec)
        if not path.is_absolute():
            path = paths.root() / path if not path.exists() else path.resolve()
    else:
        raise ModelError(f"{where}: unknown airframe '{shown(spec)}' (allowed: {', '.join(presets())}, or a .toml "
                         f"file)")
    return parse(read_toml(path), str(path))


def vehicle_file() -> Path:
    """The project's vehicle file, else the built-in one (it names the airframe)."""
    return paths.project().vehicle or VEHICLE_FILE


def _vehicle_choice() -> str | None:
    path = vehicle_file()
    v = read_toml(path).get("airframe")
    if v is not None and not isinstance(v, str):
        raise ModelError(f"{path}: airframe = {shown(repr(v))}; allowed: a preset name ({', '.join(presets())}) "
                         f"or a .toml file")
    if isinstance(v, str) and v.endswith(".toml") and not Path(v).is_absolute():
        v = str((path.parent / v).resolve())
    return v


@paths.per_project
def current() -> Airframe:
    """The airframe of this run (see the module's docstring)."""
    env = os.environ.get(ENV)
    if env:
        return load(env, f"{ENV} / --airframe")
    choice = _vehicle_choice()
    return load(choice, "vehicle file: airframe") if choice else load(DEFAULT)


def select(spec: str) -> Airframe:
    """Make ``spec`` the airframe of this process and of the processes it starts (``--airframe``)."""
    af = load(spec)
    os.environ[ENV] = spec if spec in presets() else af.source
    return af


def check_choice(spec: str, where: str = "--set") -> None:
    """``airframe=spec`` among a run's assignments: it must be the run's airframe, which is chosen before any
    model is built (the command line applies ``--set airframe=...`` as ``--airframe``)."""
    chosen, run = load(spec, f"{where} {SET_KEY}"), current()
    if chosen.rotors != run.rotors or chosen.name != run.name:
        raise ModelError(f"{where} {SET_KEY}={shown(spec)}: this run flies the airframe {run.name}; the airframe is "
                         f"chosen before any model is built: --airframe {shown(spec)} (or --set {SET_KEY}=... on the "
                         f"command line), mbd.use_airframe({shown(repr(spec))}) in Python")


def n_motors() -> int:
    return current().n


# --- the geometry as parameters ---------------------------------------------------------------------------
def rotor_params(n: int) -> tuple[Param, ...]:
    out = []
    for i in range(1, n + 1):
        out += [physical(f"rotor_{i}_px", "m", -POS_MAX_M, POS_MAX_M, f"rotor {i}: position forward (PX4 CA_ROTOR_PX)"),
                physical(f"rotor_{i}_py", "m", -POS_MAX_M, POS_MAX_M, f"rotor {i}: position right (PX4 CA_ROTOR_PY)"),
                physical(f"rotor_{i}_pz", "m", -POS_MAX_M, POS_MAX_M, f"rotor {i}: position down (PX4 CA_ROTOR_PZ)"),
                physical(f"rotor_{i}_km", "m", -KM_MAX_M, KM_MAX_M,
                         f"rotor {i}: moment ratio, yaw torque per newton (PX4 CA_ROTOR_KM; > 0: spins CCW)"),
                physical(f"rotor_{i}_f_max_scale", "1", *F_MAX_SCALE,
                         f"rotor {i}: its thrust limit as a share of F_max (the largest motor's)"),
                physical(f"rotor_{i}_tau_scale", "1", *TAU_SCALE,
                         f"rotor {i}: its time constant as a multiple of tau_motor")]
    return tuple(out)


def motor_limits(P, n: int):
    """Each motor's thrust limit [N]: ``F_max`` times its ``rotor_<i>_f_max_scale`` (``P``: a Symbols with both)."""
    return ca.vertcat(*[P["F_max"] * P[f"rotor_{i}_f_max_scale"] for i in range(1, n + 1)])


def motor_time_constants(P, n: int):
    """Each motor's time constant [s]: ``tau_motor`` times its ``rotor_<i>_tau_scale``."""
    return ca.vertcat(*[P["tau_motor"] * P[f"rotor_{i}_tau_scale"] for i in range(1, n + 1)])


def effectiveness(P, n: int):
    """The 4 x n effectiveness matrix (rows: collective thrust [N], roll, pitch, yaw torque [N m] in FLU per
    newton of each rotor's thrust) of the geometry parameters in ``P`` (a Symbols of rotor_params)."""
    cols = [ca.vertcat(1, -P[f"rotor_{i}_py"], -P[f"rotor_{i}_px"], -P[f"rotor_{i}_km"]) for i in range(1, n + 1)]
    return ca.horzcat(*cols)


def effectiveness_of(af: Airframe) -> ca.DM:
    """The same matrix, numbers of the airframe file."""
    return ca.DM([[1.0] * af.n, [-r.py for r in af.rotors], [-r.px for r in af.rotors], [-r.km for r in af.rotors]])


def positions_flu(af: Airframe) -> tuple[tuple[float, float, float], ...]:
    """Each rotor's centre in the toolchain's body axes (FLU) [m], in motor order (3D views)."""
    return tuple((r.px, -r.py, -r.pz) for r in af.rotors)


def positions_of(values) -> tuple[tuple[float, float, float], ...]:
    """The same of parameter values by plain name (a flight's truth geometry: ``rotor_<i>_px`` ...)."""
    out, i = [], 1
    while f"rotor_{i}_px" in values:
        out.append((float(values[f"rotor_{i}_px"]), -float(values[f"rotor_{i}_py"]), -float(values[f"rotor_{i}_pz"])))
        i += 1
    return tuple(out)
