"""Hypothesis strategies of valid documents (scenarios, parameter files, `--set`, campaigns, `--faults`), most
of them valid and every section in range and of the right length, plus a few spoiled ones, and the tally
that proves which sections the valid examples reached.

Each strategy returns ``(document, sections)``: what it built and the names of the sections it filled, so
that a test can count, among the examples its parser accepted, how often each section occurred
(``Coverage``; reported with ``hypothesis.event`` and checked against a floor).
"""
from __future__ import annotations

import math
from collections import Counter

from hypothesis import event
from hypothesis import strategies as st

from mbd.app.hil.faults import KINDS
from mbd.sim.scenario import NOISE_MAX, POS_XY_M
from mbd.sim.scenario import load_scenario as _load_scenario

MIN_VALID = 0.5        # a strategy of valid documents: at least half its examples are accepted
MIN_SECTION = 0.2      # ... and each section occurs in at least 20 % of the accepted ones
REPORT: list[str] = []  # one line per checked tally, printed at the end of the run (tests/conftest.py)


class Coverage:
    """How many examples were accepted, and how often each section occurred among them."""

    def __init__(self, name: str):
        self.name, self.total, self.valid, self.seen = name, 0, 0, Counter()

    def example(self, valid: bool, sections) -> None:
        self.total += 1
        event("accepted" if valid else "refused")
        if valid:
            self.valid += 1
            for s in sorted(set(sections)):
                self.seen[s] += 1
                event(f"accepted, with {s}")

    def check(self, sections, min_valid: float = MIN_VALID, min_share: float = MIN_SECTION) -> str:
        line = (f"{self.name}: {self.valid} of {self.total} examples accepted; "
                + ", ".join(f"{s} {self.seen[s]}" for s in sections))
        REPORT.append(line)
        assert self.total and self.valid >= min_valid * self.total, line
        low = [s for s in sections if self.seen[s] < min_share * self.valid]
        assert not low, f"sections seen in less than {min_share:.0%} of the accepted examples: {low}; {line}"
        return line


def floats(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vec3(lo: float, hi: float):
    return st.lists(floats(lo, hi), min_size=3, max_size=3)


BAD_NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 1e9, "1", True, None, [], 10**400])


# --- scenarios -------------------------------------------------------------------------------------------
LOG_SIGNALS = ("p_x", "p_y", "p_z", "cmd_F_1", "mix_sat")
PLANT_KEYS = ("m", "Jxx", "Jzz", "tau_motor", "F_max", "rotor_2_km", "thrust_scale_1", "c1", "ground_effect")


