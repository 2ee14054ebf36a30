"""Property tests of the parsers (issue 9): random scenario documents, random parameter-file text and
random `--set` assignments give either a valid run set-up or the one-line ModelError, never another
exception. Fixed seed (derandomize) and bounded examples, so `make test` stays fast and repeatable.

Not covered: campaign files (no campaign parser exists on this branch yet; campaigns are being built
on another one)."""
import copy
import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mbd.app.writers.npz import LogSpec
from mbd.core.errors import ModelError
from mbd.core.paramfile import load_params
from mbd.core.paramset import parse_assignments, vector
from mbd.models.common import REFERENCE
from mbd.models.parameters import gain_table, space
from mbd.models.vehicle import DISTURBANCE_INPUTS, NOISE_INPUTS, VEHICLE
from mbd.sim.flights import check_setups
from mbd.sim.scenario import (
    FAULT_KEYS,
    NAME_RE,
    PAYLOAD_KEYS,
    POSITION,
    SCHEMA,
    SIGNAL_RE,
    STEP_KEYS,
    noise_keys,
    parse_scenario,
    truth_values,
)
from mbd.sim.signals import signals
from mbd.sim.values import apply_overrides, controller_values

SETTINGS = dict(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                       HealthCheck.data_too_large])
EXO = tuple(s.name for s in REFERENCE + DISTURBANCE_INPUTS + NOISE_INPUTS)


def one_line(exc: ModelError, where: str) -> None:
    msg = str(exc)
    assert msg and "\n" not in msg and msg.startswith(where), msg


# --- scenario documents ----------------------------------------------------------------------------
JUNK = st.recursive(
    st.one_of(st.booleans(), st.integers(-10**30, 10**30), st.integers(), st.floats(), st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6)


LOG_NAMES = ("p_x", "p_y", "p_z", "cmd_F_1", "mix_sat")


def numbers(lo=-1e4, hi=1e4):
    inside = st.floats(lo, hi)
    return st.one_of(inside, inside, inside, inside, inside, st.integers(int(max(lo, -1e6)), int(min(hi, 1e6))),
                     st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**400, 10**400))


def from_spec(spec, junk=True):
    """Values shaped like the schema's (often valid, often just outside), or (``junk``) anything."""
    if spec is str:
        s = st.text(max_size=10)
    elif spec == "name":
        s = st.one_of(st.from_regex(NAME_RE, fullmatch=True), st.text(max_size=10))
    elif spec is bool:
        s = st.booleans()
    elif spec is dict:
        s = st.dictionaries(st.sampled_from(sorted(VEHICLE) + ["mass", "truth.m"]), numbers(-10, 100), max_size=3)
    elif isinstance(spec, dict):
        s = st.fixed_dictionaries({}, optional={k: from_spec(v, junk) for k, v in spec.items()})
    elif spec in ("faults", "payloads", "steps"):
        keys = {"faults": FAULT_KEYS, "payloads": PAYLOAD_KEYS, "steps": STEP_KEYS}[spec]
        s = st.lists(st.fixed_dictionaries({}, optional={k: from_spec(v, junk) for k, v in keys.items()}), max_size=3)
    elif isinstance(spec, tuple) and spec[0] == "noise":
        s = from_spec(noise_keys(spec[1]), junk)
    elif spec == "motors":
        s = st.lists(st.one_of(st.integers(0, 5), st.booleans()), max_size=5)
    elif spec == "numlist":
        s = st.lists(numbers(-1, 120), max_size=4)
    elif spec == "names":
        s = st.lists(st.one_of(st.sampled_from(LOG_NAMES), st.from_regex(SIGNAL_RE, fullmatch=True),
                               st.text(max_size=6)), max_size=4)
    elif spec == POSITION:
        s = st.lists(numbers(-20, 50), min_size=2, max_size=4)
    elif isinstance(spec, tuple) and spec[0] == "list":
        s = st.lists(numbers(spec[2] if math.isfinite(spec[2]) else -1e3, spec[3] if math.isfinite(spec[3]) else 1e3),
                     min_size=spec[1] - 1, max_size=spec[1] + 1)
    elif isinstance(spec, tuple) and spec[0] in ("num", "int"):
        lo, hi = spec[1], spec[2]
        s = numbers(lo - 1, min(hi + 1, 200.0)) if spec[0] == "num" else st.integers(lo - 2, hi + 2)
    elif isinstance(spec, tuple) and spec[0] == "enum":
        s = st.one_of(st.sampled_from(spec[1]), st.text(max_size=6))
    else:  # pragma: no cover
        raise AssertionError(spec)
    return st.one_of(*[s] * 9, JUNK) if junk else s        # mostly shaped values, some junk


