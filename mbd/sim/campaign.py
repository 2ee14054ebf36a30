"""Robustness campaigns: what a campaign file says, its sampling design, and the flights of one draw.

A campaign (TOML, models/campaigns/) names scenarios, controllers, a number of
draws, a master seed, a sampling method and distributions over the truth plant
(``truth.*``), optionally the nominal model (``nominal.*``), and scenario
quantities (gusts, sensor errors, payload steps, motor shutdowns). Draw ``d``
is one vehicle in one environment: every controller flies it in every
scenario with the same values and the same noise seed (paired draws), and the
controllers keep their nominal model unless the campaign sets or draws
``nominal.*``.

Everything here is a pure function of the campaign and the draw index: the
design (the uniform quantiles of every draw) is sampled once from the master
seed (``random``: one stream per draw; ``lhs`` / ``sobol``: scipy.stats.qmc),
the noise seed of draw ``d`` comes from the master seed and ``d`` only, so
rows do not depend on which process flies them or when. The engine that
distributes batches of draws (Dask), stores rows and writes the report lives
in mbd.app.campaign.
"""
from __future__ import annotations

import hashlib
import json
import math
import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np

import mbd.models
from mbd.core.errors import ModelError, unknown_key
from mbd.core.paramfile import read_toml
from mbd.core.paramset import NOMINAL, TRUTH, mismatch, section
from mbd.models.controllers import CONTROLLERS
from mbd.models.parameters import space
from mbd.models.variants import VARIANTS
from mbd.models.vehicle import PLANTS
from mbd.sim import feasibility
from mbd.sim.flights import apply_overrides, controller_values, scenario_values
from mbd.sim.metrics import flight_metrics
from mbd.sim.result import SimResult
from mbd.sim.scenario import GPS_PRESET, NOISE_GROUPS, Scenario, load_scenario, parse_scenario, reference
from mbd.sim.signals import signals
from mbd.sim.simulator import Simulator

CAMPAIGN_DIR = Path(mbd.models.__file__).resolve().parent / "campaigns"
FORMAT = 2                      # bump when the meaning of a row changes (2: feasibility columns)
SAMPLINGS = ("random", "lhs", "sobol")
DISTS = {"uniform": ({"low", "high"}, set()),
         "loguniform": ({"low", "high"}, set()),
         "normal": ({"mean", "std"}, {"low", "high"}),
         "choice": ({"values"}, {"weights"})}
SPEC_KEYS = {"dist", "low", "high", "mean", "std", "values", "weights", "relative", "same_as"}
TOP_KEYS = {"name", "title", "description", "scenarios", "controllers", "draws", "seed", "sampling", "batch",
            "plant", "variant", "duration_s", "set", "vary", "report"}
MAX_DRAWS = 1_000_000

# Scenario quantities a campaign may draw: group -> quantity -> (low, high, unit, what).
# None as a bound: the flight's duration (the shortest of the scenarios the group applies to).
GROUPS: dict[str, dict[str, tuple]] = {
    "gust": {"magnitude_N": (0.0, 100.0, "N", "horizontal mean gust force"),
             "direction_deg": (-360.0, 360.0, "deg", "direction of the horizontal mean gust, from +x toward +y"),
             "random_N": (0.0, 100.0, "N", "amplitude of the random gust part")},
    "sensors": {"preset": (None, None, "", "sensor-error preset (none | gps)"),
                "scale": (0.0, 100.0, "1", "factor on every sensor error's std and offset")},
    "payload": {"mass_kg": (-100.0, 100.0, "kg", "payload added at time_s (negative: released)"),
                "mass_share": (-0.9, 10.0, "1", "payload added at time_s, as a share of the drawn truth.m"),
                "time_s": (0.0, None, "s", "time of the payload step")},
    "motor_fault": {"start_s": (0.0, None, "s", "time the motors stop"),
                    "duration_s": (0.0, 3600.0, "s", "how long they stay off")},
}
GROUP_EXTRA = {"scenarios", "motors"}     # per group: which scenarios it applies to; fault: which motors
PRESETS = ("none", "gps")
HIGHER_IS_BETTER = {"min_z", "track_loss_s"}


def _bad(where: str, msg: str):
    """``file: key: what is allowed`` (``file: key = value; allowed: ...`` for a bad value)."""
    raise ModelError(f"{where} {msg}" if msg.startswith("= ") else f"{where}: {msg}")


def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _flatten(tbl: dict, prefix: str = "") -> dict[str, Any]:
    """Nested tables to dotted keys (``[set.fpid_tde] m_bar = 1`` and ``"fpid_tde.m_bar" = 1`` alike)."""
    out = {}
    for k, v in tbl.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


# --- distributions -----------------------------------------------------------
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
            return (self.const, self.const) if _num(self.const) else None
        if self.kind == "choice":
            nums = [v for v in self.values if _num(v)]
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


