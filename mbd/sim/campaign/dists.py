"""What a campaign draws: one quantity's distribution, parsed from its table, and its inverse CDF.

``[vary.<group>.<quantity>]`` (or an inline table) with ``dist = "uniform" | "loguniform" | "normal" |
"choice"``, ``relative = true`` (a factor on the flight's value: truth.* and nominal.* only), or
``same_as`` another quantity's draw, or a plain number (fixed). ``Dist.value(u)`` maps a uniform
quantile of the design to the drawn value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mbd.core.errors import ModelError

DISTS = {"uniform": ({"low", "high"}, set()),
         "loguniform": ({"low", "high"}, set()),
         "normal": ({"mean", "std"}, {"low", "high"}),
         "choice": ({"values"}, {"weights"})}
SPEC_KEYS = {"dist", "low", "high", "mean", "std", "values", "weights", "relative", "same_as"}


def bad(where: str, msg: str):
    """``file: key: what is allowed`` (``file: key = value; allowed: ...`` for a bad value)."""
    raise ModelError(f"{where} {msg}" if msg.startswith("= ") else f"{where}: {msg}")


def is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def flatten(tbl: dict, prefix: str = "") -> dict[str, Any]:
    """Nested tables to dotted keys (``[set.fpid_tde] m_bar = 1`` and ``"fpid_tde.m_bar" = 1`` alike)."""
    out = {}
    for k, v in tbl.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@dataclass(frozen=True)
class Dist:
    """One drawn (or fixed) quantity; ``value(u)`` maps a uniform quantile to it (inverse CDF)."""

    key: str
    kind: str                       # uniform | loguniform | normal | choice | fixed | same_as
    low: float = 0.0
    high: float = 0.0
    mean: float = 0.0
    std: float = 0.0
    values: tuple = ()
    weights: tuple = ()
    relative: bool = False          # a factor on the flight's baseline value
    same_as: str = ""               # the key whose quantile this one reuses
    const: Any = None

    @property
    def sampled(self) -> bool:
        return self.kind not in ("fixed", "same_as")

    def numeric_bounds(self) -> tuple[float, float] | None:
        if self.kind == "fixed":
            return (self.const, self.const) if is_num(self.const) else None
        if self.kind == "choice":
            nums = [v for v in self.values if is_num(v)]
            return (min(nums), max(nums)) if len(nums) == len(self.values) else None
        return (self.low, self.high)

    def value(self, u: float):
        if self.kind == "fixed":
            return self.const
        if self.kind == "uniform":
            return self.low + u * (self.high - self.low)
        if self.kind == "loguniform":
            return math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        if self.kind == "normal":    # truncated to [low, high]
            from scipy.stats import norm
            a, b = norm.cdf((self.low - self.mean) / self.std), norm.cdf((self.high - self.mean) / self.std)
            return float(min(max(self.mean + self.std * norm.ppf(a + u * (b - a)), self.low), self.high))
        if self.kind == "choice":
            w = np.cumsum(self.weights) / np.sum(self.weights)
            return self.values[min(int(np.searchsorted(w, u, side="right")), len(self.values) - 1)]
        raise AssertionError(self.kind)

    def as_dict(self) -> dict:
        d = {"dist": self.kind}
        if self.kind in ("uniform", "loguniform", "normal"):
            d.update(low=self.low, high=self.high)
        if self.kind == "normal":
            d.update(mean=self.mean, std=self.std)
        if self.kind == "choice":
            d.update(values=list(self.values), weights=list(self.weights))
        if self.kind == "fixed":
            d["value"] = self.const
        if self.kind == "same_as":
            d["same_as"] = self.same_as
        if self.relative:
            d["relative"] = True
        return d


def parse_dist(where: str, key: str, spec, allow_relative: bool, strings: tuple[str, ...] = ()) -> Dist:
    w = f"{where}: vary.{key}"
    if not isinstance(spec, dict):
        if is_num(spec) and not strings:
            return Dist(key, "fixed", const=float(spec))
        if isinstance(spec, str) and strings:
            if spec not in strings:
                bad(w, f"= {spec!r}; allowed: {' | '.join(strings)}")
            return Dist(key, "fixed", const=spec)
        bad(w, "must be a number or a table with dist = " + " | ".join(DISTS)
             if not strings else f"must be one of {' | '.join(strings)} or a table with dist = \"choice\"")
    extra = set(spec) - SPEC_KEYS
    if extra:
        bad(f"{w}.{sorted(extra)[0]}", f"unknown key (allowed: {', '.join(sorted(SPEC_KEYS))})")
    if "same_as" in spec:
        if set(spec) != {"same_as"}:
            bad(w, "same_as stands alone (it reuses the other key's whole draw)")
        if not isinstance(spec["same_as"], str):
            bad(f"{w}.same_as", "must be the qualified key of another drawn quantity")
        return Dist(key, "same_as", same_as=spec["same_as"])
    kind = spec.get("dist")
    if kind not in DISTS:
        bad(f"{w}.dist", f"= {kind!r}; allowed: {' | '.join(DISTS)}")
    need, opt = DISTS[kind]
    for k in need:
        if k not in spec:
            bad(w, f"dist = \"{kind}\" needs {', '.join(sorted(need))}")
    for k in set(spec) - need - opt - {"dist", "relative"}:
        bad(f"{w}.{k}", f"not a parameter of dist = \"{kind}\" (allowed: {', '.join(sorted(need | opt))})")
    relative = spec.get("relative", False)
    if not isinstance(relative, bool):
        bad(f"{w}.relative", "must be true or false")
    if relative and not allow_relative:
        bad(f"{w}.relative", "only truth.* and nominal.* take relative = true (a factor on the flight's value)")
    if strings and kind != "choice":
        bad(f"{w}.dist", f"= {kind!r}; allowed: choice (of {' | '.join(strings)})")
    if kind == "choice":
        vals = spec["values"]
        if not isinstance(vals, list) or not vals:
            bad(f"{w}.values", "must be a non-empty list")
        for v in vals:
            if strings and v not in strings:
                bad(f"{w}.values", f"{v!r} is not one of {' | '.join(strings)}")
            if not strings and not is_num(v):
                bad(f"{w}.values", f"{v!r} is not a finite number")
        weights = spec.get("weights", [1.0] * len(vals))
        if (not isinstance(weights, list) or len(weights) != len(vals)
                or not all(is_num(x) and x > 0 for x in weights)):
            bad(f"{w}.weights", f"must be {len(vals)} positive numbers")
        return Dist(key, "choice", values=tuple(v if strings else float(v) for v in vals),
                    weights=tuple(float(x) for x in weights), relative=relative)
    for k in need | (opt & set(spec)):
        if not is_num(spec[k]):
            bad(f"{w}.{k}", f"= {spec[k]!r}; must be a finite number")
    if kind == "normal":
        mean, std = float(spec["mean"]), float(spec["std"])
        if std <= 0:
            bad(f"{w}.std", f"= {std:g}; must be > 0")
        lo, hi = float(spec.get("low", mean - 3 * std)), float(spec.get("high", mean + 3 * std))
        if not lo < hi or not lo <= mean <= hi:
            bad(w, f"truncation low {lo:g} .. high {hi:g} must bracket the mean {mean:g}")
        return Dist(key, "normal", lo, hi, mean, std, relative=relative)
    lo, hi = float(spec["low"]), float(spec["high"])
    if not lo < hi:
        bad(w, f"low {lo:g} must be below high {hi:g}")
    if kind == "loguniform" and lo <= 0:
        bad(f"{w}.low", f"= {lo:g}; loguniform needs low > 0")
    return Dist(key, kind, lo, hi, relative=relative)