_DOCS = st.fixed_dictionaries(
    {"name": st.one_of(st.just("r"), from_spec("name")),
     "duration_s": st.one_of(*[st.floats(0.02, 20.0)] * 4, from_spec(SCHEMA["duration_s"]))},
    optional={k: from_spec(v) for k, v in SCHEMA.items() if k not in ("name", "duration_s")})
# shaped values only: more documents get past the schema to the checks of the set-up and to the signals
SHAPED_DOCS = st.fixed_dictionaries(
    {"name": st.just("r"), "duration_s": st.floats(0.02, 20.0)},
    optional={k: from_spec(v, junk=False) for k, v in SCHEMA.items() if k not in ("name", "duration_s", "seed")})
# now and then a required key dropped or an unknown key added
SCENARIO_DOCS = st.tuples(_DOCS, st.integers(0, 15), JUNK).map(
    lambda d: ({k: v for k, v in d[0].items() if not (d[1] == 7 and k == "name")}
               | ({"bogus": d[2]} if d[1] == 9 else {})))


@settings(max_examples=300, **SETTINGS)
@given(doc=SCENARIO_DOCS)
def test_random_scenarios_give_a_valid_setup_or_one_line(doc):
    _check_scenario(doc)


@settings(max_examples=300, **SETTINGS)
@given(doc=SHAPED_DOCS)
def test_random_shaped_scenarios_give_a_valid_setup_or_one_line(doc):
    _check_scenario(doc)


def _check_scenario(doc):
    try:
        sc = parse_scenario(doc, "random.toml")
    except ModelError as exc:
        one_line(exc, "random.toml")
        return
    # valid: physical, and its signals are finite for the whole flight (coarse steps: bounded work)
    assert 0.0 <= sc.start_position[2] and sc.duration_s > 0
    try:            # the log choices: against a loop's log they resolve or give one line too
        step, cols = LogSpec.of(sc).resolve(LOG_NAMES, 400.0, "random.toml: log")
        assert step >= 1 and len(cols) >= 1
    except ModelError as exc:
        one_line(exc, "random.toml: log")
    flights = [sc.with_fault_duration(v) for v in sc.sweep_values] if sc.sweep_values else [sc]
    for f in flights:
        dt = max(0.01, f.duration_s / 500)
        exo = signals(f, EXO, dt)
        assert exo.shape[0] >= 1 and np.all(np.isfinite(exo))
        dm = exo[:, EXO.index("payload_dm")]
        assert np.all(VEHICLE["m"].lo <= truth_values(f)["m"] + dm + 1e-12), "total mass below the minimum"
    check_setups(flights, _values())


_VALUES = {}


def _values():
    if not _VALUES:
        _VALUES.update(controller_values(("pid", "tde")))
    return _VALUES


# --- parameter files -----------------------------------------------------------------------------------
TABLES = {"vehicle": {p.name: p for p in VEHICLE.values()}, "gains": gain_table("tde")}
KEYS = sorted(TABLES["vehicle"]) + sorted(TABLES["gains"])[:12] + ["mass", "fpid_tde", "fpid_tde.nope", "a.b.c"]
LITERALS = ["0.752", "-1", "0", "nan", "inf", "-inf", "1e400", "99999999999999999999999", '"heavy"', "[1, 2]",
            "{a = 1}", "true", "1979-05-27", '"euler_axis"', "2", "1.5", '"1"', '"--1"', '"²"', "0x10", "1_000"]