def _parse_dist(where: str, key: str, spec, allow_relative: bool, strings: tuple[str, ...] = ()) -> Dist:
    w = f"{where}: vary.{key}"
    if not isinstance(spec, dict):
        if _num(spec) and not strings:
            return Dist(key, "fixed", const=float(spec))
        if isinstance(spec, str) and strings:
            if spec not in strings:
                _bad(w, f"= {spec!r}; allowed: {' | '.join(strings)}")
            return Dist(key, "fixed", const=spec)
        _bad(w, "must be a number or a table with dist = " + " | ".join(DISTS)
             if not strings else f"must be one of {' | '.join(strings)} or a table with dist = \"choice\"")
    extra = set(spec) - SPEC_KEYS
    if extra:
        _bad(f"{w}.{sorted(extra)[0]}", f"unknown key (allowed: {', '.join(sorted(SPEC_KEYS))})")
    if "same_as" in spec:
        if set(spec) != {"same_as"}:
            _bad(w, "same_as stands alone (it reuses the other key's whole draw)")
        if not isinstance(spec["same_as"], str):
            _bad(f"{w}.same_as", "must be the qualified key of another drawn quantity")
        return Dist(key, "same_as", same_as=spec["same_as"])
    kind = spec.get("dist")
    if kind not in DISTS:
        _bad(f"{w}.dist", f"= {kind!r}; allowed: {' | '.join(DISTS)}")
    need, opt = DISTS[kind]
    for k in need:
        if k not in spec:
            _bad(w, f"dist = \"{kind}\" needs {', '.join(sorted(need))}")
    for k in set(spec) - need - opt - {"dist", "relative"}:
        _bad(f"{w}.{k}", f"not a parameter of dist = \"{kind}\" (allowed: {', '.join(sorted(need | opt))})")
    relative = spec.get("relative", False)
    if not isinstance(relative, bool):
        _bad(f"{w}.relative", "must be true or false")
    if relative and not allow_relative:
        _bad(f"{w}.relative", "only truth.* and nominal.* take relative = true (a factor on the flight's value)")
    if strings and kind != "choice":
        _bad(f"{w}.dist", f"= {kind!r}; allowed: choice (of {' | '.join(strings)})")
    if kind == "choice":
        vals = spec["values"]
        if not isinstance(vals, list) or not vals:
            _bad(f"{w}.values", "must be a non-empty list")
        for v in vals:
            if strings and v not in strings:
                _bad(f"{w}.values", f"{v!r} is not one of {' | '.join(strings)}")
            if not strings and not _num(v):
                _bad(f"{w}.values", f"{v!r} is not a finite number")
        weights = spec.get("weights", [1.0] * len(vals))
        if (not isinstance(weights, list) or len(weights) != len(vals)
                or not all(_num(x) and x > 0 for x in weights)):
            _bad(f"{w}.weights", f"must be {len(vals)} positive numbers")
        return Dist(key, "choice", values=tuple(v if strings else float(v) for v in vals),
                    weights=tuple(float(x) for x in weights), relative=relative)
    for k in need | (opt & set(spec)):
        if not _num(spec[k]):
            _bad(f"{w}.{k}", f"= {spec[k]!r}; must be a finite number")
    if kind == "normal":
        mean, std = float(spec["mean"]), float(spec["std"])
        if std <= 0:
            _bad(f"{w}.std", f"= {std:g}; must be > 0")
        lo, hi = float(spec.get("low", mean - 3 * std)), float(spec.get("high", mean + 3 * std))
        if not lo < hi or not lo <= mean <= hi:
            _bad(w, f"truncation low {lo:g} .. high {hi:g} must bracket the mean {mean:g}")
        return Dist(key, "normal", lo, hi, mean, std, relative=relative)
    lo, hi = float(spec["low"]), float(spec["high"])
    if not lo < hi:
        _bad(w, f"low {lo:g} must be below high {hi:g}")
    if kind == "loguniform" and lo <= 0:
        _bad(f"{w}.low", f"= {lo:g}; loguniform needs low > 0")
    return Dist(key, kind, lo, hi, relative=relative)


