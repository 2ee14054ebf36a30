"""Issue 21, item 3: HIL link faults over their whole documented range [0, 1], and the `--faults` grammar.

Every rate of every fault kind flies to the end (exit 0): no reshape error when no tick is answered
(drop=1, all=1), no hang when a damaged last frame would swallow the end of the flight (truncate=0.5 ..
1, corrupt=1); the failsafe flies and the firmware's link counts equal those of the host's copy.
Bad `--faults` values and an empty `--scenario` are one line, exit 2, before anything is built.
The flights need what the PIL needs (skipped without it, except in CI).
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from helpers import mbd, missing_tool, one_line_exit_2
from hypothesis import given, settings
from hypothesis import strategies as st

from mbd.app import cli
from mbd.app.hil import run as hil
from mbd.app.hil.faults import KINDS, LinkFaults
from mbd.codegen.firmware import toolchain as tools
from mbd.codegen.firmware.hil.build import FAILSAFE_AFTER_S, FAILSAFE_THRUST_N
from mbd.core.errors import ModelError, shown

LOSSY = ("drop", "corrupt", "truncate", "all")    # kinds that take frames away at rate 1


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    miss = tools.missing_packages()
    if miss or tools.newlib_tarball() is None:
        missing_tool(f"HIL tests need {', '.join(miss) or tools.NEWLIB_SOURCE_PACKAGE}")
    return tmp_path_factory.getbasetemp() / "hil-build"    # shared with test_hil.py: one firmware build


# --- the command of the issue, as written (exit 0, not a reshape ValueError) -----------------------------
@pytest.mark.parametrize("faults", ["drop=1", "all=1"])
def test_hil_cli_with_every_frame_lost_finishes(build_dir, tmp_path, monkeypatch, capsys, faults):
    """`mbd hil --seconds 0.05 --faults drop=1` (both scenarios, both controllers): exit 0, no tick answered,
    the motors at the failsafe thrust throughout, the counts equal to the host copy's."""
    monkeypatch.setattr(hil, "run_hil", functools.partial(hil.run_hil, build_dir=build_dir))
    out = tmp_path / "hil"
    rc = cli.main(["hil", "--seconds", "0.05", "--faults", faults, "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    assert "no tick answered" in capsys.readouterr().out
    doc = __import__("json").loads((out / "summary.json").read_text())
    assert doc["meta"]["complete"], doc["meta"]["failures"]
    for sc, flights in doc["flights"].items():
        for ctrl, d in flights.items():
            assert d["firmware"]["exit"] == 0 and d["link_counts_agree"]
            assert d["firmware"]["counts"]["ticks"] == 0 and d["instructions"]["worst_tick"] is None
            with np.load(out / f"{sc}_{ctrl}.npz") as z:
                names, log = list(z["names"]), z["log"]
            cmd = log[:, [i for i, n in enumerate(names) if n.startswith("cmd_F_")]]
            assert cmd.size and np.all(cmd == FAILSAFE_THRUST_N)


# --- every kind over [0, 1] ---------------------------------------------------------------------------
@pytest.mark.parametrize("rate", [0.5, 0.9, 1.0])
@pytest.mark.parametrize("kind", list(KINDS) + ["all"])
def test_every_fault_rate_finishes_failsafe_flies_counts_agree(build_dir, tmp_path, kind, rate):
    """0.2 s of hover in gusts with one kind at one rate. Before the fix truncate=0.5 and above (and
    corrupt=1) hung until the 60 s answer timeout: the end-of-flight frame was swallowed."""
    out = tmp_path / "hil"
    doc = hil.run_hil(("hover_gusts",), ("tde",), out=out, faults=LinkFaults.parse(f"{kind}={rate}", 1),
                      seconds=0.2, make_plots=False, build_dir=build_dir, echo=lambda *a: None)
    assert doc["meta"]["complete"], doc["meta"]["failures"]
    d = doc["flights"]["hover_gusts"]["tde"]
    fw = d["firmware"]["counts"]
    assert d["firmware"]["exit"] == 0
    assert all(d["host_copy_of_link"][k] == fw[k] for k in d["host_copy_of_link"])
    assert d["inputs"]["intact"] and d["vs_replay"]["commands_identical"] and d["vs_replay"]["status_identical"]
    assert d["safety"]["commands_finite"] and d["safety"]["commands_in_range"] and d["safety"]["log_finite"]
    with np.load(out / "hover_gusts_tde.npz") as z:
        t, names, log = z["t"], list(z["names"]), z["log"]
    cmd = log[:, [i for i, n in enumerate(names) if n.startswith("cmd_F_")]]
    if kind in LOSSY and rate >= 0.9:
        # (almost) nothing gets through: past the failsafe timeout the motors get the failsafe thrust,
        # from the firmware (it declared failsafe on the ticks it ran) or, with no answer at all, held
        assert fw["failsafe_ticks"] > 0 or fw["ticks"] == 0
        assert np.all(cmd[t >= FAILSAFE_AFTER_S + 0.01] == FAILSAFE_THRUST_N)
    if rate == 1.0 and kind in LOSSY:
        assert fw["ticks"] == 0 and np.all(cmd == FAILSAFE_THRUST_N)
    if kind in ("duplicate", "garbage"):        # nothing lost but what the garbage breaks: the law flies
        assert fw["ticks"] > 0.9 * d["ticks"] and np.all(cmd[t > 0.01] > FAILSAFE_THRUST_N)


# --- bad input: one line, exit 2, nothing built or written ----------------------------------------------
@pytest.mark.parametrize("faults", ["delay_max=nan", "delay_max=inf", "delay_max=1e400", "delay_max=-inf"])
def test_non_finite_delay_max_is_one_line(tmp_path, faults):
    out = tmp_path / "hil"
    one_line_exit_2(mbd("hil", "--faults", faults, "--out", str(out)), "delay_max", "1 .. 100")
    assert not out.exists()


def test_empty_scenario_list_refused_before_the_build(tmp_path, monkeypatch):
    out = tmp_path / "hil"
    one_line_exit_2(mbd("hil", "--scenario", ",,,", "--out", str(out)), "--scenario", "hover_gusts")
    assert not out.exists()
    built = []      # in-process: refused before the firmware is built
    monkeypatch.setattr(hil, "build", lambda *a, **k: built.append(a))
    with pytest.raises(ModelError, match="--scenario"):
        hil.run_hil((), ("tde",), out=out, build_dir=tmp_path / "b")
    assert not built and not out.exists() and not (tmp_path / "b").exists()


# --- the --faults grammar, as properties ------------------------------------------------------------------
KEYS = list(KINDS) + ["all", "delay_max", "outage"]
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-10**6, 10**6).map(str),
                    st.sampled_from(["nan", "inf", "-inf", "1e400", "", " ", "0x1", "1_0", "½", "1:2", "0:inf",
                                     "nan:1", "2:1", "0.1:0.2", "1:2:3"]))