@st.composite
def scenarios(draw, vehicle: dict, params: dict):
    """A scenario document and the sections it has (``vehicle``: the vehicle file's values, ``params``: the
    truth-plant parameter table); now and then (about one in eight) one value spoiled."""
    T = draw(floats(0.5, 20.0))
    z0 = draw(floats(0.2, 30.0))
    doc: dict = {"name": draw(st.from_regex(r"[A-Za-z0-9_][A-Za-z0-9_@.-]{0,12}", fullmatch=True)),
                 "duration_s": T, "start": {"position_m": [draw(floats(-50, 50)), draw(floats(-50, 50)), z0]}}
    secs = []

    def when(p):                      # a section with probability p
        return draw(st.integers(0, 99)) < 100 * p

    def t_in():                       # an instant inside the flight
        return draw(floats(0.0, T * 0.999))

    if when(0.5):
        doc["start"]["yaw_rad"] = draw(floats(-math.pi, math.pi))
    if when(0.3):
        doc["seed"] = draw(st.integers(0, 2**32 - 1))
    if when(0.7):
        kind = draw(st.sampled_from(["hold", "steps", "spiral", "circle"]))
        ref: dict = {"kind": kind}
        if when(0.7):
            ref["position_m"] = [draw(floats(-50, 50)), draw(floats(-50, 50)), draw(floats(0, 30))]
        if when(0.5):
            ref["yaw_rad"] = draw(floats(-math.pi, math.pi))
        if kind == "steps":
            ref["steps"] = [{"time_s": t_in(), **({"position_m": [draw(floats(-50, 50)), draw(floats(-50, 50)),
                                                                   draw(floats(0, 30))]} if when(0.7) else {}),
                             **({"yaw_rad": draw(floats(-math.pi, math.pi))} if when(0.5) else {})}
                            for _ in range(draw(st.integers(1, 3)))]
        elif kind == "spiral":
            ref.update(amplitude_m_per_s=draw(floats(0, 0.5)), omega_rad_s=draw(floats(0, 3)))
            if when(0.5):
                ref["start_s"] = t_in()
            if when(0.5):
                ref["height_m"] = draw(floats(0, 30))
        elif kind == "circle":
            ref.update(radius_m=draw(floats(0, 10)), omega_rad_s=draw(floats(0, 3)))
            if when(0.5):
                ref["ramp_s"] = draw(floats(0.5, 5))
            if when(0.5):
                ref["start_s"] = t_in()
        doc["reference"] = ref
        secs += ["reference", f"reference:{kind}"]
    if when(0.6):
        doc["gust"] = {"enabled": draw(st.booleans()) or draw(st.booleans()), "mean_N": draw(vec3(-5, 5)),
                       "amplitude_N": draw(vec3(-1, 1)), "omega_rad_s": draw(floats(0, 10)),
                       "random_N": draw(floats(0, 3)), "hold_s": draw(floats(0.0005, 2))}
        secs.append("gust")
    if when(0.6):
        doc["motor_fault"] = [{"start_s": t_in(), "duration_s": draw(floats(0, T)),
                               "motors": draw(st.lists(st.integers(1, 4), min_size=1, max_size=4, unique=True))}
                              for _ in range(draw(st.integers(1, 2)))]
        secs.append("motor_fault")
        if when(0.5):
            doc["sweep"] = {"motor_off_s": draw(st.lists(floats(0, T), min_size=1, max_size=3))}
            secs.append("sweep")
    m_truth = vehicle["m"]
    if when(0.4):
        keys = draw(st.lists(st.sampled_from(PLANT_KEYS), min_size=1, max_size=3, unique=True))
        over = {}
        for k in keys:
            p = params[k]
            over[k] = draw(floats(0.5, 2.0)) if k == "m" else draw(floats(p.lo, min(p.hi, p.lo + 1e3)))
        doc["plant_overrides"] = over
        m_truth = over.get("m", m_truth)
        secs.append("plant_overrides")
    if when(0.5):              # payload changes keep the total mass inside the plant's range
        doc["payload"] = [{"time_s": t_in(), "mass_kg": draw(floats(-0.2 * m_truth, 1.0))}
                          for _ in range(draw(st.integers(1, 2)))]
        secs.append("payload")
    if when(0.7):
        sensors: dict = {}
        if when(0.7):
            sensors["preset"] = draw(st.sampled_from(["none", "gps"]))
        for g in draw(st.lists(st.sampled_from(sorted(NOISE_MAX)), max_size=3, unique=True)):
            top = NOISE_MAX[g] / 10
            spec = {"std": draw(vec3(0, top)), "offset": draw(vec3(-top, top)), "hold_s": draw(floats(0.0005, 1)),
                    "tau_s": draw(floats(0, 5))}
            sensors[g] = {k: v for k, v in spec.items() if when(0.75)}
        doc["sensors"] = sensors
        secs.append("sensors")
    if when(0.4):
        lo = draw(floats(0, T - 0.011))
        doc["metrics"] = {"window_s": [lo, draw(floats(lo + 0.0105, T))], "fault_metrics": draw(st.booleans()),
                          "track_loss_m": draw(floats(0.01, 100))}
        secs.append("metrics")
    if when(0.3):
        doc["log"] = {"rate_hz": 400.0 / draw(st.sampled_from([1, 2, 4, 5, 8, 10])),
                      "signals": draw(st.lists(st.sampled_from(LOG_SIGNALS), min_size=1, max_size=3, unique=True))}
        secs.append("log")
    if draw(st.integers(0, 99)) >= 88:       # hypothesis draws small integers more often than large ones
        _spoil(draw, doc)
        secs.append("spoiled")
    return doc, secs


