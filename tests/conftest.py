"""Shared fixtures: vehicle and gain values, plants and blocks evaluated with
numpy, and compiled closed-loop simulators (one per plant/controller pair,
built once per session; the compiled C is cached on disk by the toolchain).

Helpers are handed to the tests through fixtures (no test imports this file).
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

from mbd.core.integrators import rk4_tick
from mbd.models.controllers import TICK_S
from mbd.models.parameters import default_values, load_gains, load_vehicle, space
from mbd.models.vehicle import euler_plant, truth_plant
from mbd.sim.scenario import parse_scenario
from mbd.sim.signals import signals
from mbd.sim.simulator import Simulator

# The project the tests fly is this repository, whatever folder a test changes into (mbd.core.paths);
# a test of another project sets MBD_PROJECT itself (monkeypatch) and calls mbd.core.paths.forget().
os.environ["MBD_PROJECT"] = str(Path(__file__).resolve().parents[1])


# --- no silent skips in CI ------------------------------------------------------
@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """With CI=true (set by .ci/run) a skipped test is a failure: CI runs every test or says why not.
    Tests that need a tool call helpers.missing_tool, which fails in CI already; this catches any other skip."""
    outcome = yield
    rep = outcome.get_result()
    if rep.skipped and os.environ.get("CI") == "true" and not hasattr(rep, "wasxfail"):
        reason = rep.longrepr[2] if isinstance(rep.longrepr, tuple) else str(rep.longrepr)
        rep.outcome = "failed"
        rep.longrepr = f"skipped in CI (CI=true): {reason}"


def pytest_terminal_summary(terminalreporter):
    """The property tests' tallies: how many examples were accepted, how many of them had each section."""
    import sys
    lines = getattr(sys.modules.get("strategies"), "REPORT", [])
    if lines:
        terminalreporter.section("property tests: accepted examples, and how many had each section")
        for line in lines:
            terminalreporter.write_line(line)