parts = st.one_of(st.tuples(st.sampled_from(KEYS), numbers).map(lambda kv: f"{kv[0]}={kv[1]}"),
                  st.text(max_size=12))
texts = st.lists(parts, max_size=6).map(",".join)


@settings(max_examples=400, deadline=None)
@given(texts)
def test_faults_grammar_valid_config_or_one_line_model_error(text):
    """Any text: a valid configuration, or ModelError with one line naming --faults (never another error)."""
    try:
        f = LinkFaults.parse(text, 0)
    except ModelError as e:
        msg = shown(str(e))
        assert "--faults" in msg and "\n" not in msg
        return
    for k in KINDS:
        assert 0.0 <= getattr(f, k) <= 1.0
    assert isinstance(f.delay_max, int) and 1 <= f.delay_max <= 100
    assert f.outage is None or (0.0 <= f.outage[0] < f.outage[1] and math.isfinite(f.outage[1]))


rate = st.floats(0.0, 1.0)


@settings(max_examples=200, deadline=None)
@given(st.fixed_dictionaries({k: rate for k in KINDS}), st.integers(1, 100),
       st.one_of(st.none(), st.tuples(st.floats(0, 1e6), st.floats(1e-3, 1e6)).map(lambda a: (a[0], a[0] + a[1]))),
       st.integers(0, 2**32 - 1))
def test_faults_grammar_round_trips(rates, delay_max, outage, seed):
    """A configuration written as `kind=rate,...` reads back as itself (repr keeps every float's bits)."""
    text = ",".join([f"{k}={v!r}" for k, v in rates.items()] + [f"delay_max={delay_max}"]
                    + ([f"outage={outage[0]!r}:{outage[1]!r}"] if outage and outage[0] < outage[1] else []))
    f = LinkFaults.parse(text, seed)
    assert f == LinkFaults(**rates, delay_max=delay_max, seed=seed,
                           outage=outage if outage and outage[0] < outage[1] else None)
    assert f.any == any(v > 0 for v in rates.values())


@settings(max_examples=100, deadline=None)
@given(rate)
def test_all_sets_every_kind(r):
    f = LinkFaults.parse(f"all={r!r}")
    assert all(getattr(f, k) == r for k in KINDS)


@pytest.mark.parametrize("text", ["drop=1.5", "drop=-0.1", "drop=nan", "outage=0:inf", "outage=nan:1",
                                  "delay_max=0", "delay_max=2.5", "bogus=1", "drop"])
def test_faults_grammar_refusals(text):
    with pytest.raises(ModelError, match="--faults"):
        LinkFaults.parse(text)