def _spoil(draw, doc: dict) -> None:
    """One value made bad: a number out of range, a list of the wrong length, an event after the end, junk."""
    choice = draw(st.integers(0, 5))
    if choice == 0:
        doc["duration_s"] = draw(BAD_NUMBERS)
    elif choice == 1:
        doc["start"]["position_m"] = draw(st.sampled_from([[0, 0], [0, 0, -1], [0, 0, math.nan],
                                                            [2 * POS_XY_M, 0, 1]]))
    elif choice == 2:
        doc["motor_fault"] = [{"start_s": doc["duration_s"] + 1, "duration_s": 0.1, "motors": [1]}]
    elif choice == 3:
        doc["gust"] = {"enabled": True, "mean_N": draw(st.lists(BAD_NUMBERS, min_size=2, max_size=4))}
    elif choice == 4:
        doc["sensors"] = {"gyro": {"std": [-1.0, 0, 0]}}
    else:
        doc[draw(st.sampled_from(["bogus", "payload", "sweep"]))] = draw(BAD_NUMBERS)


# --- parameter files -------------------------------------------------------------------------------------
def number_text(p):
    """A valid value of ``p`` as TOML text (a float's repr round-trips exactly; an integer when one fits)."""
    return st.one_of(floats(p.lo, p.hi).map(repr),
                     st.integers(math.ceil(max(p.lo, -1e9)), math.floor(min(p.hi, 1e9))).map(str)
                     if math.ceil(p.lo) <= math.floor(p.hi) else floats(p.lo, p.hi).map(repr))


@st.composite
def param_files(draw, tables):
    """(text, table name, require_all, expected values, sections) of a parameter file."""
    name = draw(st.sampled_from(sorted(tables)))
    table = tables[name]
    require_all = draw(st.booleans())
    keys = sorted(table) if require_all else draw(st.lists(st.sampled_from(sorted(table)), max_size=8, unique=True))
    lines, expected = [], {}
    for k in keys:
        p = table[k]
        text = draw(number_text(p))
        expected[k] = float(text)
        lines += [f"[{k}]", f"value = {text}", f'unit = "{p.unit}"', f'source = "{draw(st.sampled_from(["x", "a b"]))}"',
                  ""]
    secs = [name] + (["require_all"] if require_all else []) + (["values"] if keys else [])
    if keys and draw(st.integers(0, 99)) >= 88:
        k = draw(st.sampled_from(keys))
        i = lines.index(f"[{k}]")
        bad = draw(st.sampled_from(["value = nan", f"value = {table[k].hi * 2 + 1}", f"value = {table[k].lo - 1}",
                                    'unit = "furlong"', 'source = ""', "value = [1]", "extra = 1"]))
        lines[i + (2 if bad.startswith("unit") else 3 if bad.startswith("source") else 1)] = bad
        secs.append("spoiled")
    return "\n".join(lines), name, require_all, expected, secs


