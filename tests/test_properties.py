"""Property tests of the parsers: documents give either a valid run set-up or the one-line ModelError, never
another exception. Three kinds of strategy:

- junk (issue 9): random scenario documents shaped like the schema, random parameter-file text and bytes,
  random `--set` text; most are refused, which is what they test;
- valid (tests/strategies.py): scenarios, parameter files, `--set` assignments, campaigns and the HIL's
  `--faults` built in range and of the right length, most of them valid, with a few spoiled. Each checks
  what the parser accepted against what the document said (values, signals, draws), and counts how often
  each section occurred among the accepted examples (``hypothesis.event``; at least 20 % each, and at
  least half the examples accepted), so that a strategy that drifts into producing nothing fails;
- damaged files: a campaign's batch file with bytes changed anywhere or cut short is found damaged, or
  reads as the very rows written.

Fixed seed (derandomize) and bounded examples, so `make test` stays fast and repeatable."""
import copy
import math
import tempfile
from pathlib import Path

import numpy as np
import strategies as valid
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mbd.app.hil.faults import KINDS, LinkFaults
from mbd.app.writers.npz import LogSpec
from mbd.core.errors import ModelError
from mbd.core.paramfile import load_params
from mbd.core.paramset import parse_assignments, vector
from mbd.models.common import REFERENCE
from mbd.models.parameters import gain_table, load_vehicle, space
from mbd.models.vehicle import NOISE_INPUTS, disturbance_inputs, vehicle_table

VEHICLE = vehicle_table()
from mbd.sim.campaign import design, drawn, parse_campaign
from mbd.sim.campaign import spec as campaign
from mbd.sim.campaign.draws import draw_scenario, draw_values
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
EXO = tuple(s.name for s in REFERENCE + disturbance_inputs() + NOISE_INPUTS)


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
    """The parsed scenario and its flights (after the checks of a valid set-up), or None when refused."""
    try:
        sc = parse_scenario(doc, "random.toml")
    except ModelError as exc:
        one_line(exc, "random.toml")
        return None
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
    return sc, flights


def _signals_say_what_the_document_says(doc, flights):
    """The inputs of each flight against the document: motors off exactly in the fault windows, the payload
    changes summed, no gust and no sensor error where none is asked for, a constant error equal to its
    offset where its std is zero."""
    for f in flights:
        dt = max(0.01, f.duration_s / 500)
        exo = signals(f, EXO, dt)
        t = np.arange(exo.shape[0]) * dt
        col = {n: exo[:, i] for i, n in enumerate(EXO)}
        off = {m: np.zeros(len(t), bool) for m in range(1, 5)}
        for fault in f.data.get("motor_fault", []):
            for m in fault["motors"]:
                off[m] |= (t >= fault["start_s"]) & (t < fault["start_s"] + fault["duration_s"])
        for m in range(1, 5):
            assert np.array_equal(col[f"motor_on_{m}"], np.where(off[m], 0.0, 1.0)), m
        dm = sum((t >= e["time_s"]) * e["mass_kg"] for e in doc.get("payload", [])) + np.zeros(len(t))
        assert np.allclose(col["payload_dm"], dm, rtol=0, atol=1e-12)
        if not doc.get("gust", {}).get("enabled", False):
            assert not any(np.any(col[f"gust_{a}"]) for a in "xyz")
        sensors = doc.get("sensors", {})
        groups = {"position": "pos", "velocity": "vel", "attitude": "att", "gyro": "gyro", "accel": "acc"}
        for g, short in groups.items():
            cols = np.column_stack([col[f"noise_{short}_{a}"] for a in "xyz"])
            if sensors.get("preset", "none") == "none" and g not in sensors:
                assert not np.any(cols), g
            elif g in sensors and sensors[g].get("std") == [0.0, 0.0, 0.0] and "offset" in sensors[g]:
                assert np.array_equal(cols, np.tile(sensors[g]["offset"], (len(t), 1))), g


SCENARIO_SECTIONS = ("reference", "gust", "motor_fault", "sweep", "payload", "sensors", "plant_overrides",
                     "metrics", "log")


def test_valid_scenarios_give_their_set_up_and_their_signals():
    cov = valid.Coverage("scenarios")
    kinds = valid.Coverage("reference kinds")

    @settings(max_examples=300, **SETTINGS)
    @given(case=valid.scenarios(load_vehicle(), {p.name: p for p in VEHICLE.values()}))
    def run(case):
        doc, secs = case
        got = _check_scenario(doc)
        assert got is not None or "spoiled" in secs, "a valid document was refused"
        assert got is None or "spoiled" not in secs, "a spoiled document was accepted"
        cov.example(got is not None, secs)
        if got is not None:
            _signals_say_what_the_document_says(doc, got[1])
            if "reference" in secs:
                kinds.example(True, [s for s in secs if s.startswith("reference:")])
    run()
    cov.check(SCENARIO_SECTIONS)
    kinds.check([f"reference:{k}" for k in ("hold", "steps", "spiral", "circle")], min_share=0.05)   # each kind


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


