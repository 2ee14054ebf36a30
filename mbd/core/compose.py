"""Composition of a continuous plant and discrete blocks into a multirate loop.

Signals are wired by name: a block input is fed by the plant output or the
block output of the same name; whatever no block drives is an exogenous
signal (reference, gust, faults, sensor noise), precomputed per plant tick.

The schedule (mbd.core.schedule) fixes which block runs on which tick. Within
a tick the order is: sample the plant outputs, run every block that is due
(in the order given, position before attitude), log, then integrate the plant
one tick with the block outputs held (zero-order hold). The wiring and the
vector layouts are computed here once (:class:`LoopLayout`) and serialised
into the code-generation description, so the generated rollout, the FMU
master and the simulator read the same layout.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from mbd.core.blocks import ContinuousBlock, DiscreteBlock, Signal
from mbd.core.errors import ModelError
from mbd.core.hoist import split
from mbd.core.integrators import rk4_tick
from mbd.core.schedule import Schedule
from mbd.core.schedule import schedule as make_schedule

# Namespace of the simulated plant's parameters, whichever plant model flies: the truth plant,
# as opposed to the controllers' nominal model.
PLANT_ROLE = "truth"


@dataclass(frozen=True)
class Layout:
    """Named slices of a flat vector (with the kind of each entry where it has one)."""

    names: tuple[str, ...]
    units: tuple[str, ...]
    kinds: tuple[str, ...] = ()

    def index(self, name: str) -> int:
        return self.names.index(name)

    def __len__(self):
        return len(self.names)

    def to_dict(self) -> dict:
        d = {"names": list(self.names), "units": list(self.units)}
        if self.kinds:
            d["kinds"] = list(self.kinds)
        return d

    @staticmethod
    def from_dict(d: dict) -> "Layout":
        return Layout(tuple(d["names"]), tuple(d["units"]), tuple(d.get("kinds", ())))


@dataclass(frozen=True)
class LoopLayout:
    """Everything a closed loop's vectors and wiring hold, as plain data."""

    plant: str
    blocks: tuple[str, ...]
    schedule: Schedule
    log_every: int
    exo: Layout                                 # exogenous inputs per tick
    state: Layout                               # frame state: plant x, then each block's x and held y
    log: Layout                                 # one log sample: plant x, plant y, block outputs
    params: Layout                              # truth.<p>, then <block>.<p> (switches are folded out)
    plant_inputs: tuple[tuple[str, str], ...]   # (name, "exo" | "controller")
    ctrl_inputs: tuple[tuple[str, str], ...]    # (name, "exo" | "plant"), external inputs of the controller
    ctrl_outputs: tuple[str, ...]               # every block output, in block order

    def to_dict(self) -> dict:
        return {"plant": self.plant, "blocks": list(self.blocks), "schedule": self.schedule.to_dict(),
                "log_every": self.log_every, "exo": self.exo.to_dict(), "state": self.state.to_dict(),
                "log": self.log.to_dict(), "params": self.params.to_dict(),
                "plant_inputs": [list(t) for t in self.plant_inputs],
                "ctrl_inputs": [list(t) for t in self.ctrl_inputs], "ctrl_outputs": list(self.ctrl_outputs)}

    @staticmethod
    def from_dict(d: dict) -> "LoopLayout":
        return LoopLayout(d["plant"], tuple(d["blocks"]), Schedule.from_dict(d["schedule"]), int(d["log_every"]),
                          Layout.from_dict(d["exo"]), Layout.from_dict(d["state"]), Layout.from_dict(d["log"]),
                          Layout.from_dict(d["params"]), tuple(tuple(t) for t in d["plant_inputs"]),
                          tuple(tuple(t) for t in d["ctrl_inputs"]), tuple(d["ctrl_outputs"]))


