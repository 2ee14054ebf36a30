"""The campaign file: its format, its validation, and the Campaign it describes.

A campaign (TOML: the built-in ones in models/campaigns/, a project's in its ``[tool.mbd] campaigns``
folder, which win by name; models/campaigns/default.toml documents the format) names scenarios,
controllers (default: every registered law, the baseline first), a number of draws, a master seed, a
sampling method and distributions over the truth plant (``truth.*``), optionally the nominal model
(``nominal.*``), and scenario quantities (gusts, sensor errors, payload steps, motor shutdowns). Draw ``d`` is one vehicle in one environment:
every controller flies it in every scenario with the same values and the same noise seed (paired
draws), and the controllers keep their nominal model unless the campaign sets or draws ``nominal.*``.
Every problem of a file is one ModelError line ``file: key: what is allowed``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mbd.core import paths
from mbd.core.errors import ModelError, unknown_key
from mbd.core.inputfile import read_toml
from mbd.core.paramset import NOMINAL, TRUTH
from mbd.models.controllers import CONTROLLERS, run_order
from mbd.models.parameters import space
from mbd.models.variants import VARIANTS
from mbd.models.airframe import n_motors
from mbd.models.vehicle import PLANTS, vehicle_table
from mbd.sim.campaign.dists import Dist, bad, flatten, is_num, parse_dist
from mbd.sim.scenario import Scenario, load_scenario, parse_scenario
from mbd.sim.values import controller_values, flight_values

CAMPAIGN_DIR = paths.package_dir("mbd.models") / "campaigns"   # the built-in ones (package data)
FORMAT = 2                      # bump when the meaning of a row changes (2: feasibility columns)
SAMPLINGS = ("random", "lhs", "sobol")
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
                    "duration_s": (0.0, 3600.0, "s", "how long they stay off"),
                    "motor": (1.0, 12.0, "1", "the one motor that fails, a whole number 1..N of the airframe "
                                              "(e.g. a choice; rounded)"),
                    "detect_s": (0.0, 3600.0, "s", "how long until the allocator is told"),
                    "fraction": (0.0, 1.0, "1", "share of F_max the failed motor's thrust is stuck at")},
}
GROUP_EXTRA = {"scenarios", "motors"}     # per group: which scenarios it applies to; fault: which motors
PRESETS = ("none", "gps")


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


def campaign_files() -> dict[str, Path]:
    """Every campaign file by name: the built-in ones, then the project's (which win by name)."""
    folders = [CAMPAIGN_DIR] + ([paths.project().campaigns] if paths.project().campaigns else [])
    return {p.stem: p for d in folders for p in sorted(d.glob("*.toml"))}