def _check_param_file(data: bytes, table: str, require_all: bool) -> dict | None:
    """The values a parameter file gives (each checked finite and in range), or None for the one-line error."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "p.toml"
        path.write_bytes(data)
        try:
            out = load_params(path, TABLES[table], require_all=require_all)
        except ModelError as exc:
            one_line(exc, str(path))
            return None
    for k, v in out.items():
        p = TABLES[table][k]
        assert isinstance(v, float) and math.isfinite(v) and p.lo <= v <= p.hi, (k, v)
    return out


@settings(max_examples=300, **SETTINGS)
@given(text=PARAM_TEXT, table=st.sampled_from(sorted(TABLES)), require_all=st.booleans())
def test_random_parameter_files_give_values_or_one_line(text, table, require_all):
    _check_param_file(text.encode(), table, require_all)


def test_valid_parameter_files_give_exactly_their_values():
    cov = valid.Coverage("parameter files")

    @settings(max_examples=200, **SETTINGS)
    @given(case=valid.param_files(TABLES))
    def run(case):
        text, table, require_all, expected, secs = case
        got = _check_param_file(text.encode(), table, require_all)
        assert (got is None) == ("spoiled" in secs), "a valid file refused or a bad entry accepted"
        assert got is None or got == expected                # every value, bit for bit
        cov.example(got is not None, secs)
    run()
    cov.check(["vehicle", "gains", "require_all", "values"])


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


def test_valid_set_assignments_set_exactly_their_values():
    cov = valid.Coverage("--set")
    spaces = {c: space(c) for c in ("pid", "tde")}

    @settings(max_examples=150, **SETTINGS)
    @given(case=valid.assignments(spaces))
    def run(case):
        items, expected, secs = case
        values = copy.deepcopy(_values())
        try:
            apply_overrides(values, parse_assignments(items))
        except ModelError as exc:
            one_line(exc, "--set")
            assert "spoiled" in secs, str(exc)
            cov.example(False, secs)
            return
        assert "spoiled" not in secs
        for key, v in expected.items():
            takers = [c for c in spaces if key in spaces[c].table]
            assert takers and all(values[c][key] == v for c in takers), (key, v)
        cov.example(True, secs)
    run()
    cov.check(["truth", "nominal", "gain", "limit", "switch"])


# --- the HIL's --faults grammar ----------------------------------------------------------------------------
def test_valid_fault_specs_give_their_rates_and_bad_ones_one_line():
    cov = valid.Coverage("--faults")

    @settings(max_examples=300, **SETTINGS)
    @given(case=valid.fault_specs(), seed=st.integers(0, 2**32 - 1))
    def run(case, seed):
        text, expected, secs = case
        try:
            f = LinkFaults.parse(text, seed)
        except ModelError as exc:
            one_line(exc, "--faults")
            assert "spoiled" in secs, str(exc)
            cov.example(False, secs)
            return
        for k in KINDS:
            assert getattr(f, k) == expected.get(k, 0.0) and 0.0 <= getattr(f, k) <= 1.0, k
        assert f.delay_max == expected.get("delay_max", 3) and f.outage == expected.get("outage") and f.seed == seed
        cov.example(True, secs)
    run()
    cov.check(["rate", "all", "delay_max", "outage"])


# --- campaign files ------------------------------------------------------------------------------------
def _within(v, d, where):
    b = d.numeric_bounds()
    if d.kind == "choice":
        assert v in d.values, where
    elif b is not None:
        assert b[0] <= v <= b[1], (where, v, b)


def test_valid_campaigns_give_draws_in_bounds_and_flights_that_can_be_flown(monkeypatch):
    """Every draw of an accepted campaign: each drawn value inside its distribution's bounds (same_as: the
    other key's), and for every scenario and controller values inside the parameter table and a scenario
    as drawn that passes the scenario checks (its total mass checked against the drawn truth.m). A campaign
    is refused up front for an impossible vehicle exactly when its bounds allow a total mass outside the
    plant's 0.05 .. 50 kg (worked out here from the document alone)."""
    cov = valid.Coverage("campaigns")
    sp = space("tde")
    files: dict = {}          # the controllers' values from the files, read once (a pure function of them)

    def values_of(ctrls, variant="refined", *rest, **kw):
        key = (tuple(ctrls), variant) + rest + tuple(sorted((k, repr(v)) for k, v in kw.items()))
        if key not in files:
            files[key] = controller_values(ctrls, variant, *rest, **kw)
        return copy.deepcopy(files[key])
    monkeypatch.setattr(campaign, "controller_values", values_of)
    impossible: list = []

    # one release of more than the vehicle weighs, always among the examples (the generated ones find such
    # campaigns only now and then)
    heavy_release = {"name": "release", "scenarios": ["crash_recovery"], "draws": 4, "seed": 1, "vary": {"payload": {
        "time_s": {"dist": "uniform", "low": 0.0, "high": 1.0}, "mass_kg": {"dist": "uniform", "low": -0.9, "high": -0.4}}}}

    @settings(max_examples=150, **SETTINGS)
    @given(case=valid.campaigns(sp))
    @example(case=(heavy_release, ["payload", "payload_wide"]))
    def run(case):
        doc, secs = case
        lightest, heaviest = valid.total_mass_range(doc, sp)
        try:
            c = parse_campaign(doc, "random.toml")
        except ModelError as exc:
            one_line(exc, "random.toml")
            if "allow a total mass" in str(exc):     # refused up front for an impossible vehicle: rightly
                impossible.append(doc)
                assert not (0.05 <= lightest and heaviest <= 50.0), (str(exc), lightest, heaviest)
                assert "random.toml: vary.payload.mass_" in str(exc) or "vary.truth.m" in str(exc), str(exc)
            else:
                assert "spoiled" in secs, str(exc)
            cov.example(False, secs)
            return
        assert 0.05 <= lightest and heaviest <= 50.0, (lightest, heaviest)     # every vehicle can be flown
        u = design(c)
        assert u.shape == (c.draws, len(c.dims)) and np.all((0 <= u) & (u < 1))
        for d in range(c.draws):
            dr = drawn(c, u[d])
            for k, dist in c.dists.items():
                _within(dr[k], c.dists[dist.same_as] if dist.kind == "same_as" else dist, k)
            for sc in c.scenarios:
                for ctrl in c.controllers:
                    vals = draw_values(c, sc, ctrl, dr)
                    draw_scenario(c, sc, dr, vals["truth.m"])
        cov.example(True, secs)
    run()
    cov.check(["truth", "nominal", "gust", "sensors", "payload", "motor_fault"])
    cov.check(["payload_wide"], min_share=0.05)       # releases near the vehicle's mass that can be flown ...
    valid.REPORT.append(f"campaigns: {len(impossible)} refused up front for a vehicle of impossible total mass")
    assert impossible, "no example was refused for an impossible vehicle"      # ... and ones that cannot
    cov.check([f"dist:{k}" for k in ("uniform", "loguniform", "normal", "choice", "fixed", "same_as")],
              min_share=0.1)


