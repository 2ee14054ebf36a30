"""Blocks: the one description every later stage derives from.

A block has named, unit-annotated inputs, outputs, states and parameters, all
scalar (vectors are spelled out per component, e.g. ``p_x, p_y, p_z``), and is
backed by CasADi SX functions on flat vectors in the order of those tables:

- :class:`ContinuousBlock`: ``ode(x, u, p) -> xdot``, ``out(x, u, p) -> y`` and
  an optional ``project(x) -> x`` applied after every integration step
  (e.g. quaternion normalisation).
- :class:`DiscreteBlock`: ``step(x, u, p) -> (x_next, y)`` with a period in
  seconds; ``y`` is the output computed at this step (held until the next).

Parameters are typed (mbd.core.params): a block's switches are fixed by
:meth:`DiscreteBlock.fold` before its functions are compiled or emitted as C,
so no unused branch is ever computed. The simulator, the generated C, FMU
variables and firmware structs all read these tables; nothing downstream keeps
its own list of names.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Sequence

import casadi as ca

from mbd.core.errors import ModelError
from mbd.core.params import Param

_C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Signal:
    """One scalar signal or state: name (a C identifier), SI unit, meaning.

    ``lo``/``hi`` bound the values a generated controller accepts on an input
    (outside, or non-finite, the step is refused and a safe output held).
    """

    name: str
    unit: str
    doc: str = ""
    start: float = 0.0  # initial value for states, default for inputs
    lo: float = -math.inf
    hi: float = math.inf



def vec3(prefix: str, unit: str, doc: str, axes: str = "xyz", start: Sequence[float] = (0, 0, 0)):
    """Three signals ``prefix_x, prefix_y, prefix_z`` (or other axis names)."""
    return tuple(Signal(f"{prefix}_{a}", unit, f"{doc} ({a})", float(s)) for a, s in zip(axes, start))


def _check_names(kind: str, block: str, items: Sequence) -> None:
    seen = set()
    for it in items:
        if not _C_IDENT.match(it.name):
            raise ModelError(f"block '{block}': {kind} name '{it.name}' is not a valid C identifier")
        if it.name in seen:
            raise ModelError(f"block '{block}': duplicate {kind} name '{it.name}'")
        seen.add(it.name)


@dataclass(frozen=True)
class Block:
    name: str
    inputs: tuple[Signal, ...]
    outputs: tuple[Signal, ...]
    states: tuple[Signal, ...]
    params: tuple[Param, ...]
    doc: str = ""

    def __post_init__(self):
        if not _C_IDENT.match(self.name):
            raise ModelError(f"block name '{self.name}' is not a valid C identifier")
        for kind, items in (("input", self.inputs), ("output", self.outputs),
                            ("state", self.states), ("parameter", self.params)):
            _check_names(kind, self.name, items)
        for st in self.states:
            if not math.isfinite(st.start):
                raise ModelError(f"block '{self.name}': state '{st.name}' start {st.start} is not finite")

    # --- symbol helpers -------------------------------------------------
    @property
    def nx(self) -> int:
        return len(self.states)

    @property
    def nu(self) -> int:
        return len(self.inputs)

    @property
    def ny(self) -> int:
        return len(self.outputs)

    @property
    def np(self) -> int:
        return len(self.params)

    def x0(self) -> list[float]:
        return [s.start for s in self.states]

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(f"block '{self.name}' has no parameter '{name}'")

    def index(self, table: str, name: str) -> int:
        items = getattr(self, table)
        for i, it in enumerate(items):
            if it.name == name:
                return i
        raise KeyError(f"block '{self.name}' has no {table[:-1]} '{name}'")

    def param_vector(self, values: dict[str, float], where: str) -> list[float]:
        """Parameter values in table order, validated; unknown and missing keys rejected
        (a switch may be left out: its default applies)."""
        known = {p.name for p in self.params}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ModelError(f"{where}: unknown parameter(s) {unknown} for block '{self.name}' "
                             f"(allowed: {sorted(known)})")
        vec = []
        for p in self.params:
            if p.name in values:
                vec.append(float(p.check(values[p.name], where)))
            elif p.default is not None:
                vec.append(p.default)
            else:
                raise ModelError(f"{where}: parameter '{p.name}' of block '{self.name}' is missing "
                                 f"(allowed: {p.allowed})")
        return vec


@dataclass(frozen=True)
class ContinuousBlock(Block):
    ode: ca.Function | None = None
    out: ca.Function | None = None
    project: ca.Function | None = None
    # trimmed initial state: (position[3], yaw, payload mass, p) -> x (hover with the motors at
    # the thrust that holds the weight there, or at rest on the ground)
    trim: ca.Function | None = None


@dataclass(frozen=True)
class DiscreteBlock(Block):
    period_s: float = 0.0
    step: ca.Function | None = None
    # switches already fixed in ``step`` (name, value index), by :meth:`fold`
    folded: tuple[tuple[str, int], ...] = ()

    @property
    def switches(self) -> tuple[Param, ...]:
        return tuple(p for p in self.params if p.kind == "switch")

    def fold(self, values: dict[str, int] | None = None) -> "DiscreteBlock":
        """This block with every switch fixed (``values`` by name, the rest at their defaults).

        The switch symbols are replaced by constants and the step function is rebuilt with
        common-subexpression elimination, so only the chosen branch of each switch is left and
        no switch is a parameter any more. Used for every compiled or generated model.
        """
        values = dict(values or {})
        unknown = sorted(set(values) - {p.name for p in self.switches})
        if unknown:
            raise ModelError(f"block '{self.name}': {unknown} are not switches "
                             f"(switches: {', '.join(p.name for p in self.switches) or 'none'})")
        fixed = {p.name: int(p.parse(values.get(p.name, p.default), f"block '{self.name}'"))
                 for p in self.switches}
        free = tuple(p for p in self.params if p.kind != "switch")
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        pf = ca.SX.sym("p", len(free))
        it = iter(ca.vertsplit(pf)) if free else iter(())
        full = ca.vertcat(*[ca.SX(fixed[p.name]) if p.kind == "switch" else next(it) for p in self.params])
        x_next, y = self.step(x, u, full)
        # an input that only a branch not taken read is no input of the folded block: it is neither
        # wired, validated nor sent (e.g. the Euler angles for the quaternion attitude loop)
        out = ca.vertcat(x_next, y)
        used = [i for i in range(self.nu) if ca.depends_on(out, u[i])]
        if len(used) < self.nu:
            u = ca.SX.sym("u", len(used))
            u_full = [ca.SX(0)] * self.nu
            for j, i in enumerate(used):
                u_full[i] = u[j]
            x_next, y = self.step(x, ca.vertcat(*u_full), full)
        step = ca.Function(self.step.name(), [x, u, pf], [x_next, y], ["x", "u", "p"], ["x_next", "y"],
                           {"cse": True})
        return DiscreteBlock(self.name, tuple(self.inputs[i] for i in used), self.outputs, self.states, free,
                             self.doc, period_s=self.period_s, step=step,
                             folded=self.folded + tuple(sorted(fixed.items())))


class Symbols:
    """Named SX symbols for a block under construction.

    ``Symbols(table)['p_x']`` gives the scalar; ``.vec`` the stacked vector in
    table order, so the CasADi function and the table can never disagree.
    """

    def __init__(self, prefix: str, table: Sequence):
        self.table = tuple(table)
        self.vec = ca.SX.sym(prefix, len(self.table))
        self._by_name = {it.name: self.vec[i] for i, it in enumerate(self.table)}

    def __getitem__(self, name: str) -> ca.SX:
        return self._by_name[name]

    def v(self, *names: str) -> ca.SX:
        return ca.vertcat(*[self._by_name[n] for n in names])


def pack(table: Sequence, values: dict[str, ca.SX], what: str) -> ca.SX:
    """Stack expressions in table order; every name must be given exactly."""
    missing = [t.name for t in table if t.name not in values]
    extra = sorted(set(values) - {t.name for t in table})
    if missing or extra:
        raise ModelError(f"{what}: missing {missing}, unexpected {extra}")
    return ca.vertcat(*[values[t.name] for t in table])