# --- small numpy geometry (independent of the CasADi code under test) -------
def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rot_zyx(phi, theta, psi):
    """Body -> earth, R = Rz(psi) Ry(theta) Rx(phi) (design page notation)."""
    return rot_z(psi) @ rot_y(theta) @ rot_x(phi)


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def quat_axis(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def quat_zyx(phi, theta, psi):
    """Unit quaternion (w, x, y, z) of ZYX Euler angles: q = qz(psi) qy(theta) qx(phi)."""
    return qmul(qmul(quat_axis((0, 0, 1), psi), quat_axis((0, 1, 0), theta)), quat_axis((1, 0, 0), phi))


def quat_rot(q):
    """Rotation matrix (body -> earth) of a unit quaternion, numpy."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def euler_rate_W(phi, theta):
    """W(Theta) with body rates w = W Thetad (design page section 4)."""
    return np.array([[1, 0, -math.sin(theta)],
                     [0, math.cos(phi), math.sin(phi) * math.cos(theta)],
                     [0, -math.sin(phi), math.cos(phi) * math.cos(theta)]])


def quat_conj(q):
    return np.array([q[0], -q[1], -q[2], -q[3]])


def reduced_attitude(q, q_d, yaw_w):
    """PX4 AttitudeControl::update: the shortest earth-frame turn of the thrust axis, then yaw_w of the yaw."""
    zb, zd = quat_rot(q)[:, 2], quat_rot(q_d)[:, 2]
    axis = np.cross(zb, zd)
    angle = math.atan2(np.linalg.norm(axis), zb @ zd)
    q_red = qmul(quat_axis(axis, angle), q) if np.linalg.norm(axis) > 0 else np.array(q, float)
    q_mix = qmul(quat_conj(q_red), q_d)
    q_mix = q_mix if q_mix[0] >= 0 else -q_mix
    yaw = 2 * math.atan2(q_mix[3], q_mix[0])          # q_mix is a turn about z (x, y ~ 0)
    assert abs(q_mix[1]) < 1e-12 and abs(q_mix[2]) < 1e-12
    return qmul(q_red, quat_axis((0, 0, 1), yaw_w * yaw))


def sig(a, r):
    a = np.asarray(a, float)
    return np.sign(a) * np.abs(a) ** r


GEOMETRY = SimpleNamespace(rot_x=rot_x, rot_y=rot_y, rot_z=rot_z, rot_zyx=rot_zyx, qmul=qmul, quat_axis=quat_axis,
                           quat_zyx=quat_zyx, quat_rot=quat_rot, W=euler_rate_W, sig=sig, conj=quat_conj,
                           reduced=reduced_attitude)


@pytest.fixture(scope="session")
def geo():
    """numpy rotation / quaternion helpers written from the design page."""
    return GEOMETRY


def sx_eval(fn, *args):
    """Evaluate a CasADi-symbolic python function on numbers: ``fn(*SX) -> expr or tuple``.

    Each argument may be a scalar or a 1-D sequence; results come back as flat
    numpy arrays (a tuple of them when ``fn`` returns a tuple).
    """
    syms, vals = [], []
    for i, a in enumerate(args):
        a = np.atleast_1d(np.asarray(a, float))
        syms.append(ca.SX.sym(f"a{i}", a.size))
        vals.append(a)
    call = [s if s.numel() > 1 else s[0] for s in syms]
    res = fn(*call)
    single = not isinstance(res, (tuple, list))
    outs = [res] if single else list(res)
    f = ca.Function("f", syms, [o if isinstance(o, ca.SX) else ca.SX(o) for o in outs])
    res = f(*vals)
    got = [np.array(v).ravel() for v in (res if len(outs) > 1 else [res])]
    return got[0] if single else tuple(got)


@pytest.fixture(scope="session")
def evalsx():
    return sx_eval


# --- parameter files ----------------------------------------------------------
@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="session")
def gains_tde():
    return load_gains("tde")


@pytest.fixture(scope="session")
def gains_pid():
    return load_gains("pid")


# --- plants evaluated directly -------------------------------------------------
class PlantKit:
    """A continuous block with named access: x(), u(), p(), ode(), out(), integrate()."""

    def __init__(self, block, vehicle):
        self.block = block
        self.vehicle = dict(vehicle)
        self.name = block.name
        self.state_names = [s.name for s in block.states]
        self.input_names = [s.name for s in block.inputs]
        self.output_names = [s.name for s in block.outputs]
        self.is_truth = "q_w" in self.state_names
        self._ticks: dict[float, ca.Function] = {}
        self._accs: dict[tuple[float, int], ca.Function] = {}

    # vectors by name
    def x(self, phi=0.0, theta=0.0, psi=0.0, **kw):
        """State vector: table start values, attitude from ZYX Euler angles, then ``kw`` by name."""
        x = np.array([s.start for s in self.block.states], float)
        if self.is_truth:
            x[6:10] = quat_zyx(phi, theta, psi)
        else:
            x[6:9] = (phi, theta, psi)
        for k, v in kw.items():
            x[self.state_names.index(k)] = v
        return x

    def u(self, **kw):
        u = np.array([s.start for s in self.block.inputs], float)  # motor_on_i start at 1
        for k, v in kw.items():
            u[self.input_names.index(k)] = v
        return u

    def p(self, **kw):
        vals = dict(self.vehicle)
        vals.update(kw)
        return np.array(self.block.param_vector(vals, "test"), float)

    def ode(self, x, u, p):
        return dict(zip(self.state_names, np.array(self.block.ode(x, u, p)).ravel()))

    def out(self, x, u, p):
        return dict(zip(self.output_names, np.array(self.block.out(x, u, p)).ravel()))

    def sidx(self, name):
        return self.state_names.index(name)

    def tick(self, dt):
        if dt not in self._ticks:
            self._ticks[dt] = rk4_tick(self.block, dt)
        return self._ticks[dt]

    def integrate(self, x, u, p, dt, n, chunk=1000):
        """``n`` RK4 steps (projection applied) with inputs held; returns the (n+1, nx) trajectory."""
        traj = [np.asarray(x, float)[None, :]]
        xk = np.asarray(x, float)
        left = n
        while left > 0:
            m = min(chunk, left)
            key = (dt, m)
            if key not in self._accs:
                self._accs[key] = self.tick(dt).mapaccum("acc", m)
            X = np.array(self._accs[key](xk, ca.repmat(ca.DM(u), 1, m), ca.repmat(ca.DM(p), 1, m))).T
            traj.append(X)
            xk = X[-1]
            left -= m
        return np.vstack(traj)


@pytest.fixture(scope="session")
def truth(vehicle):
    return PlantKit(truth_plant(), vehicle)


@pytest.fixture(scope="session")
def euler(vehicle):
    return PlantKit(euler_plant(), vehicle)


@pytest.fixture(scope="session", params=["truth", "euler"])
def plant(request, truth, euler):
    """Both plant kinds: the truth plant and the paper's design (Euler) model."""
    return {"truth": truth, "euler": euler}[request.param]


@pytest.fixture(scope="session")
def arm(vehicle):
    """Roll/pitch moment arm of the quad X (the airframe's rotor 1: l / sqrt(2) of the paper's l)."""
    return abs(vehicle["rotor_1_px"])


# --- discrete blocks evaluated directly ----------------------------------------
class BlockKit:
    """A discrete block (switches not folded) with named access; parameter values as a flight has
    them: gains, limits and switches of the block, model references from the nominal model."""

    def __init__(self, block, values):
        self.block = block
        self.base = {}
        for prm in block.params:
            key = f"nominal.{prm.model}" if prm.kind == "model" else f"{block.name}.{prm.name}"
            self.base[prm.name] = values[key]
        self.state_names = [s.name for s in block.states]
        self.input_names = [s.name for s in block.inputs]
        self.output_names = [s.name for s in block.outputs]
        self.L = block.period_s

    def values(self, **over):
        """Every parameter by name (defaults included) with ``over`` applied."""
        vec = self.p(**over)
        return dict(zip([q.name for q in self.block.params], vec))

    def p(self, **over):
        vals = dict(self.base)
        vals.update(over)
        return np.array(self.block.param_vector(vals, "test"), float)

    def x(self, **kw):
        x = np.array(self.block.x0(), float)
        for k, v in kw.items():
            x[self.state_names.index(k)] = v
        return x

    def u(self, **kw):
        """Inputs by name. An attitude given as ZYX angles (meas_phi/theta/psi, sp_phi/theta/psi) also sets
        the block's quaternion inputs of the same attitude (meas_q_*, sp_q_*), and only the inputs the
        block has are set."""
        u = np.array([s.start for s in self.block.inputs], float)
        for pre in ("meas", "sp"):
            ang = [kw.get(f"{pre}_{a}", 0.0) for a in ("phi", "theta", "psi")]
            if any(f"{pre}_{a}" in kw for a in ("phi", "theta", "psi")) and f"{pre}_q_w" in self.input_names:
                for c, v in zip("wxyz", quat_zyx(*ang)):
                    kw.setdefault(f"{pre}_q_{c}", v)
        for k, v in kw.items():
            if k in self.input_names:
                u[self.input_names.index(k)] = v
            elif not k.startswith(("meas_phi", "meas_theta", "meas_psi", "sp_phi", "sp_theta", "sp_psi")):
                raise KeyError(f"block {self.block.name} has no input {k}")
        return u

    def step(self, x, u, p):
        xn, y = self.block.step(x, u, p)
        return (dict(zip(self.state_names, np.array(xn).ravel())),
                dict(zip(self.output_names, np.array(y).ravel())))


@pytest.fixture(scope="session")
def blockkit():
    """``blockkit(block_factory, 'tde'|'pid')`` -> BlockKit with that controller's default values."""
    def make(factory, ctrl):
        return BlockKit(factory(), default_values(ctrl))
    return make


# --- closed loop ---------------------------------------------------------------
_SIMS: dict[tuple, Simulator] = {}


def get_sim(plant="truth", controller="tde", chunk_s=5.0, switches=None):
    key = (plant, controller, chunk_s, tuple(sorted((switches or {}).items())))
    if key not in _SIMS:
        _SIMS[key] = Simulator(plant=plant, controller=controller, switches=switches, chunk_s=chunk_s)
    return _SIMS[key]


@pytest.fixture(scope="session")
def sim_factory():
    """``sim_factory(plant, controller, chunk_s=5.0)``: compiled Simulator, one per key per session."""
    return get_sim


@pytest.fixture(scope="session")
def sim_tde():
    return get_sim("truth", "tde")


@pytest.fixture(scope="session")
def sim_pid():
    return get_sim("truth", "pid")


def hover_scenario(z=2.0, duration_s=20.0, gust=False, preset="none", **extra):
    data = {"name": "test_hover", "duration_s": float(duration_s),
            "start": {"position_m": [0.0, 0.0, float(z)]},
            "reference": {"kind": "hold", "position_m": [0.0, 0.0, float(z)]},
            "gust": {"enabled": bool(gust)}, "sensors": {"preset": preset}}
    data.update(extra)
    return parse_scenario(data, "test")


def flight_values(controller, variant="refined", overrides=None, gains=None):
    """A flight's qualified values: files, variant, then ``gains`` and ``overrides`` (qualified keys)."""
    values = default_values(controller, variant)
    values.update(gains or {})
    sp = space(controller)
    values.update({k: sp.parse(k, v, "test") for k, v in (overrides or {}).items()})
    return values


def fly(sim, scenario, seed=1, variant="refined", overrides=None, gains=None, exo_edit=None):
    """Run ``scenario`` from a trimmed hover at its start, on ``sim`` or, when the variant or the
    overrides change a switch, on the simulator of that switch set; returns (result, exo, params)."""
    values = flight_values(sim.controller, variant, overrides, gains)
    sw = {k: int(v) for k, v in values.items() if k in sim.space.table and sim.space.table[k].kind == "switch"}
    if sw != sim.switches:
        sim = get_sim(sim.plant_kind, sim.controller, sim.chunk_s, sw)
    exo = signals(scenario, sim.loop.exo.names, sim.loop.dt, seed=seed)
    if exo_edit is not None:
        exo_edit(exo)
    p = sim.param_vector(values)
    x0 = sim.initial_state(values, pos=scenario.start_position, psi=scenario.start_yaw)
    return sim.run(exo, p, x0), exo, p


@pytest.fixture(scope="session")
def flight():
    """``flight.scenario(...)`` builds a hover scenario; ``flight.fly(sim, sc, ...)`` runs it."""
    return SimpleNamespace(scenario=hover_scenario, fly=fly, values=flight_values, dt=TICK_S)


@pytest.fixture(scope="session")
def sil_paper(tmp_path_factory):
    """`make sil` once per session: the paper's experiments with both controllers, NPZ, plots and ULog
    files (``mbd sil --ulog``, as the Makefile runs it); returns (output folder, summary document)."""
    from mbd.app.sil import run_sil
    out = tmp_path_factory.mktemp("sil") / "results"
    doc = run_sil(out=out, echo=lambda *a: None, ulog=True)
    return out, doc