# --- --set assignments -------------------------------------------------------------------------------------
@st.composite
def assignments(draw, spaces):
    """(items, expected value by key, sections): `--set` items of known keys with valid values."""
    table = {k: p for sp in spaces.values() for k, p in sp.table.items()}
    by_kind = {}
    for k, p in table.items():
        kind = "truth" if k.startswith("truth.") else "nominal" if k.startswith("nominal.") else p.kind
        by_kind.setdefault(kind, []).append(k)
    items, expected, secs = [], {}, []
    kinds = sorted(by_kind)                 # each kind in about half the examples (sampled_from favours the first)
    chosen = [k for k in kinds if draw(st.integers(0, 99)) < 50] or [draw(st.sampled_from(kinds))]
    for kind in draw(st.permutations(chosen)):
        key = draw(st.sampled_from(sorted(by_kind[kind])))
        p = table[key]
        if p.kind == "switch":
            i = draw(st.integers(0, len(p.choices) - 1))
            text = draw(st.sampled_from([p.choices[i], str(i), f" {p.choices[i]} "]))
            expected[key] = float(i)
        else:
            text = draw(number_text(p))
            expected[key] = float(text)
        items.append(f"{key}={text}")
        secs.append(kind)
    if draw(st.integers(0, 99)) >= 88:
        items.append(draw(st.sampled_from(["m_bar=0.5", "fpid_tde.F_max=6", "truth.m=-1", "truth.m=nan", "=1",
                                           "fntsm_tde.att_form=1.5", "nominal.m"])))
        secs.append("spoiled")
    return items, expected, secs


# --- HIL --faults --------------------------------------------------------------------------------------
def _rate_text():
    return st.one_of(floats(0, 1).map(repr), floats(0, 1).map(lambda x: f"{x:g}"), st.sampled_from(["0", "1", "0.5"]))


@st.composite
def fault_specs(draw):
    """(text, expected fields, sections) of a --faults value; parts in any order, later ones winning."""
    chosen = [k for k in ("rate", "all", "delay_max", "outage") for _ in range(draw(st.integers(0, 2)))] or ["rate"]
    parts, expected, secs = [], {}, []
    for key in draw(st.permutations(chosen)):
        if key == "delay_max":
            n = draw(st.integers(1, 100))
            parts.append(f"delay_max={draw(st.sampled_from([str(n), f'{n}.0']))}")
            expected["delay_max"] = n
        elif key == "outage":
            t0 = draw(floats(0, 100))
            t1 = draw(floats(t0, 200).filter(lambda t: t > t0))
            parts.append(f"outage={t0!r}:{t1!r}")
            expected["outage"] = (t0, t1)
        else:
            kind = "all" if key == "all" else draw(st.sampled_from(KINDS))
            text = draw(_rate_text())
            parts.append(f"{kind}={text}")
            for k in (KINDS if kind == "all" else (kind,)):
                expected[k] = float(text)
        secs.append(key)
    if draw(st.integers(0, 99)) >= 88:
        parts.insert(draw(st.integers(0, len(parts))), draw(st.sampled_from(
            ["drop=1.5", "delay=-0.1", "corrupt=nan", "garbage=inf", "bogus=0.1", "delay_max=0", "delay_max=101",
             "delay_max=2.5", "delay_max=inf", "delay_max=nan", "delay_max=1e400", "outage=3:1", "outage=a:b",
             "outage=1", "outage=nan:1", "truncate=x", "drop"])))
        secs.append("spoiled")
    sep = draw(st.sampled_from([",", ", ", ",,"]))
    return sep.join(parts), expected, secs


# --- campaigns -----------------------------------------------------------------------------------------------
CAMPAIGN_SCENARIOS = ("hover_gusts", "crash_recovery")
TRUTH_KEYS = ("m", "Jxx", "Jyy", "Jzz", "tau_motor", "F_max", "thrust_scale_1", "c1", "rotor_2_km")
NOMINAL_KEYS = ("m", "Jxx", "Jzz", "F_max", "tau_motor")