# --- campaign rows: a batch file damaged anywhere -----------------------------------------------------
BATCH_CAMPAIGN = {"name": "rows", "scenarios": ["hover_gusts"], "draws": 2, "batch": 2, "duration_s": {"hover_gusts": 0.3},
                  "vary": {"truth": {"m": {"dist": "uniform", "low": 0.9, "high": 1.1, "relative": True}}}}


def test_a_damaged_batch_file_is_found_or_reads_as_the_rows_written(tmp_path_factory):
    """Bytes of a batch file changed anywhere (one to four of them), or the file cut short: the check a resumed
    campaign makes (mbd.app.campaign.store.check_batch) finds it, or the file still reads as the very rows
    written (a byte of a statistic, the writer's name): it never takes other rows for the batch's."""
    from mbd.app.campaign import store
    from mbd.app.campaign.engine import central_rows
    from mbd.sim.campaign import fly_draw
    c = parse_campaign(BATCH_CAMPAIGN, "rows.toml")
    u = design(c)
    schema = store.schema_of(central_rows(c), c.dists)
    folder = tmp_path_factory.mktemp("batch")
    path = store.write_batch(folder, "k", schema, 0, 2, fly_draw(c, 0, u[0]) + fly_draw(c, 1, u[1]))
    import pyarrow.parquet as pq
    good, data = pq.read_table(path), path.read_bytes()
    seen = {"found": 0, "harmless": 0}

    @settings(max_examples=200, **SETTINGS)
    @given(changes=st.lists(st.tuples(st.integers(0, len(data) - 1), st.integers(1, 255)), max_size=4),
           cut=st.one_of(st.none(), st.integers(0, len(data) - 1)))
    def run(changes, cut):
        bad = bytearray(data)
        for i, x in changes:
            bad[i] ^= x
        bad = bad[:cut] if cut is not None else bad
        if bytes(bad) == data:
            return
        path.write_bytes(bytes(bad))
        if store.check_batch(path, "k", 0, 2, 2, schema) is None:
            assert pq.read_table(path).equals(good)
            seen["harmless"] += 1
        else:
            seen["found"] += 1
    run()
    valid.REPORT.append(f"batch files: {seen['found']} damaged ones found, {seen['harmless']} harmless changes "
                        f"(the rows read back the same)")
    assert seen["found"] > seen["harmless"]