@dataclass
class ClosedLoop:
    plant: ContinuousBlock
    blocks: tuple[DiscreteBlock, ...]
    layout: LoopLayout
    frame: ca.Function     # (x, exo[n_exo*frame_ticks], p, d) -> (x_next, log[n_log*(frame_ticks/log_every)])
    derive: ca.Function    # (p) -> d: the parameter-only values of every function of the frame (mbd.core.hoist)

    @property
    def schedule(self) -> Schedule:
        return self.layout.schedule

    @property
    def dt(self) -> float:
        return self.layout.schedule.tick_s

    @property
    def frame_ticks(self) -> int:
        return self.layout.schedule.frame_ticks

    @property
    def log_every(self) -> int:
        return self.layout.log_every

    @property
    def exo(self) -> Layout:
        return self.layout.exo

    @property
    def state(self) -> Layout:
        return self.layout.state

    @property
    def log(self) -> Layout:
        return self.layout.log

    @property
    def params(self) -> Layout:
        return self.layout.params

    @property
    def frame_s(self) -> float:
        return self.frame_ticks * self.dt

    @property
    def logs_per_frame(self) -> int:
        return self.frame_ticks // self.log_every

    def initial_state(self, plant_x0) -> list[float]:
        """Frame state from a plant state: every block at its start state, outputs zero."""
        x = [float(v) for v in plant_x0]
        for b in self.blocks:
            x += b.x0() + [0.0] * b.ny
        return x


def layout(plant: ContinuousBlock, blocks: list[DiscreteBlock], sched: Schedule, log_every: int) -> LoopLayout:
    """Wiring by name and the vector layouts of a closed loop."""
    if sched.frame_ticks % log_every:
        raise ModelError(f"log interval {log_every} ticks does not divide the {sched.frame_ticks}-tick frame")
    driven: dict[str, str] = {s.name: "plant" for s in plant.outputs}
    for b in blocks:
        for s in b.outputs:
            if s.name in driven:
                raise ModelError(f"signal '{s.name}' is driven twice ({driven[s.name]} and block '{b.name}')")
            driven[s.name] = b.name
    exo: list[Signal] = []
    for s in list(plant.inputs) + [s for b in blocks for s in b.inputs]:
        if s.name not in driven and s.name not in [e.name for e in exo]:
            exo.append(s)
    exo_names = {s.name for s in exo}
    ctrl_out = tuple(s.name for b in blocks for s in b.outputs)
    ctrl_in: list[tuple[str, str]] = []
    for b in blocks:
        for s in b.inputs:
            if s.name not in ctrl_out and s.name not in [n for n, _ in ctrl_in]:
                ctrl_in.append((s.name, "exo" if s.name in exo_names else "plant"))
    plant_in = tuple((s.name, "exo" if s.name in exo_names else "controller") for s in plant.inputs)

    state = [(f"{plant.name}.{s.name}", s.unit) for s in plant.states]
    for b in blocks:
        state += [(f"{b.name}.{s.name}", s.unit) for s in b.states]
        state += [(f"{b.name}.out.{s.name}", s.unit) for s in b.outputs]
    params = [(f"{PLANT_ROLE}.{p.name}", p.unit, p.kind) for p in plant.params]
    for b in blocks:
        if b.switches:
            raise ModelError(f"block '{b.name}': fold its switches before composing (DiscreteBlock.fold)")
        params += [(f"{b.name}.{p.name}", p.unit, p.kind) for p in b.params]
    log = ([(s.name, s.unit) for s in plant.states] + [(s.name, s.unit) for s in plant.outputs]
           + [(s.name, s.unit) for b in blocks for s in b.outputs])
    names = [n for n, _ in log]
    if len(set(names)) != len(names):
        raise ModelError(f"log signal names are not unique: {sorted({n for n in names if names.count(n) > 1})}")
    return LoopLayout(plant.name, tuple(b.name for b in blocks), sched, log_every,
                      Layout(tuple(s.name for s in exo), tuple(s.unit for s in exo)),
                      Layout(*map(tuple, zip(*state))), Layout(*map(tuple, zip(*log))),
                      Layout(*map(tuple, zip(*params))), plant_in, tuple(ctrl_in), ctrl_out)