def _dist(draw, relative_ok: bool, lo: float, hi: float):
    """A distribution over [lo, hi] (relative ones: a factor around 1) and its kind."""
    kind = draw(st.sampled_from(["uniform", "loguniform", "normal", "choice", "fixed"]))
    relative = relative_ok and draw(st.booleans())
    if relative:
        lo, hi = 0.9, 1.1
    a = draw(floats(lo, hi))
    b = draw(floats(lo, hi).filter(lambda x: x != a))
    a, b = min(a, b), max(a, b)
    if kind == "fixed" and not relative:
        return a, kind
    if kind == "fixed":
        kind = "uniform"
    if kind == "loguniform" and a <= 0:
        kind = "uniform"
    spec: dict = {"dist": kind}
    if kind in ("uniform", "loguniform"):
        spec.update(low=a, high=b)
    elif kind == "normal":
        spec.update(mean=(a + b) / 2, std=(b - a) / 4, low=a, high=b)
    else:
        spec["values"] = sorted({a, b, (a + b) / 2})
        if draw(st.booleans()):
            spec["weights"] = [draw(floats(0.1, 3)) for _ in spec["values"]]
    if relative:
        spec["relative"] = True
    return spec, kind


@st.composite
def campaigns(draw, space):
    """(campaign document, sections) over the two single-flight experiments."""
    scen = draw(st.lists(st.sampled_from(CAMPAIGN_SCENARIOS), min_size=1, max_size=2, unique=True))
    shortest = {}
    doc: dict = {"name": draw(st.from_regex(r"[A-Za-z0-9_-]{1,12}", fullmatch=True)), "scenarios": scen,
                 "draws": draw(st.integers(1, 6)), "seed": draw(st.integers(0, 2**32 - 1)),
                 "sampling": draw(st.sampled_from(["random", "lhs", "sobol"])), "batch": draw(st.integers(1, 8))}
    secs = [f"sampling:{doc['sampling']}"]
    if draw(st.booleans()):
        doc["controllers"] = draw(st.lists(st.sampled_from(["pid", "tde"]), min_size=1, max_size=2, unique=True))
    full = {s: _load_scenario(s).duration_s for s in scen}
    if draw(st.booleans()):
        doc["duration_s"] = {}
        for s in scen:
            if draw(st.booleans()):      # the crash recovery's shutdown is at 5 s: keep it inside the flight
                doc["duration_s"][s] = draw(floats(6.0 if s == "crash_recovery" else 1.0, full[s]))
        secs.append("duration_s")
    for s in scen:
        shortest[s] = doc.get("duration_s", {}).get(s, full[s])
    vary: dict = {}
    kinds = []
    if draw(st.integers(0, 99)) < 60:
        body = {}
        for k in draw(st.lists(st.sampled_from(TRUTH_KEYS), min_size=1, max_size=3, unique=True)):
            p = space.table[f"truth.{k}"]
            body[k], kind = _dist(draw, True, max(p.lo, 0.8 * space_default(space, f"truth.{k}")),
                                  min(p.hi, 1.2 * space_default(space, f"truth.{k}")))
            kinds.append(kind)
        drawn_keys = [k for k, v in body.items() if isinstance(v, dict) and v.get("relative")]
        others = [k for k in TRUTH_KEYS if k not in body]
        if drawn_keys and others and draw(st.integers(0, 99)) < 70:
            body[draw(st.sampled_from(others))] = {"same_as": f"truth.{draw(st.sampled_from(drawn_keys))}"}
            kinds.append("same_as")
        vary["truth"] = body
        secs.append("truth")
    if draw(st.integers(0, 99)) < 40:
        body = {}
        for k in draw(st.lists(st.sampled_from(NOMINAL_KEYS), min_size=1, max_size=2, unique=True)):
            base = space_default(space, f"nominal.{k}")
            body[k], kind = _dist(draw, True, 0.9 * base, 1.1 * base)
            kinds.append(kind)
        vary["nominal"] = body
        secs.append("nominal")

    def group(name, quantities):
        body = {}
        if draw(st.booleans()):
            body["scenarios"] = draw(st.lists(st.sampled_from(scen), min_size=1, max_size=len(scen), unique=True))
        targets = body.get("scenarios", scen)
        for q, (lo, hi) in quantities(targets).items():
            body[q], kind = _dist(draw, False, lo, hi)
            kinds.append(kind)
        vary[name] = body
        secs.append(name)

    if draw(st.integers(0, 99)) < 50:
        group("gust", lambda t: {q: r for q, r in (("magnitude_N", (0, 5)), ("direction_deg", (-180, 180)),
                                                    ("random_N", (0, 2))) if draw(st.booleans())})
    if draw(st.integers(0, 99)) < 50:
        group("sensors", lambda t: {"scale": (0.5, 2.0)})
        if draw(st.booleans()):
            vary["sensors"]["preset"] = draw(st.sampled_from(["none", "gps", {"dist": "choice", "values": ["none", "gps"]}]))
    if draw(st.integers(0, 99)) < 50:
        # a quarter of them release most of the vehicle's mass: in kg often more than it weighs (refused up
        # front, naming the bound), as a share never
        wide = draw(st.integers(0, 99)) < 25
        group("payload", lambda t: {"time_s": (0.0, 0.99 * min(shortest[s] for s in t)),
                                    draw(st.sampled_from(["mass_kg", "mass_share"])): (-0.9, -0.4) if wide
                                    else (-0.2, 0.3)})
        if wide:
            secs.append("payload_wide")
    if draw(st.integers(0, 99)) < 50:
        group("motor_fault", lambda t: {"start_s": (0.0, 0.99 * min(shortest[s] for s in t)),
                                        "duration_s": (0.0, 1.0)})
        if draw(st.booleans()):
            vary["motor_fault"]["motors"] = draw(st.lists(st.integers(1, 4), min_size=1, max_size=4, unique=True))
    doc["vary"] = vary
    secs += [f"dist:{k}" for k in kinds]
    if draw(st.integers(0, 99)) >= 88:
        spoil = draw(st.integers(0, 4))
        if spoil == 0:
            doc["draws"] = draw(st.sampled_from([0, -1, 2.5, "3", 10**7]))
        elif spoil == 1:
            doc["vary"]["truth"] = {"m": {"dist": "uniform", "low": 10.0, "high": 1e6}}
        elif spoil == 2:
            doc["vary"]["bogus"] = {}
        elif spoil == 3:
            doc["vary"]["gust"] = {"magnitude_N": {"dist": "normal", "mean": 1.0, "std": -1.0}}
        else:
            doc["sampling"] = "grid"
        secs.append("spoiled")
    return doc, secs