def campaign_path(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    files = campaign_files()
    if not path.suffix:
        path = files.get(str(name_or_path), CAMPAIGN_DIR / f"{name_or_path}.toml")
    if not path.exists():
        raise ModelError(f"campaign '{name_or_path}' not found (known: {', '.join(sorted(files))})")
    return path


def load_campaign(name_or_path: str | Path, draws: int | None = None, controllers=None) -> Campaign:
    """Read and check a campaign file (``draws`` overrides its number of draws, ``controllers`` its laws)."""
    path = campaign_path(name_or_path)
    data = read_toml(path)
    if draws is not None:
        data = dict(data, draws=draws)
    if controllers is not None:
        data = dict(data, controllers=list(controllers))
    return parse_campaign(data, str(path))


def _int(where, v, lo, hi) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        bad(where, f"= {v!r}; allowed: an integer in {lo} .. {hi}")
    return v


def parse_campaign(data: dict, where: str) -> Campaign:
    """Check a campaign's content; every problem is one ModelError line ``file: key: what is allowed``."""
    top = _top_level(data, where)
    ctrls, by_name = top["controllers"], _scenarios(data, where)
    values = _values(data, where, ctrls, top["variant"])
    dists, targets, motors = _vary(data, where, ctrls, by_name)
    _check_vary(where, dists, targets, by_name)
    c = Campaign(where, data, top["name"], data.get("title", top["name"]), tuple(by_name.values()), tuple(ctrls),
                 top["draws"], top["seed"], top["sampling"], top["batch"], top["plant"], top["variant"], values,
                 dists, targets, motors)
    _check_bounds(c)
    _check_total_mass(c)
    c.report_metrics = _report_metrics(c, data.get("report", {}))
    return c


def _top_level(data: dict, where: str) -> dict[str, Any]:
    """The keys, the name, the numbers and the names of plant, variant and controllers."""
    for k in data:
        if k not in TOP_KEYS:
            bad(f"{where}: {k}", f"unknown key (allowed: {', '.join(sorted(TOP_KEYS))})")
    for req in ("name", "scenarios", "draws"):
        if req not in data:
            bad(where, f"missing key '{req}'")
    for k in ("name", "title", "description"):
        if k in data and not isinstance(data[k], str):
            bad(f"{where}: {k}", "must be a string")
    name = data["name"]
    if not name or not all(c.isalnum() or c in "-_" for c in name):
        bad(f"{where}: name", f"= {name!r}; allowed: letters, digits, - and _")
    top = {"name": name, "draws": _int(f"{where}: draws", data["draws"], 1, MAX_DRAWS),
           "seed": _int(f"{where}: seed", data.get("seed", 0), 0, 2**32 - 1),
           "batch": _int(f"{where}: batch", data.get("batch", 8), 1, 10_000),
           "sampling": data.get("sampling", "sobol"), "plant": data.get("plant", "truth"),
           "variant": data.get("variant", "refined")}
    for key, allowed in (("sampling", SAMPLINGS), ("plant", PLANTS), ("variant", VARIANTS)):
        if top[key] not in allowed:
            bad(f"{where}: {key}", f"= {top[key]!r}; allowed: {' | '.join(allowed)}")
    ctrls = data.get("controllers", list(run_order()))
    if (not isinstance(ctrls, list) or not ctrls or len(set(ctrls)) != len(ctrls)
            or not all(isinstance(c, str) for c in ctrls)):
        bad(f"{where}: controllers", f"must be a list of distinct names ({', '.join(CONTROLLERS)})")
    for c in ctrls:
        if c not in CONTROLLERS:
            bad(f"{where}: controllers", f"unknown controller {c!r} (allowed: {', '.join(CONTROLLERS)})")
    top["controllers"] = ctrls
    return top


def _scenarios(data: dict, where: str) -> dict[str, Scenario]:
    """The campaign's scenarios by name, in its order, as flown (``[duration_s]`` applied)."""
    names = data["scenarios"]
    if (not isinstance(names, list) or not names or len(set(names)) != len(names)
            or not all(isinstance(n, str) for n in names)):
        bad(f"{where}: scenarios", "must be a non-empty list of distinct scenario names or .toml paths")
    scenarios = []
    for n in names:
        try:
            sc = load_scenario(n)
        except ModelError as exc:
            raise ModelError(f"{where}: scenarios: {exc}") from None
        if sc.sweep_values:
            bad(f"{where}: scenarios", f"'{n}' is a sweep; a campaign flies single-flight scenarios")
        scenarios.append(sc)
    by_name = {sc.name: sc for sc in scenarios}
    if len(by_name) != len(scenarios):
        bad(f"{where}: scenarios", "two scenarios have the same name")
    durs = data.get("duration_s", {})       # shortened flights
    if not isinstance(durs, dict):
        bad(f"{where}: duration_s", "must be a table scenario = seconds")
    for n, v in durs.items():
        if n not in by_name:
            bad(f"{where}: duration_s.{n}", f"not a scenario of this campaign ({', '.join(by_name)})")
        if not is_num(v) or not 0.02 <= v <= 3600:
            bad(f"{where}: duration_s.{n}", f"= {v!r}; allowed: a number in 0.02 .. 3600")
        by_name[n] = _shortened(by_name[n], float(v), f"{where}: duration_s.{n}")
    return by_name


def _values(data: dict, where: str, ctrls, variant: str) -> dict[str, dict[str, float]]:
    """Each controller's values: files, variant, then ``[set]`` (the campaign's --set)."""
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        bad(f"{where}: set", "must be a table of qualified keys (fpid_tde.m_bar = 0.5, \"nominal.m\" = 0.8)")
    text = {}
    for k, v in flatten(fixed).items():
        if not (is_num(v) or isinstance(v, str)):
            bad(f"{where}: set.{k}", f"= {v!r}; must be a number or a switch name")
        text[k] = repr(float(v)) if is_num(v) else v
    return controller_values(ctrls, variant, overrides=text, where=f"{where}: set")


def _vary(data: dict, where: str, ctrls, by_name: dict) -> tuple[dict[str, Dist], dict[str, tuple[str, ...]], Any]:
    """The distributions (vary key -> Dist), the scenarios of each group, the motors of a drawn shutdown."""
    vary = data.get("vary", {})
    if not isinstance(vary, dict):
        bad(f"{where}: vary", "must be a table")
    dists: dict[str, Dist] = {}
    targets: dict[str, tuple[str, ...]] = {}
    motors = None
    table = space(ctrls[0]).table
    for group, body in vary.items():
        if group in (TRUTH, NOMINAL):
            if not isinstance(body, dict):
                bad(f"{where}: vary.{group}", "must be a table of parameters")
            for key, spec in _per_rotor(where, group, body, table):
                if table[key].kind == "switch":
                    bad(f"{where}: vary.{key}", "is a switch; a campaign draws numbers")
                dists[key] = parse_dist(where, key, spec, allow_relative=True)
        elif group in GROUPS:
            targets[group], m = _group(where, group, body, by_name, dists)
            motors = m if m is not None else motors
        else:
            bad(f"{where}: vary.{group}", f"unknown key (allowed: {', '.join([TRUTH, NOMINAL, *GROUPS])})")
    return dists, targets, motors


def _per_rotor(where: str, group: str, body: dict, table) -> list[tuple[str, Any]]:
    """The (key, spec) of a truth / nominal table, a key with ``*`` for the rotor number (``"rotor_*_tau_scale"``,
    ``"thrust_scale_*"``) once per rotor of the airframe: each drawn on its own, or, with ``same_as`` naming a
    key with ``*``, each tied to that key of its own rotor. A key given by its number wins over its ``*`` form."""
    out: dict[str, Any] = {}
    for name, spec in sorted(body.items(), key=lambda kv: "*" not in kv[0]):     # the * forms first
        if "*" in name:
            if name.count("*") != 1:
                bad(f"{where}: vary.{group}.{name}", "one * stands for the rotor number (e.g. rotor_*_tau_scale)")
            keys = [f"{group}.{name.replace('*', str(i))}" for i in range(1, n_motors() + 1)]
            if not all(k in table for k in keys):
                raise unknown_key(f"{where}: vary", f"{group}.{name}",
                                  {k for k in table if k.startswith(group + ".") and "_1" in k})
            for i, k in enumerate(keys, 1):
                tie = spec.get("same_as") if isinstance(spec, dict) else None
                own = {**spec, "same_as": tie.replace("*", str(i))} if isinstance(tie, str) and "*" in tie else spec
                if not (isinstance(own, dict) and own.get("same_as") == k):     # a rotor is not tied to itself
                    out[k] = own
            continue
        key = f"{group}.{name}"
        if key not in table:
            raise unknown_key(f"{where}: vary", key, {k for k in table if k.startswith(group + ".")})
        out[key] = spec
    return list(out.items())


def _group(where: str, group: str, body, by_name: dict, dists: dict) -> tuple[tuple[str, ...], Any]:
    """One scenario group (gust, sensors, payload, motor_fault): its scenarios, its motors; its
    quantities into ``dists``."""
    if not isinstance(body, dict):
        bad(f"{where}: vary.{group}", f"must be a table (keys: {', '.join(sorted(GROUPS[group]))})")
    scen = body.get("scenarios", list(by_name))
    if (not isinstance(scen, list) or not scen
            or not all(isinstance(s, str) and s in by_name for s in scen)):
        bad(f"{where}: vary.{group}.scenarios",
            f"must be a non-empty list of this campaign's scenarios ({', '.join(by_name)})")
    motors = None
    for q, spec in body.items():
        if q == "scenarios":
            continue
        if q == "motors" and group == "motor_fault":
            if (not isinstance(spec, list) or not spec or len(set(spec)) != len(spec)
                    or not all(isinstance(m, int) and not isinstance(m, bool) and 1 <= m <= n_motors() for m in spec)):
                bad(f"{where}: vary.motor_fault.motors", f"must be distinct motor numbers 1..{n_motors()} (the "
                                                         f"airframe's), got {spec!r}")
            motors = tuple(spec)
            continue
        if q not in GROUPS[group]:
            allowed = sorted(GROUPS[group]) + ["scenarios"] + (["motors"] if group == "motor_fault" else [])
            bad(f"{where}: vary.{group}.{q}", f"unknown key (allowed: {', '.join(allowed)})")
        dists[f"{group}.{q}"] = parse_dist(where, f"{group}.{q}", spec, allow_relative=False,
                                           strings=PRESETS if (group, q) == ("sensors", "preset") else ())
    return tuple(s for s in by_name if s in scen), motors


def _check_vary(where: str, dists: dict, targets: dict, by_name: dict) -> None:
    """What ties the drawn quantities together: same_as of a drawn key, a whole payload step, a shutdown."""
    for k, d in dists.items():
        if d.kind == "same_as":
            src = dists.get(d.same_as)
            if src is None or not src.sampled:
                bad(f"{where}: vary.{k}.same_as", f"'{d.same_as}' is not a drawn quantity of this campaign "
                    f"(drawn: {', '.join(sorted(x for x, y in dists.items() if y.sampled)) or 'none'})")
            if k.split(".")[0] not in (TRUTH, NOMINAL) or d.same_as.split(".")[0] not in (TRUTH, NOMINAL):
                bad(f"{where}: vary.{k}.same_as", "same_as ties truth.* and nominal.* parameters only")
    if "payload" in targets:
        got = {k.split(".")[1] for k in dists if k.startswith("payload.")}
        if "time_s" not in got or not got & {"mass_kg", "mass_share"} or {"mass_kg", "mass_share"} <= got:
            bad(f"{where}: vary.payload", "needs time_s and one of mass_kg, mass_share")
    if "motor_fault" in targets:
        got = {k.split(".")[1] for k in dists if k.startswith("motor_fault.")}
        for s in targets["motor_fault"]:
            if not by_name[s].faults and got != {"start_s", "duration_s"}:
                bad(f"{where}: vary.motor_fault", f"scenario '{s}' has no [[motor_fault]]: give start_s and duration_s")


def _shortened(sc: Scenario, dur: float, where: str) -> Scenario:
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in sc.data.items()}
    data["duration_s"] = dur
    win = data.get("metrics", {}).get("window_s")
    if win is not None:
        if win[0] >= dur:
            bad(where, f"= {dur:g} s ends before the metrics window starts ({win[0]:g} s)")
        data["metrics"]["window_s"] = [win[0], min(win[1], dur)]
    for f in sc.faults:
        if f["start_s"] >= dur:
            bad(where, f"= {dur:g} s ends before the motor shutdown at {f['start_s']:g} s")
    for ev in data.get("payload", []):
        if ev["time_s"] >= dur:
            bad(where, f"= {dur:g} s ends before the payload step at {ev['time_s']:g} s")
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
                bad(w, "must take numbers")
            p = space(c.controllers[0]).table[key]
            for sc in c.scenarios:
                base = flight_values(c.values[c.controllers[0]], sc)[key]
                lo, hi = (b[0] * base, b[1] * base) if src.relative else b
                if lo < p.lo or hi > p.hi:
                    what = (f"x {b[0]:g} .. {b[1]:g} of {base:g} {p.unit} gives {lo:g} .. {hi:g}" if src.relative
                            else f"{lo:g} .. {hi:g}")
                    bad(w, f"{what} is outside the allowed range {p.allowed}")
            continue
        lo_a, hi_a, unit, _ = GROUPS[group][q]
        if (group, q) == ("sensors", "preset"):
            continue
        if b is None:
            bad(w, "must take numbers")
        if hi_a is None:
            hi_a = min(sc.duration_s for sc in c.scenarios if sc.name in c.targets[group])
            if b[1] >= hi_a:
                bad(w, f"{b[0]:g} .. {b[1]:g} {unit} is outside the allowed range {lo_a:g} .. < {hi_a:g} {unit} "
                     f"(the flight's duration)")
        if b[0] < lo_a or b[1] > hi_a:
            bad(w, f"{b[0]:g} .. {b[1]:g} {unit} is outside the allowed range {lo_a:g} .. {hi_a:g} {unit}")