def compose(plant: ContinuousBlock, blocks: list[DiscreteBlock], tick_s: float,
            log_every: int | None = None) -> ClosedLoop:
    sched = make_schedule(blocks, tick_s)
    lay = layout(plant, blocks, sched, log_every or min(sched.every))
    exo_index = {n: i for i, n in enumerate(lay.exo.names)}
    driven: dict[str, tuple[str, int]] = {s.name: ("plant", i) for i, s in enumerate(plant.outputs)}
    for bi, b in enumerate(blocks):
        for i, s in enumerate(b.outputs):
            driven[s.name] = (f"block{bi}", i)

    # every function split into its parameter-only part (computed once per call of the rollout) and
    # the rest (mbd.core.hoist), exactly as the generated C splits them
    tick = split(rk4_tick(plant, tick_s), (2,))
    out = split(plant.out, (2,))
    steps = [split(b.step, (2,)) for b in blocks]
    n_exo = len(lay.exo)
    X = ca.MX.sym("x", len(lay.state))
    E = ca.MX.sym("exo", n_exo * sched.frame_ticks)
    Pm = ca.MX.sym("p", len(lay.params))
    sizes = [tick.n_derived, out.n_derived] + [s.n_derived for s in steps]
    D = ca.MX.sym("d", sum(sizes))
    d_parts, off = [], 0
    for n in sizes:
        d_parts.append(D[off:off + n]); off += n
    # split the frame state and parameters
    off = 0
    xp = X[off:off + plant.nx]; off += plant.nx
    xb, yb = [], []
    for b in blocks:
        xb.append(X[off:off + b.nx]); off += b.nx
        yb.append(X[off:off + b.ny]); off += b.ny
    poff = 0
    pp = Pm[poff:poff + plant.np]; poff += plant.np
    pb = []
    for b in blocks:
        pb.append(Pm[poff:poff + b.np]); poff += b.np

    # Vectors are split once into scalars (one MX node each) and regathered with
    # one vertcat per call: element-wise indexing would add one node per scalar
    # and dominate the run time of the generated frame.
    yb_parts = [ca.vertsplit(y) for y in yb]

    def gather(inputs, e_parts, yplant_parts):
        vals = []
        for s in inputs:
            if s.name in exo_index:
                vals.append(e_parts[exo_index[s.name]])
            else:
                src, i = driven[s.name]
                vals.append(yplant_parts[i] if src == "plant" else yb_parts[int(src[5:])][i])
        return ca.vertcat(*vals)

    logs = []
    for t in range(sched.frame_ticks):
        e_parts = ca.vertsplit(E[t * n_exo:(t + 1) * n_exo])
        u_plant = gather(plant.inputs, e_parts, None)
        yplant = out.step(xp, u_plant, pp, d_parts[1])
        yplant_parts = ca.vertsplit(yplant)
        due = sched.due(t)
        for bi, b in enumerate(blocks):
            if b.name in due:
                xb[bi], yb[bi] = steps[bi].step(xb[bi], gather(b.inputs, e_parts, yplant_parts), pb[bi],
                                                d_parts[2 + bi])
                yb_parts[bi] = ca.vertsplit(yb[bi])
                u_plant = gather(plant.inputs, e_parts, None)
        if t % lay.log_every == 0:
            logs.append(ca.vertcat(xp, yplant, *yb))
        xp = tick.step(xp, u_plant, pp, d_parts[0])
    x_next = ca.vertcat(xp, *[ca.vertcat(xb[i], yb[i]) for i in range(len(blocks))])
    frame = ca.Function("frame", [X, E, Pm, D], [x_next, ca.vertcat(*logs)], ["x", "exo", "p", "d"],
                        ["x_next", "log"])
    P2 = ca.MX.sym("p", len(lay.params))
    poff, p_parts = plant.np, [P2[:plant.np]]
    for b in blocks:
        p_parts.append(P2[poff:poff + b.np]); poff += b.np
    d_all = ca.vertcat(tick.derive(p_parts[0]), out.derive(p_parts[0]),
                       *[s.derive(p_parts[1 + i]) for i, s in enumerate(steps)])
    derive = ca.Function("derive", [P2], [d_all], ["p"], ["d"])
    return ClosedLoop(plant, tuple(blocks), lay, frame, derive)


def rollout_function(loop: ClosedLoop, n_frames: int, name: str = "rollout") -> ca.Function:
    """``n_frames`` frames in one function: (x0, EXO, p) -> (X[:, frames], LOG[:, frames]); the
    parameter-only values are derived once per call."""
    acc = loop.frame.mapaccum("acc", n_frames, [0], [0])
    x0 = ca.MX.sym("x0", len(loop.state))
    E = ca.MX.sym("exo", loop.frame.size1_in(1), n_frames)
    p = ca.MX.sym("p", len(loop.params))
    d = loop.derive(p)
    xs, logs = acc(x0, E, ca.repmat(p, 1, n_frames), ca.repmat(d, 1, n_frames))
    return ca.Function(name, [x0, E, p], [xs, logs], ["x0", "exo", "p"], ["x", "log"])
