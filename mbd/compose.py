"""Composition of a continuous plant and discrete blocks into a multirate loop.

Signals are wired by name: a block input is fed by the plant output or the
block output of the same name; whatever no block drives is an exogenous
signal (reference, gust, faults, sensor noise), precomputed per plant tick.

One *major frame* covers the least common multiple of the block periods
(40 ticks of 0.5 ms for 2.5 ms and 4 ms). Within a tick the order is fixed:
sample the plant outputs, run every block that is due (in the order given,
position before attitude), log, then integrate the plant one tick with the
block outputs held (zero-order hold).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import reduce

import casadi as ca

from mbd.blocks import ContinuousBlock, DiscreteBlock, ModelError, Signal
from mbd.integrators import rk4_tick


@dataclass(frozen=True)
class Layout:
    """Named slices of a flat vector."""

    names: tuple[str, ...]
    units: tuple[str, ...]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def __len__(self):
        return len(self.names)


@dataclass
class ClosedLoop:
    plant: ContinuousBlock
    blocks: tuple[DiscreteBlock, ...]
    dt: float
    block_ticks: tuple[int, ...]
    frame_ticks: int
    log_every: int
    exo: Layout            # exogenous inputs per tick
    state: Layout          # frame state: plant x, then each block's x and held y
    log: Layout            # one log sample
    params: Layout         # plant params, then each block's params (prefixed)
    frame: ca.Function     # (x, exo[n_exo*frame_ticks], p) -> (x_next, log[n_log*(frame_ticks/log_every)])

    @property
    def frame_s(self) -> float:
        return self.frame_ticks * self.dt

    @property
    def logs_per_frame(self) -> int:
        return self.frame_ticks // self.log_every


def _ticks(period_s: float, dt: float, name: str) -> int:
    n = round(period_s / dt)
    if n < 1 or abs(n * dt - period_s) > 1e-12:
        raise ModelError(f"block '{name}': period {period_s} s is not a whole number of {dt} s plant ticks")
    return n


def compose(plant: ContinuousBlock, blocks: list[DiscreteBlock], dt: float, log_every: int | None = None) -> ClosedLoop:
    block_ticks = tuple(_ticks(b.period_s, dt, b.name) for b in blocks)
    frame_ticks = reduce(lambda a, b: a * b // math.gcd(a, b), block_ticks, 1)
    log_every = log_every or min(block_ticks)
    if frame_ticks % log_every:
        raise ModelError(f"log interval {log_every} ticks does not divide the {frame_ticks}-tick frame")

    driven: dict[str, tuple[str, int]] = {}  # signal -> (source, index)
    for i, s in enumerate(plant.outputs):
        driven[s.name] = ("plant", i)
    for bi, b in enumerate(blocks):
        for i, s in enumerate(b.outputs):
            if s.name in driven:
                raise ModelError(f"signal '{s.name}' is driven twice ({driven[s.name][0]} and block '{b.name}')")
            driven[s.name] = (f"block{bi}", i)
    exo: list[Signal] = []
    for s in list(plant.inputs) + [s for b in blocks for s in b.inputs]:
        if s.name not in driven and s.name not in [e.name for e in exo]:
            exo.append(s)
    exo_index = {s.name: i for i, s in enumerate(exo)}

    state_names, state_units = [], []
    for s in plant.states:
        state_names.append(f"{plant.name}.{s.name}"); state_units.append(s.unit)
    for b in blocks:
        for s in b.states:
            state_names.append(f"{b.name}.{s.name}"); state_units.append(s.unit)
        for s in b.outputs:
            state_names.append(f"{b.name}.out.{s.name}"); state_units.append(s.unit)
    param_names = [f"{plant.name}.{p.name}" for p in plant.params] + [
        f"{b.name}.{p.name}" for b in blocks for p in b.params]
    param_units = [p.unit for p in plant.params] + [p.unit for b in blocks for p in b.params]
    log_names = ([s.name for s in plant.states] + [s.name for s in plant.outputs]
                 + [s.name for b in blocks for s in b.outputs])
    log_units = ([s.unit for s in plant.states] + [s.unit for s in plant.outputs]
                 + [s.unit for b in blocks for s in b.outputs])
    if len(set(log_names)) != len(log_names):
        dup = sorted({n for n in log_names if log_names.count(n) > 1})
        raise ModelError(f"log signal names are not unique: {dup}")

    tick = rk4_tick(plant, dt)
    n_exo = len(exo)
    X = ca.MX.sym("x", len(state_names))
    E = ca.MX.sym("exo", n_exo * frame_ticks)
    Pm = ca.MX.sym("p", len(param_names))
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
    for t in range(frame_ticks):
        e_parts = ca.vertsplit(E[t * n_exo:(t + 1) * n_exo])
        u_plant = gather(plant.inputs, e_parts, None)
        yplant = plant.out(xp, u_plant, pp)
        yplant_parts = ca.vertsplit(yplant)
        for bi, b in enumerate(blocks):
            if t % block_ticks[bi] == 0:
                xb[bi], yb[bi] = b.step(xb[bi], gather(b.inputs, e_parts, yplant_parts), pb[bi])
                yb_parts[bi] = ca.vertsplit(yb[bi])
                u_plant = gather(plant.inputs, e_parts, None)
        if t % log_every == 0:
            logs.append(ca.vertcat(xp, yplant, *yb))
        xp = tick(xp, u_plant, pp)
    x_next = ca.vertcat(xp, *[ca.vertcat(xb[i], yb[i]) for i in range(len(blocks))])
    frame = ca.Function("frame", [X, E, Pm], [x_next, ca.vertcat(*logs)], ["x", "exo", "p"], ["x_next", "log"])
    return ClosedLoop(plant, tuple(blocks), dt, block_ticks, frame_ticks, log_every,
                      Layout(tuple(s.name for s in exo), tuple(s.unit for s in exo)),
                      Layout(tuple(state_names), tuple(state_units)),
                      Layout(tuple(log_names), tuple(log_units)),
                      Layout(tuple(param_names), tuple(param_units)), frame)


def rollout_function(loop: ClosedLoop, n_frames: int, name: str = "rollout") -> ca.Function:
    """``n_frames`` frames in one function: (x0, EXO, p) -> (X[:, frames], LOG[:, frames])."""
    acc = loop.frame.mapaccum("acc", n_frames, [0], [0])
    x0 = ca.MX.sym("x0", len(loop.state))
    E = ca.MX.sym("exo", loop.frame.size1_in(1), n_frames)
    p = ca.MX.sym("p", len(loop.params))
    xs, logs = acc(x0, E, ca.repmat(p, 1, n_frames))
    return ca.Function(name, [x0, E, p], [xs, logs], ["x0", "exo", "p"], ["x", "log"])