def _source(c: Campaign, key: str) -> Dist | None:
    d = c.dists.get(key)
    return c.dists[d.same_as] if d is not None and d.kind == "same_as" else d


def _mass_totals(m_range, events, step, per_kg: bool):
    """(total, with the step) for every instant a total mass can reach: the vehicle's mass at either bound,
    the scenario's payload changes up to each instant, the drawn step (either bound, at any time of its
    range) before or after each of them."""
    out = []
    for m in m_range:
        steps = [None] if step is None else [s if per_kg else s * m for s in step[0]]
        times = [0.0] + [t for t, _ in events] + ([step[1][0]] if step else [])
        for ds in steps:
            for tau in times:
                total = m + sum(dm for t, dm in events if t <= tau)
                out.append((total, False))
                if ds is not None and tau >= step[1][0]:
                    out.append((total + ds, True))
    return out


def _check_total_mass(c: Campaign) -> None:
    """Every vehicle the bounds allow can be flown: its mass (drawn or not) plus every payload change (the
    scenario's own, the drawn step) stays within the plant's mass range at every instant, for every
    scenario. Refused with the bound that allows an impossible vehicle (a draw would otherwise be one
    the simulator refuses)."""
    prm = vehicle_table()["m"]
    md = _source(c, "truth.m")
    for sc in c.scenarios:
        base = flight_values(c.values[c.controllers[0]], sc)[f"{TRUTH}.m"]
        b = md.numeric_bounds() if md is not None else None
        m_range = (base, base) if md is None else (b[0] * base, b[1] * base) if md.relative else b
        events = sorted((float(e["time_s"]), float(e["mass_kg"])) for e in sc.data.get("payload", []))
        step, key = None, "truth.m"
        if c.applies("payload", sc.name):
            key = "payload.mass_kg" if "payload.mass_kg" in c.dists else "payload.mass_share"
            step = (_source(c, key).numeric_bounds(), _source(c, "payload.time_s").numeric_bounds())
        for total, with_step in _mass_totals(sorted(set(m_range)), events, step, key == "payload.mass_kg"):
            if prm.lo <= total <= prm.hi:
                continue
            where = f"vary.{key}" if with_step else "vary.truth.m" if md is not None else f"scenario '{sc.name}'"
            vehicle = (f"truth.m {m_range[0]:g} .. {m_range[1]:g} kg" if m_range[0] != m_range[1]
                       else f"truth.m {m_range[0]:g} kg")
            unit = "kg" if key == "payload.mass_kg" else "x truth.m"
            drawn_step = f", a payload step of {step[0][0]:g} .. {step[0][1]:g} {unit}" if with_step else ""
            own = f", the scenario's payload changes {[dm for _, dm in events]} kg" if events else ""
            bad(f"{c.where}: {where}", f"{vehicle}{drawn_step}{own} allow a total mass of {total:g} kg in "
                f"'{sc.name}' (allowed: a total of {prm.lo:g} .. {prm.hi:g} kg at every instant; narrow the bounds)")


def _report_metrics(c: Campaign, rep) -> dict[str, list[str]]:
    if not isinstance(rep, dict) or set(rep) - {"metrics"}:
        bad(f"{c.where}: report", "allowed: a table with metrics.<scenario> = [metric names]")
    m = rep.get("metrics", {})
    if not isinstance(m, dict):
        bad(f"{c.where}: report.metrics", "must be a table scenario = [metric names]")
    out = {}
    for s, lst in m.items():
        if s not in c.scenario_names:
            bad(f"{c.where}: report.metrics.{s}", f"not a scenario of this campaign ({', '.join(c.scenario_names)})")
        if not isinstance(lst, list) or not lst or not all(isinstance(x, str) for x in lst):
            bad(f"{c.where}: report.metrics.{s}", "must be a non-empty list of metric names")
        out[s] = list(lst)
    return out        # names are checked against the probe flights' metrics (mbd.app.campaign)