# --- the campaign ------------------------------------------------------------
@dataclass
class Campaign:
    where: str                          # the file (for messages)
    raw: dict                           # the file's content
    name: str
    title: str
    scenarios: tuple[Scenario, ...]     # as flown (durations applied)
    controllers: tuple[str, ...]
    draws: int
    seed: int
    sampling: str
    batch: int
    plant: str
    variant: str
    values: dict[str, dict[str, float]]           # per controller, before scenario and draw
    dists: dict[str, Dist]                        # vary key -> distribution
    targets: dict[str, tuple[str, ...]]           # group -> scenario names it applies to
    fault_motors: tuple[int, ...] | None = None   # motors of the drawn shutdown (None: the scenario's, or all)
    report_metrics: dict[str, list[str]] = field(default_factory=dict)

    @property
    def dims(self) -> tuple[str, ...]:
        """The sampled keys, in the order of the design's columns."""
        return tuple(sorted(k for k, d in self.dists.items() if d.sampled))

    @property
    def scenario_names(self) -> tuple[str, ...]:
        return tuple(sc.name for sc in self.scenarios)

    def batches(self) -> list[tuple[int, int]]:
        return [(d0, min(d0 + self.batch, self.draws)) for d0 in range(0, self.draws, self.batch)]

    def applies(self, group: str, scenario: str) -> bool:
        return scenario in self.targets.get(group, ())

    def keys_for(self, scenario: str) -> list[str]:
        """The vary keys that act on a scenario's flights."""
        return [k for k in sorted(self.dists) if k.split(".")[0] in (TRUTH, NOMINAL)
                or self.applies(k.split(".")[0], scenario)]

    def content(self) -> dict:
        """Everything that determines the rows (not the title, description or output names)."""
        return {"format": FORMAT, "scenarios": [{"name": sc.name, "data": sc.data} for sc in self.scenarios],
                "controllers": list(self.controllers), "draws": self.draws, "seed": self.seed,
                "sampling": self.sampling, "batch": self.batch, "plant": self.plant, "variant": self.variant,
                "values": self.values, "vary": {k: d.as_dict() for k, d in sorted(self.dists.items())},
                "targets": {g: list(v) for g, v in sorted(self.targets.items())},
                "fault_motors": list(self.fault_motors or ())}


