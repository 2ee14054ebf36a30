"""Typed parameters: every parameter of a block says what kind of value it is.

- ``gain``: tuned; declares its one search interval and scale beside its range.
- ``limit``: part of the flight envelope (tilt, thrust share, clamps): set in
  the gains file, never tuned.
- ``switch``: an enum of named values (e.g. ``euler_axis | euler_vector |
  body_rates``); fixed when the model is generated or compiled, so no unused
  branch is computed. Files and ``--set`` take the name or the integer.
- ``model``: a value of the controller's nominal model (mass, inertia, motor
  limit ...), read from the nominal-model parameters, never from the truth plant.
- ``physical``: a value of the (truth) plant: the vehicle file, scenario
  ``plant_overrides``, ``--set truth.*``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

from mbd.core.errors import ModelError

KINDS = ("gain", "limit", "switch", "model", "physical")
SCALES = ("log", "lin")


@dataclass(frozen=True)
class Param:
    """One scalar parameter with its unit, allowed closed range and kind."""

    name: str
    unit: str
    lo: float
    hi: float
    doc: str = ""
    kind: str = "physical"
    tune: tuple[float, float, str] | None = None   # gains: (low, high, "log" | "lin")
    choices: tuple[str, ...] = ()                  # switches: value names; the value is the index
    default: float | None = None                   # switches: default index; others come from a file
    model: str = ""                                # model references: the nominal-model key

    def __post_init__(self):
        where = f"parameter '{self.name}'"
        if self.kind not in KINDS:
            raise ModelError(f"{where}: kind '{self.kind}' (allowed: {', '.join(KINDS)})")
        if self.kind == "gain":
            if self.tune is None:
                raise ModelError(f"{where}: a gain declares its tuning interval")
            lo, hi, scale = self.tune
            if scale not in SCALES or not (self.lo <= lo < hi <= self.hi) or (scale == "log" and lo <= 0):
                raise ModelError(f"{where}: tuning interval {self.tune} is not inside {self.lo} .. {self.hi} "
                                 f"with scale log|lin (log needs a positive low end)")
        elif self.tune is not None:
            raise ModelError(f"{where}: only gains are tuned")
        if self.kind == "switch":
            if not self.choices or self.lo != 0 or self.hi != len(self.choices) - 1 or self.default is None:
                raise ModelError(f"{where}: a switch needs named choices and a default")
        elif self.choices or (self.default is not None):
            raise ModelError(f"{where}: only switches have choices and a default")
        if (self.kind == "model") != bool(self.model):
            raise ModelError(f"{where}: a model reference names its nominal-model key (and only it does)")

    @property
    def allowed(self) -> str:
        if self.kind == "switch":
            return " | ".join(f"{c} ({i})" for i, c in enumerate(self.choices))
        return f"{self.lo:g} .. {self.hi:g} {self.unit}"

    def check(self, value, where: str) -> float:
        """The value as a float inside the range; ModelError naming the parameter otherwise."""
        if self.kind == "switch":
            return float(self.parse(value, where))
        if isinstance(value, bool):
            raise ModelError(f"{where}: '{self.name}' = {value!r} is not a number (allowed: {self.allowed})")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ModelError(f"{where}: '{self.name}' = {value!r} is not a number (allowed: {self.allowed})") \
                from None
        if not math.isfinite(v):
            raise ModelError(f"{where}: '{self.name}' = {v} is not finite (allowed: {self.allowed})")
        if not (self.lo <= v <= self.hi):
            raise ModelError(f"{where}: '{self.name}' = {v:g} is outside the allowed range {self.allowed}")
        return v

    def parse(self, value, where: str) -> float | int:
        """A value from a file or the command line: a number, or for switches a name or an integer."""
        if self.kind != "switch":
            return self.check(value, where)
        if isinstance(value, str):
            text = value.strip()
            if text in self.choices:
                return self.choices.index(text)
            if re.fullmatch(r"-?[0-9]{1,9}", text):   # ASCII digits only: int() also takes '١' and would
                value = int(text)                    # choke on '²' or 5000 digits
        if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(self.choices):
            return value
        if isinstance(value, float) and value.is_integer() and 0 <= value < len(self.choices):
            return int(value)
        raise ModelError(f"{where}: switch '{self.name}' = {value!r} is not one of {self.allowed}")

    def choice(self, value: float) -> str:
        """Name of a switch value."""
        return self.choices[int(value)]


def gain(name: str, unit: str, lo: float, hi: float, doc: str, tune: tuple[float, float, str]) -> Param:
    tune = None if tune is None else (float(tune[0]), float(tune[1]), tune[2])
    return Param(name, unit, float(lo), float(hi), doc, "gain", tune=tune)


def limit(name: str, unit: str, lo: float, hi: float, doc: str) -> Param:
    return Param(name, unit, float(lo), float(hi), doc, "limit")


def switch(name: str, choices: tuple[str, ...], default: str, doc: str) -> Param:
    if default not in choices:
        raise ModelError(f"switch '{name}': default '{default}' is not one of {choices}")
    return Param(name, "1", 0.0, float(len(choices) - 1), doc, "switch", choices=tuple(choices),
                 default=float(choices.index(default)))


def physical(name: str, unit: str, lo: float, hi: float, doc: str) -> Param:
    return Param(name, unit, float(lo), float(hi), doc, "physical")


def model_ref(p: Param, doc: str | None = None) -> Param:
    """A block parameter that is the nominal model's value of ``p`` (same name, unit and range)."""
    return Param(p.name, p.unit, p.lo, p.hi, doc or f"{p.doc} (nominal model)", "model", model=p.name)