VALUE_TEXT = st.one_of(st.sampled_from(LITERALS), st.floats(allow_nan=False).map(repr), st.integers().map(str))
LINES = st.one_of(
    st.sampled_from(KEYS).map(lambda k: f"[{k}]"),
    VALUE_TEXT.map(lambda v: f"value = {v}"),
    st.sampled_from(['unit = "kg"', 'unit = "1"', 'unit = "m"', "unit = 3", 'source = "x"', 'source = ""',
                     "source = 1", 'note = "y"', "[[m]]", "m = 1", "[m.value]", '["m\\nx"]', '"a\\nb" = 1']),
    st.text(max_size=12))
PARAM_TEXT = st.lists(LINES, max_size=14).map("\n".join)


def _check_param_file(data: bytes, table: str, require_all: bool):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "p.toml"
        path.write_bytes(data)
        try:
            out = load_params(path, TABLES[table], require_all=require_all)
        except ModelError as exc:
            one_line(exc, str(path))
            return
    for k, v in out.items():
        p = TABLES[table][k]
        assert isinstance(v, float) and math.isfinite(v) and p.lo <= v <= p.hi, (k, v)


@settings(max_examples=300, **SETTINGS)
@given(text=PARAM_TEXT, table=st.sampled_from(sorted(TABLES)), require_all=st.booleans())
def test_random_parameter_files_give_values_or_one_line(text, table, require_all):
    _check_param_file(text.encode(), table, require_all)


@settings(max_examples=100, **SETTINGS)
@given(data=st.binary(max_size=64), table=st.sampled_from(sorted(TABLES)))
def test_random_bytes_as_a_parameter_file_give_one_line(data, table):
    _check_param_file(data, table, False)


# --- the --set grammar -----------------------------------------------------------------------------------
def _all_keys():
    keys = set()
    for c in ("pid", "tde"):
        sp = space(c)
        keys |= set(sp.table) | set(sp.model_refs)
    return sorted(keys)


SWITCH_KEYS = sorted({k for c in ("pid", "tde") for k, p in space(c).table.items() if p.kind == "switch"})
SET_KEYS = st.one_of(st.sampled_from(_all_keys()), st.sampled_from(SWITCH_KEYS),
                     st.sampled_from(["m_bar", "truth", "nominal.", "=", " ", ""]), st.text(max_size=10))
SET_VALUES = st.one_of(st.sampled_from(LITERALS + ["", " ", "=", "euler_vector", "body_rates", "1.0", "-0",
                                                   "1" * 5000]),
                       st.floats().map(repr), st.integers(-3, 3).map(str), st.text(max_size=8),
                       st.from_regex(r"\A[-+ ]{0,2}[0-9\u00b2\u0663\uff11]{1,3}\Z"))   # digits of other scripts
GOOD_KEYS = st.one_of(st.sampled_from(_all_keys()), st.sampled_from(SWITCH_KEYS))
GOOD_VALUES = st.one_of(st.floats(-10, 10).map(repr), st.integers(-1, 3).map(str), st.sampled_from(
    ["euler_vector", "body_rates", "on", "off", "²", "--1", "１", " 2 ", "1" * 5000]))
ASSIGNMENTS = st.lists(st.one_of(*[st.tuples(GOOD_KEYS, GOOD_VALUES).map("=".join)] * 3,
                                 st.tuples(SET_KEYS, SET_VALUES).map("=".join), st.text(max_size=12)), max_size=3)


@settings(max_examples=300, **SETTINGS)
@given(items=ASSIGNMENTS)
def test_random_set_assignments_give_values_or_one_line(items):
    values = copy.deepcopy(_values())
    try:
        apply_overrides(values, parse_assignments(items))
    except ModelError as exc:
        one_line(exc, "--set")
        return
    for c, vals in values.items():
        sp = space(c)
        for k, v in vals.items():
            sp.table[k].check(v, k)              # every value stays a valid value of its key
        vector(vals, list(sp.table), sp)