_DEFAULTS: dict = {}


def space_default(space, key: str) -> float:
    """The value a flight has for ``key`` before a campaign changes it (vehicle file, nominal model)."""
    if not _DEFAULTS:
        from mbd.models.parameters import default_values
        _DEFAULTS.update(default_values("tde"))
    return _DEFAULTS[key]


def total_mass_range(doc: dict, space) -> tuple[float, float]:
    """The lightest and heaviest vehicle a campaign document allows at any instant (truth.m at either bound
    with the payload step at either bound, or without it), worked out from the document alone."""
    base = space_default(space, "truth.m")
    truth = doc.get("vary", {}).get("truth", {})

    def bounds(spec):
        if not isinstance(spec, dict):
            return (float(spec), float(spec))
        if "same_as" in spec:
            return bounds(truth[spec["same_as"].split(".", 1)[1]])
        if spec["dist"] == "choice":
            return (min(spec["values"]), max(spec["values"]))
        return (spec["low"], spec["high"])

    m = (base, base)
    if "m" in truth:
        lo, hi = bounds(truth["m"])
        spec = truth["m"]
        rel = isinstance(spec, dict) and (spec.get("relative") or ("same_as" in spec and
                                                                    truth[spec["same_as"].split(".", 1)[1]].get("relative")))
        m = (lo * base, hi * base) if rel else (lo, hi)
    totals = list(m)
    pay = doc.get("vary", {}).get("payload", {})
    for key in ("mass_kg", "mass_share"):
        if key in pay:
            for mm in m:
                for x in bounds(pay[key]):
                    totals.append(mm + x if key == "mass_kg" else mm * (1 + x))
    return min(totals), max(totals)