def campaign_path(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    if not path.suffix:
        path = CAMPAIGN_DIR / f"{name_or_path}.toml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in CAMPAIGN_DIR.glob("*.toml")))
        raise ModelError(f"campaign '{name_or_path}' not found (known: {known})")
    return path


def load_campaign(name_or_path: str | Path, draws: int | None = None) -> Campaign:
    """Read and check a campaign file (``draws`` overrides its number of draws)."""
    path = campaign_path(name_or_path)
    data = read_toml(path)
    if draws is not None:
        data = dict(data, draws=draws)
    return parse_campaign(data, str(path))


def _int(where, v, lo, hi) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        _bad(where, f"= {v!r}; allowed: an integer in {lo} .. {hi}")
    return v


def parse_campaign(data: dict, where: str) -> Campaign:
    """Check a campaign's content; every problem is one ModelError line ``file: key: what is allowed``."""
    for k in data:
        if k not in TOP_KEYS:
            _bad(f"{where}: {k}", f"unknown key (allowed: {', '.join(sorted(TOP_KEYS))})")
    for req in ("name", "scenarios", "draws"):
        if req not in data:
            _bad(where, f"missing key '{req}'")
    for k in ("name", "title", "description"):
        if k in data and not isinstance(data[k], str):
            _bad(f"{where}: {k}", "must be a string")
    name = data["name"]
    if not name or not all(c.isalnum() or c in "-_" for c in name):
        _bad(f"{where}: name", f"= {name!r}; allowed: letters, digits, - and _")
    draws = _int(f"{where}: draws", data["draws"], 1, MAX_DRAWS)
    seed = _int(f"{where}: seed", data.get("seed", 0), 0, 2**32 - 1)
    batch = _int(f"{where}: batch", data.get("batch", 8), 1, 10_000)
    sampling = data.get("sampling", "sobol")
    if sampling not in SAMPLINGS:
        _bad(f"{where}: sampling", f"= {sampling!r}; allowed: {' | '.join(SAMPLINGS)}")
    plant = data.get("plant", "truth")
    if plant not in PLANTS:
        _bad(f"{where}: plant", f"= {plant!r}; allowed: {' | '.join(PLANTS)}")
    variant = data.get("variant", "refined")
    if variant not in VARIANTS:
        _bad(f"{where}: variant", f"= {variant!r}; allowed: {' | '.join(VARIANTS)}")
    ctrls = data.get("controllers", list(CONTROLLERS))
    if (not isinstance(ctrls, list) or not ctrls or len(set(ctrls)) != len(ctrls)
            or not all(isinstance(c, str) for c in ctrls)):
        _bad(f"{where}: controllers", f"must be a list of distinct names ({', '.join(CONTROLLERS)})")
    for c in ctrls:
        if c not in CONTROLLERS:
            _bad(f"{where}: controllers", f"unknown controller {c!r} (allowed: {', '.join(CONTROLLERS)})")
    names = data["scenarios"]
    if (not isinstance(names, list) or not names or len(set(names)) != len(names)
            or not all(isinstance(n, str) for n in names)):
        _bad(f"{where}: scenarios", "must be a non-empty list of distinct scenario names or .toml paths")
    scenarios = []
    for n in names:
        try:
            sc = load_scenario(n)
        except ModelError as exc:
            raise ModelError(f"{where}: scenarios: {exc}") from None
        if sc.sweep_values:
            _bad(f"{where}: scenarios", f"'{n}' is a sweep; a campaign flies single-flight scenarios")
        scenarios.append(sc)
    by_name = {sc.name: sc for sc in scenarios}
    if len(by_name) != len(scenarios):
        _bad(f"{where}: scenarios", "two scenarios have the same name")
    # shortened flights
    durs = data.get("duration_s", {})
    if not isinstance(durs, dict):
        _bad(f"{where}: duration_s", "must be a table scenario = seconds")
    for n, v in durs.items():
        if n not in by_name:
            _bad(f"{where}: duration_s.{n}", f"not a scenario of this campaign ({', '.join(by_name)})")
        if not _num(v) or not 0.02 <= v <= 3600:
            _bad(f"{where}: duration_s.{n}", f"= {v!r}; allowed: a number in 0.02 .. 3600")
        by_name[n] = _shortened(by_name[n], float(v), f"{where}: duration_s.{n}")
    scenarios = [by_name[sc.name] for sc in scenarios]
    # controller values: files, variant, then `set`
    values = controller_values(ctrls, variant)
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        _bad(f"{where}: set", "must be a table of qualified keys (fpid_tde.m_bar = 0.5, \"nominal.m\" = 0.8)")
    text = {}
    for k, v in _flatten(fixed).items():
        if not (_num(v) or isinstance(v, str)):
            _bad(f"{where}: set.{k}", f"= {v!r}; must be a number or a switch name")
        text[k] = repr(float(v)) if _num(v) else v
    apply_overrides(values, text, f"{where}: set")
    # distributions
    vary = data.get("vary", {})
    if not isinstance(vary, dict):
        _bad(f"{where}: vary", "must be a table")
    dists: dict[str, Dist] = {}
    targets: dict[str, tuple[str, ...]] = {}
    motors = None
    sp = {c: _space(c) for c in ctrls}
    for group, body in vary.items():
        if group in (TRUTH, NOMINAL):
            if not isinstance(body, dict):
                _bad(f"{where}: vary.{group}", "must be a table of parameters")
            for p, spec in body.items():
                key = f"{group}.{p}"
                known = set(sp[ctrls[0]].table)
                if key not in known:
                    raise unknown_key(f"{where}: vary", key, {k for k in known if k.startswith(group + ".")})
                if sp[ctrls[0]].table[key].kind == "switch":
                    _bad(f"{where}: vary.{key}", "is a switch; a campaign draws numbers")
                dists[key] = _parse_dist(where, key, spec, allow_relative=True)
        elif group in GROUPS:
            if not isinstance(body, dict):
                _bad(f"{where}: vary.{group}", f"must be a table (keys: {', '.join(sorted(GROUPS[group]))})")
            scen = body.get("scenarios", list(by_name))
            if (not isinstance(scen, list) or not scen
                    or not all(isinstance(s, str) and s in by_name for s in scen)):
                _bad(f"{where}: vary.{group}.scenarios",
                     f"must be a non-empty list of this campaign's scenarios ({', '.join(by_name)})")
            targets[group] = tuple(s for s in by_name if s in scen)
            for q, spec in body.items():
                if q == "scenarios":
                    continue
                if q == "motors" and group == "motor_fault":
                    if (not isinstance(spec, list) or not spec or len(set(spec)) != len(spec)
                            or not all(isinstance(m, int) and not isinstance(m, bool) and 1 <= m <= 4
                                       for m in spec)):
                        _bad(f"{where}: vary.motor_fault.motors", f"must be distinct motor numbers 1..4, got {spec!r}")
                    motors = tuple(spec)
                    continue
                if q not in GROUPS[group]:
                    allowed = sorted(GROUPS[group]) + ["scenarios"] + (["motors"] if group == "motor_fault" else [])
                    _bad(f"{where}: vary.{group}.{q}", f"unknown key (allowed: {', '.join(allowed)})")
                dists[f"{group}.{q}"] = _parse_dist(where, f"{group}.{q}", spec, allow_relative=False,
                                                    strings=PRESETS if (group, q) == ("sensors", "preset") else ())
        else:
            _bad(f"{where}: vary.{group}", f"unknown key (allowed: {', '.join([TRUTH, NOMINAL, *GROUPS])})")
    for k, d in dists.items():
        if d.kind == "same_as":
            src = dists.get(d.same_as)
            if src is None or not src.sampled:
                _bad(f"{where}: vary.{k}.same_as", f"'{d.same_as}' is not a drawn quantity of this campaign "
                     f"(drawn: {', '.join(sorted(x for x, y in dists.items() if y.sampled)) or 'none'})")
            if k.split(".")[0] not in (TRUTH, NOMINAL) or d.same_as.split(".")[0] not in (TRUTH, NOMINAL):
                _bad(f"{where}: vary.{k}.same_as", "same_as ties truth.* and nominal.* parameters only")
    if "payload" in targets:
        got = {k.split(".")[1] for k in dists if k.startswith("payload.")}
        if "time_s" not in got or not got & {"mass_kg", "mass_share"} or {"mass_kg", "mass_share"} <= got:
            _bad(f"{where}: vary.payload", "needs time_s and one of mass_kg, mass_share")
    c = Campaign(where, data, name, data.get("title", name), tuple(scenarios), tuple(ctrls), draws, seed,
                 sampling, batch, plant, variant, values, dists, targets, motors)
    if "motor_fault" in targets:
        got = {k.split(".")[1] for k in dists if k.startswith("motor_fault.")}
        for s in targets["motor_fault"]:
            if not by_name[s].faults and got != {"start_s", "duration_s"}:
                _bad(f"{where}: vary.motor_fault", f"scenario '{s}' has no [[motor_fault]]: give start_s and duration_s")
    _check_bounds(c)
    c.report_metrics = _report_metrics(c, data.get("report", {}))
    return c


def _shortened(sc: Scenario, dur: float, where: str) -> Scenario:
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in sc.data.items()}
    data["duration_s"] = dur
    win = data.get("metrics", {}).get("window_s")
    if win is not None:
        if win[0] >= dur:
            _bad(where, f"= {dur:g} s ends before the metrics window starts ({win[0]:g} s)")
        data["metrics"]["window_s"] = [win[0], min(win[1], dur)]
    for f in sc.faults:
        if f["start_s"] >= dur:
            _bad(where, f"= {dur:g} s ends before the motor shutdown at {f['start_s']:g} s")
    for ev in data.get("payload", []):
        if ev["time_s"] >= dur:
            _bad(where, f"= {dur:g} s ends before the payload step at {ev['time_s']:g} s")
    out = parse_scenario(data, where)
    out.path = sc.path
    return out


