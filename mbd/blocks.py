"""Blocks: the one description every later stage derives from.

A block has named, unit-annotated inputs, outputs, states and parameters, all
scalar (vectors are spelled out per component, e.g. ``p_x, p_y, p_z``), and is
backed by CasADi SX functions on flat vectors in the order of those tables:

- :class:`ContinuousBlock`: ``ode(x, u, p) -> xdot``, ``out(x, u, p) -> y`` and
  an optional ``project(x) -> x`` applied after every integration step
  (e.g. quaternion normalisation).
- :class:`DiscreteBlock`: ``step(x, u, p) -> (x_next, y)`` with a period in
  seconds; ``y`` is the output computed at this step (held until the next).

The simulator, the generated C, FMU variables and firmware structs all read
these tables; nothing downstream keeps its own list of names.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Sequence

import casadi as ca

_C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class ModelError(ValueError):
    """A block or its description is malformed (bad name, duplicate, range)."""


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


@dataclass(frozen=True)
class Param:
    """One scalar parameter with its unit and allowed closed range."""

    name: str
    unit: str
    lo: float
    hi: float
    doc: str = ""
    default: float | None = None  # None: the value must come from a parameter file

    def check(self, value: float, where: str) -> float:
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ModelError(f"{where}: parameter '{self.name}' = {value!r} is not a number "
                             f"(allowed: {self.lo} .. {self.hi} {self.unit})") from None
        if not math.isfinite(v):
            raise ModelError(f"{where}: parameter '{self.name}' = {v} is not finite "
                             f"(allowed: {self.lo} .. {self.hi} {self.unit})")
        if not (self.lo <= v <= self.hi):
            raise ModelError(f"{where}: parameter '{self.name}' = {v} is outside the allowed range "
                             f"{self.lo} .. {self.hi} {self.unit}")
        return v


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
        for prm in self.params:
            if prm.default is not None:
                prm.check(prm.default, f"block '{self.name}' default")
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

    def index(self, table: str, name: str) -> int:
        items = getattr(self, table)
        for i, it in enumerate(items):
            if it.name == name:
                return i
        raise KeyError(f"block '{self.name}' has no {table[:-1]} '{name}'")

    def param_vector(self, values: dict[str, float], where: str) -> list[float]:
        """Parameter values in table order, validated; unknown keys rejected."""
        known = {p.name for p in self.params}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ModelError(f"{where}: unknown parameter(s) {unknown} for block '{self.name}' "
                             f"(allowed: {sorted(known)})")
        vec = []
        for p in self.params:
            if p.name in values:
                vec.append(p.check(values[p.name], where))
            elif p.default is not None:
                vec.append(p.default)
            else:
                raise ModelError(f"{where}: parameter '{p.name}' of block '{self.name}' is missing "
                                 f"(allowed: {p.lo} .. {p.hi} {p.unit})")
        return vec


@dataclass(frozen=True)
class ContinuousBlock(Block):
    ode: ca.Function | None = None
    out: ca.Function | None = None
    project: ca.Function | None = None


@dataclass(frozen=True)
class DiscreteBlock(Block):
    period_s: float = 0.0
    step: ca.Function | None = None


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