def _check_bounds(c: Campaign) -> None:
    """Every value a draw can take lies inside the quantity's declared range, for every scenario."""
    for key, d in c.dists.items():
        src = c.dists[d.same_as] if d.kind == "same_as" else d
        b = src.numeric_bounds()
        group, q = key.split(".", 1)
        w = f"{c.where}: vary.{key}"
        if group in (TRUTH, NOMINAL):
            if b is None:
                _bad(w, "must take numbers")
            p = _space(c.controllers[0]).table[key]
            for sc in c.scenarios:
                base = _with_overrides(sc, c.values[c.controllers[0]], c.controllers[0])[key]
                lo, hi = (b[0] * base, b[1] * base) if src.relative else b
                if lo < p.lo or hi > p.hi:
                    what = (f"x {b[0]:g} .. {b[1]:g} of {base:g} {p.unit} gives {lo:g} .. {hi:g}" if src.relative
                            else f"{lo:g} .. {hi:g}")
                    _bad(w, f"{what} is outside the allowed range {p.allowed}")
            continue
        lo_a, hi_a, unit, _ = GROUPS[group][q]
        if (group, q) == ("sensors", "preset"):
            continue
        if b is None:
            _bad(w, "must take numbers")
        if hi_a is None:
            hi_a = min(sc.duration_s for sc in c.scenarios if sc.name in c.targets[group])
            if b[1] >= hi_a:
                _bad(w, f"{b[0]:g} .. {b[1]:g} {unit} is outside the allowed range {lo_a:g} .. < {hi_a:g} {unit} "
                     f"(the flight's duration)")
        if b[0] < lo_a or b[1] > hi_a:
            _bad(w, f"{b[0]:g} .. {b[1]:g} {unit} is outside the allowed range {lo_a:g} .. {hi_a:g} {unit}")


def _report_metrics(c: Campaign, rep) -> dict[str, list[str]]:
    if not isinstance(rep, dict) or set(rep) - {"metrics"}:
        _bad(f"{c.where}: report", "allowed: a table with metrics.<scenario> = [metric names]")
    m = rep.get("metrics", {})
    if not isinstance(m, dict):
        _bad(f"{c.where}: report.metrics", "must be a table scenario = [metric names]")
    out = {}
    for s, lst in m.items():
        if s not in c.scenario_names:
            _bad(f"{c.where}: report.metrics.{s}", f"not a scenario of this campaign ({', '.join(c.scenario_names)})")
        if not isinstance(lst, list) or not lst or not all(isinstance(x, str) for x in lst):
            _bad(f"{c.where}: report.metrics.{s}", "must be a non-empty list of metric names")
        out[s] = list(lst)
    return out        # names are checked against the probe flights' metrics (mbd.app.campaign)


# --- the design and the draws -----------------------------------------------
def _stream(seed: int, *key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))


def design(c: Campaign) -> np.ndarray:
    """(draws, dims) uniform quantiles in [0, 1): the whole design, sampled once from the master seed."""
    k = len(c.dims)
    if k == 0:
        return np.zeros((c.draws, 0))
    if c.sampling == "random":
        return np.array([_stream(c.seed, 1, d).random(k) for d in range(c.draws)])
    from scipy.stats import qmc
    rng = _stream(c.seed, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # Sobol's balance warning for N not a power of two
        eng = qmc.Sobol(k, scramble=True, rng=rng) if c.sampling == "sobol" else qmc.LatinHypercube(k, rng=rng)
        return np.asarray(eng.random(c.draws), dtype=np.float64)


def draw_seed(c: Campaign, d: int) -> int:
    """The noise seed of draw ``d`` (every controller and scenario of the draw flies it)."""
    return int(np.random.SeedSequence(c.seed, spawn_key=(0, d)).generate_state(1, np.uint32)[0])


def drawn(c: Campaign, u: np.ndarray) -> dict[str, Any]:
    """The drawn number (a factor for relative keys) or name of every vary key for one design row."""
    q = dict(zip(c.dims, (float(x) for x in u)))
    out = {}
    for k, d in c.dists.items():
        if d.kind == "same_as":
            out[k] = c.dists[d.same_as].value(q[d.same_as])
        else:
            out[k] = d.value(q.get(k, 0.0))
    return out


def _rot(v, ang):
    c, s = math.cos(ang), math.sin(ang)
    return [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]


def draw_scenario(c: Campaign, sc: Scenario, dr: Mapping[str, Any], truth_m: float) -> Scenario:
    """The scenario as flown in a draw: gusts, sensors, payload and motor shutdown drawn."""
    data = {k: (dict(v) if isinstance(v, dict) else list(v) if isinstance(v, list) else v)
            for k, v in sc.data.items()}
    g = {k.split(".", 1)[1]: v for k, v in dr.items() if k.startswith("gust.")}
    if g and c.applies("gust", sc.name):
        gust = dict(data.get("gust", {}), enabled=True)
        mean = list(gust.get("mean_N", [1.8, 1.8, 1.4]))
        amp = list(gust.get("amplitude_N", [0.1, 0.1, 0.075]))
        heading = math.atan2(mean[1], mean[0])
        if "direction_deg" in g:
            turn = math.radians(g["direction_deg"]) - heading
            mean, amp, heading = _rot(mean, turn), _rot(amp, turn), heading + turn
        if "magnitude_N" in g:
            mean = [g["magnitude_N"] * math.cos(heading), g["magnitude_N"] * math.sin(heading), mean[2]]
        gust.update(mean_N=mean, amplitude_N=amp)
        if "random_N" in g:
            gust["random_N"] = g["random_N"]
        data["gust"] = gust
    s = {k.split(".", 1)[1]: v for k, v in dr.items() if k.startswith("sensors.")}
    if s and c.applies("sensors", sc.name):
        sensors = dict(data.get("sensors", {}))
        if "preset" in s:
            sensors["preset"] = s["preset"]
        if "scale" in s:
            k = s["scale"]
            for grp in NOISE_GROUPS:
                if sensors.get("preset", "none") == "gps" or grp in sensors:
                    spec = {**GPS_PRESET[grp], **sensors.get(grp, {})}
                    spec["std"] = [k * x for x in spec["std"]]
                    spec["offset"] = [k * x for x in spec["offset"]]
                    sensors[grp] = spec
        data["sensors"] = sensors
    if c.applies("payload", sc.name):
        mass = dr["payload.mass_kg"] if "payload.mass_kg" in dr else dr["payload.mass_share"] * truth_m
        data["payload"] = list(data.get("payload", [])) + [{"time_s": dr["payload.time_s"], "mass_kg": mass}]
    if c.applies("motor_fault", sc.name):
        faults = [dict(f) for f in sc.faults] or [{"start_s": 0.0, "duration_s": 0.0, "motors": [1, 2, 3, 4]}]
        if c.fault_motors:
            faults[0]["motors"] = list(c.fault_motors)
        for q in ("start_s", "duration_s"):
            if f"motor_fault.{q}" in dr:
                faults[0][q] = dr[f"motor_fault.{q}"]
        data["motor_fault"] = faults
    out = parse_scenario(data, f"{c.where}: scenario '{sc.name}' as drawn")
    out.path = sc.path
    return out


@lru_cache(maxsize=None)
def _space(controller: str):
    """The controller's parameter space, built once per process (building it builds the blocks)."""
    return space(controller)


def _with_overrides(sc: Scenario, values: Mapping[str, float], controller: str) -> dict[str, float]:
    return scenario_values(sc, values, controller) if sc.data.get("plant_overrides") else dict(values)


_SIMS: dict[tuple, Simulator] = {}


def campaign_simulator(plant: str, controller: str, values: Mapping[str, float]) -> Simulator:
    """The compiled simulator for a flight's values (one per plant, controller and switch set, per process)."""
    sp = _space(controller)
    sw = tuple(sorted((k, int(v)) for k, v in values.items() if k in sp.table and sp.table[k].kind == "switch"))
    key = (plant, controller, sw)
    if key not in _SIMS:
        _SIMS[key] = Simulator(plant, controller, dict(sw), backend="casadi")
    return _SIMS[key]


def draw_values(c: Campaign, sc: Scenario, controller: str, dr: Mapping[str, Any]) -> dict[str, float]:
    """A controller's values in a draw: files, ``set``, the scenario's plant_overrides, then the draw."""
    vals = _with_overrides(sc, c.values[controller], controller)
    sp = _space(controller)
    for k, v in dr.items():
        if k.split(".")[0] in (TRUTH, NOMINAL):
            d = c.dists[c.dists[k].same_as] if c.dists[k].kind == "same_as" else c.dists[k]
            x = v * vals[k] if d.relative else v
            vals[k] = sp.table[k].check(x, f"{c.where}: vary.{k}")
    return vals


# --- fingerprints --------------------------------------------------------------
_MODEL_HASHES: dict[tuple, str] = {}


def model_hash(sim) -> str:
    """Hash of the compiled rollout's C source (what the casadi backend compiles), per simulator."""
    key = (sim.plant_kind, sim.controller, tuple(sorted(sim.switches.items())))
    if key not in _MODEL_HASHES:
        from mbd.core import cbuild
        from mbd.core.compose import rollout_function
        fn = rollout_function(sim.loop, sim.backend.frames_per_chunk, f"rollout_{sim.tag}")
        _MODEL_HASHES[key] = hashlib.sha256(cbuild.emit_c([fn], fn.name()).encode()).hexdigest()[:16]
    return _MODEL_HASHES[key]


def code_hash() -> str:
    """Hash of the sources that turn values into rows (signals, metrics, this module) and the
    versions of the libraries that draw the noise and the design."""
    import casadi
    import scipy

    import mbd.sim.flights
    import mbd.sim.metrics
    import mbd.sim.scenario
    h = hashlib.sha256()
    for mod in (mbd.sim.flights, mbd.sim.metrics, mbd.sim.scenario, feasibility):
        h.update(Path(mod.__file__).read_bytes())
    h.update(Path(__file__).read_bytes())
    h.update(f"{np.__version__} {scipy.__version__} {casadi.__version__}".encode())
    return h.hexdigest()[:16]


def simulators(c: Campaign) -> dict[tuple[str, str], Any]:
    """The compiled simulator of every (scenario, controller) (one per switch set; cached per process)."""
    return {(sc.name, ctrl): campaign_simulator(c.plant, ctrl, _with_overrides(sc, c.values[ctrl], ctrl))
            for sc in c.scenarios for ctrl in c.controllers}


def fingerprint(c: Campaign) -> dict:
    """What the rows of this campaign depend on besides its content: the models and the code."""
    models = {f"{s}/{ctrl}": model_hash(sim) for (s, ctrl), sim in simulators(c).items()}
    return {"models": models, "code": code_hash()}


def campaign_key(c: Campaign, fp: Mapping) -> str:
    text = json.dumps({"content": c.content(), "fingerprint": fp}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# --- flights and rows ----------------------------------------------------------
def _failure_flags(m: dict, sc: Scenario) -> dict[str, bool]:
    """What went wrong: non-finite, ground contact (from the air), track lost, not recovered."""
    min_z = m.get("min_z")
    ground = (sc.start_position[2] > 0 and min_z is not None and min_z <= 0.0) or bool(m.get("ground_contact"))
    return {"fail_nonfinite": not m.get("finite", False), "fail_ground": bool(ground),
            "fail_track": m.get("track_loss_s") is not None,
            "fail_recovery": "recovered" in m and not m["recovered"]}


def _verdict(flags: Mapping[str, bool], fault_scenario: bool) -> bool:
    """A fault scenario fails when the flight does not recover (a track loss that settles is a recovery);
    any other when it loses the track; both when non-finite or on the ground."""
    return (flags["fail_nonfinite"] or flags["fail_ground"] or flags["fail_recovery"]
            or (flags["fail_track"] and not fault_scenario))


def _metrics(res: SimResult, sc: Scenario, payload_t: float | None) -> dict:
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = flight_metrics(res, sc)
        m["rmse_pos"] = float(math.sqrt(m["rmse_x"] ** 2 + m["rmse_y"] ** 2 + m["rmse_z"] ** 2))
        if payload_t is not None:
            after = res.t >= payload_t
            zref = reference(sc, res.t)["pos"][:, 2]
            drop = zref[after] - res["p_z"][after]
            m["payload_drop"] = float(max(0.0, np.max(drop))) if drop.size else float("nan")
    for k, v in m.items():    # NaN and inf as null: a non-finite flight is flagged, its figures are unknown
        if isinstance(v, float) and not math.isfinite(v):
            m[k] = None
    return m


def fly_draw(c: Campaign, d: int, u: np.ndarray, scenarios=None, controllers=None, keep: bool = False):
    """Every flight of draw ``d`` (design row ``u``): rows, and with ``keep`` the SimResults.

    A flight that raises is a row with its error and ``failed``; it never stops the campaign.
    """
    dr = drawn(c, u)
    seed = draw_seed(c, d)
    rows, results = [], {}
    for sc0 in c.scenarios:
        if scenarios is not None and sc0.name not in scenarios:
            continue
        exo_cache: dict = {}
        for ctrl in c.controllers:
            if controllers is not None and ctrl not in controllers:
                continue
            row: dict[str, Any] = {"draw": d, "scenario": sc0.name, "controller": ctrl, "seed": seed}
            try:
                vals = draw_values(c, sc0, ctrl, dr)
                for k in c.keys_for(sc0.name):     # what was drawn, also when the scenario cannot be flown
                    row[k] = vals[k] if k in vals else dr[k]
                sc = draw_scenario(c, sc0, dr, vals[f"{TRUTH}.m"])
                if c.applies("payload", sc0.name):
                    row["payload.mass_kg"] = sc.data["payload"][-1]["mass_kg"]
                for k, v in mismatch(vals).items():
                    row[f"mismatch.{k}"] = v
                row.update(feasibility.scenario_feasibility(sc, section(vals, TRUTH)).row())   # from the truth alone
                sim = campaign_simulator(c.plant, ctrl, vals)
                names = sim.loop.exo.names
                if names not in exo_cache:
                    exo_cache[names] = signals(sc, names, sim.loop.dt, seed)
                res = sim.run(exo_cache[names], sim.param_vector(vals),
                              sim.initial_state(vals, sc.start_position, sc.start_yaw))
                payload_t = sc.data["payload"][-1]["time_s"] if c.applies("payload", sc0.name) else None
                m = _metrics(res, sc, payload_t)
                flags = _failure_flags(m, sc)
                row.update(flags, error="", failed=_verdict(flags, "recovered" in m))
                row.update(m)
                if keep:
                    res.meta.update(scenario=sc.name, controller=ctrl, plant=c.plant, backend="casadi", seed=seed,
                                    campaign=c.name, draw=d, drawn=dict(dr),
                                    model={"truth": {k[6:]: v for k, v in vals.items() if k.startswith("truth.")},
                                           "nominal": {k[8:]: v for k, v in vals.items() if k.startswith("nominal.")},
                                           "mismatch": mismatch(vals)},
                                    switches={k: sim.space.table[k].choice(v) for k, v in sim.switches.items()})
                    results[(sc0.name, ctrl)] = (sc, res)
            except Exception as exc:          # a recorded failure, never a crash of the campaign
                msg = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
                row.update(fail_nonfinite=False, fail_ground=False, fail_track=False, fail_recovery=False,
                           error=msg, failed=True)
            rows.append(row)
    return (rows, results) if keep else rows


@dataclass
class BatchJob:
    """What one task flies: a range of draws of a campaign, with their design rows."""

    campaign: Campaign
    d0: int
    d1: int
    u: np.ndarray                   # (d1 - d0, dims)
    fingerprint: dict               # what the client computed: the worker checks it flies the same


_CHECKED: set = set()


def _ensure_cache() -> None:
    """A worker whose build cache cannot be written (a read-only install on a cluster node) compiles
    into a private temporary folder instead: once per node and user, reused by later workers."""
    import os
    import tempfile

    from mbd.core import cbuild
    d = cbuild.cache_dir()
    try:
        d.mkdir(parents=True, exist_ok=True)
        if os.access(d, os.W_OK):
            return
    except OSError:
        pass
    os.environ["MBD_CACHE_DIR"] = str(Path(tempfile.gettempdir()) / f"mbd-cache-{os.getuid()}")


def check_fingerprint(c: Campaign, expected: Mapping) -> None:
    """Refuse to fly when this process would compile other models or run other code than the client."""
    token = json.dumps(expected, sort_keys=True)
    if token in _CHECKED:
        return
    _ensure_cache()
    got = fingerprint(c)
    if got != dict(expected):
        diff = [k for k in expected["models"] if got["models"].get(k) != expected["models"][k]]
        what = f"models {', '.join(diff)}" if diff else "code (signals, metrics, campaign) or library versions"
        raise ModelError(f"campaign '{c.name}': this worker would fly other {what} than the client "
                         f"(install the same version of the toolchain on every worker)")
    _CHECKED.add(token)


def run_batch(job: BatchJob) -> dict:
    """Fly draws ``d0 .. d1 - 1``: every scenario with every controller. Runs on a worker."""
    import os
    import time
    t0 = time.perf_counter()
    check_fingerprint(job.campaign, job.fingerprint)
    rows = []
    for i, d in enumerate(range(job.d0, job.d1)):
        rows.extend(fly_draw(job.campaign, d, job.u[i]))
    return {"d0": job.d0, "d1": job.d1, "rows": rows, "seconds": time.perf_counter() - t0, "pid": os.getpid()}


def warm_up(c: Campaign, expected: Mapping) -> int:
    """Compile (or load from the cache) every model of the campaign in this process; check the fingerprint."""
    import os
    check_fingerprint(c, expected)
    return os.getpid()
