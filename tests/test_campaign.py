"""Robustness campaigns (`mbd campaign`): the campaign file, the design, paired draws, rows on a real
Dask LocalCluster (determinism across worker counts, resume after an interruption, a killed worker),
the report, and a re-flown draw equal to its row.

The campaigns here are small (a dozen draws of flights of a few seconds) so that the whole module stays
around a minute; every cluster is a real LocalCluster of worker processes.
"""
from __future__ import annotations

import json
import math
import os
import signal
import textwrap
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mbd.app.campaign import read_rows, run_campaign, store
from mbd.app.campaign.refly import run_refly
from mbd.app.campaign.report import sign_test, wilson
from mbd.app.cli import main
from mbd.core.errors import ModelError
from mbd.sim.campaign import design, draw_seed, drawn, fly_draw, load_campaign, parse_campaign
from mbd.models.controllers import run_order

SMALL = """
name = "small"
scenarios = ["hover_gusts", "crash_recovery"]
controllers = ["pid", "tde"]
draws = 12
seed = 7
sampling = "sobol"
batch = 3

[duration_s]
hover_gusts = 3.0
crash_recovery = 7.0

[vary.truth.m]
dist = "uniform"
low = 0.7
high = 1.3
relative = true

[vary.truth.Jxx]
dist = "uniform"
low = 0.6
high = 1.4
relative = true

[vary.truth.Jyy]
same_as = "truth.Jxx"

[vary.truth.tau_motor]
dist = "loguniform"
low = 0.02
high = 0.06

[vary.truth.rotor_1_km]
dist = "normal"
mean = -0.016
std = 0.002

[vary.gust]
scenarios = ["hover_gusts"]
direction_deg = { dist = "uniform", low = -180.0, high = 180.0 }
magnitude_N = { dist = "choice", values = [1.0, 3.0], weights = [1.0, 3.0] }

[vary.sensors]
preset = { dist = "choice", values = ["none", "gps"] }
scale = { dist = "uniform", low = 0.5, high = 2.0 }

[vary.payload]
scenarios = ["hover_gusts"]
mass_share = { dist = "uniform", low = 0.0, high = 0.5 }
time_s = 1.5

[vary.motor_fault]
scenarios = ["crash_recovery"]
duration_s = { dist = "uniform", low = 0.3, high = 0.6 }
"""


def write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.fixture(scope="module")
def small_file(tmp_path_factory) -> Path:
    return write(tmp_path_factory.mktemp("campaign"), SMALL, "small.toml")


@pytest.fixture(scope="module")
def small(small_file):
    return load_campaign(small_file)


@pytest.fixture(scope="module")
def reference(small) -> list[dict]:
    """Every row of the small campaign flown in this process, without Dask."""
    u = design(small)
    rows = [r for d in range(small.draws) for r in fly_draw(small, d, u[d])]
    return sorted(rows, key=lambda r: (r["draw"], r["scenario"], r["controller"]))


@pytest.fixture(scope="module")
def cluster2():
    from dask.distributed import LocalCluster
    cl = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=50)
    yield cl
    cl.close()


def quiet(*_a, **_k):
    pass


def same_rows(table: pa.Table, rows: list[dict]) -> None:
    got = table.to_pylist()
    assert len(got) == len(rows)
    for g, r in zip(got, rows):
        for k, v in r.items():
            w = g[k]
            if isinstance(v, float) and isinstance(w, float) and math.isnan(v) and math.isnan(w):
                continue
            assert w == v, (k, g["draw"], g["scenario"], g["controller"], w, v)


def keys_once(table: pa.Table, c) -> None:
    ids = list(zip(table["draw"].to_pylist(), table["scenario"].to_pylist(), table["controller"].to_pylist()))
    expected = {(d, s, k) for d in range(c.draws) for s in c.scenario_names for k in c.controllers}
    assert len(ids) == len(set(ids)) == len(expected)
    assert set(ids) == expected


# --- the campaign file ------------------------------------------------------------------------------------------
BAD = [
    ("colour = 1", "colour: unknown key"),
    ("draws = 0", "draws = 0; allowed: an integer in 1"),
    ("draws = -5", "draws = -5; allowed"),
    ("sampling = 'grid'", "sampling = 'grid'; allowed: random | lhs | sobol"),
    ("controllers = ['pid', 'lqr']", "unknown controller 'lqr'"),
    ("scenarios = ['hover_gust']", "scenario 'hover_gust' not found"),
    ("[vary.truth.mass]\ndist = 'uniform'\nlow = 0.5\nhigh = 1.0", "unknown key 'truth.mass' (nearest: truth.m"),
    ("[vary.truth.m]\ndist = 'uniform'\nlow = 0.01\nhigh = 1.0", "vary.truth.m: 0.01 .. 1 is outside the allowed range 0.05 .. 50 kg"),
    ("[vary.truth.m]\ndist = 'uniform'\nlow = 0.01\nhigh = 1.0\nrelative = true",
     "vary.truth.m: x 0.01 .. 1 of 0.752 kg gives 0.00752 .. 0.752 is outside the allowed range"),
    ("[vary.truth.tau_motor]\ndist = 'normal'\nmean = 0.1\nstd = 0.05", "vary.truth.tau_motor: -0.05 .. 0.25 is outside"),
    ("[vary.truth.m]\ndist = 'triangular'\nlow = 0.5\nhigh = 1.0", "vary.truth.m.dist = 'triangular'; allowed: uniform"),
    ("[vary.truth.m]\ndist = 'uniform'\nlow = 0.9\nhigh = 0.6", "low 0.9 must be below high 0.6"),
    ("[vary.truth.m]\ndist = 'uniform'\nlow = 0.6", "needs high, low"),
    ("[vary.truth.m]\ndist = 'uniform'\nlow = 0.6\nhigh = 0.9\nsigma = 1", "vary.truth.m.sigma: unknown key"),
    ("[vary.gust]\nspeed = 3", "vary.gust.speed: unknown key (allowed: direction_deg, magnitude_N, random_N"),
    ("[vary.gust]\nmagnitude_N = { dist = 'uniform', low = -1.0, high = 2.0 }", "vary.gust.magnitude_N: -1 .. 2 N is outside"),
    ("[vary.gust]\nmagnitude_N = { dist = 'uniform', low = 1.0, high = 2.0, relative = true }", "only truth.* and nominal.* take relative"),
    ("[vary.payload]\nmass_kg = 0.2\ntime_s = 40.0", "vary.payload.time_s: 40 .. 40 s is outside the allowed range 0 .. < 15 s (the flight's duration)"),
    ("[vary.payload]\nmass_kg = 0.2", "vary.payload: needs time_s and one of mass_kg, mass_share"),
    ("[vary.sensors]\npreset = 'rtk'", "vary.sensors.preset = 'rtk'; allowed: none | gps"),
    ("[vary.truth.Jyy]\nsame_as = 'truth.Jzz'", "vary.truth.Jyy.same_as: 'truth.Jzz' is not a drawn quantity"),
    ("[vary.truth.fpid_tde]\nm_bar = 0.5", "unknown key 'truth.fpid_tde'"),
    ("[vary.fpid_tde.m_bar]\ndist = 'uniform'\nlow = 0.5\nhigh = 0.8", "vary.fpid_tde: unknown key (allowed: truth, nominal, gust"),
    ("[set]\n'fpid_tde.m_barr' = 0.5", "set: unknown key 'fpid_tde.m_barr'"),
    ("[duration_s]\nspiral = 10.0", "duration_s.spiral: not a scenario of this campaign"),
    ("[duration_s]\ncrash_recovery = 4.0", "ends before the motor shutdown at 5 s"),
    ("[report.metrics]\nhover_gusts = 'rmse'", "report.metrics.hover_gusts: must be a non-empty list"),
]
BASE = """
name = "bad"
scenarios = ["hover_gusts", "crash_recovery"]
draws = 4
"""


def _with(line: str) -> str:
    """BASE with ``line`` replacing a top-level key of the same name or appended as a table."""
    key = line.split("=")[0].strip()
    base = "\n".join(ln for ln in BASE.strip().splitlines() if ln.split("=")[0].strip() != key)
    return (line + "\n" + base) if not line.startswith("[") else (base + "\n" + line)


@pytest.mark.parametrize("line,msg", BAD, ids=[b[0].split("\n")[0][:30] for b in BAD])
def test_bad_campaign_file_is_one_line_naming_file_and_key(tmp_path, line, msg):
    p = write(tmp_path, _with(line))
    with pytest.raises(ModelError) as exc:
        load_campaign(p)
    text = str(exc.value)
    assert "\n" not in text
    assert text.startswith(str(p)) or "scenario 'hover_gust' not found" in text
    assert msg in text, text


def test_cli_bad_campaign_exits_2_with_one_line_and_no_output(tmp_path, capsys):
    p = write(tmp_path, _with("draws = 0"))
    out = tmp_path / "out"
    assert main(["campaign", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: ") and "draws = 0" in err
    assert not out.exists()
    assert main(["campaign", "no_such_campaign"]) == 2
    assert "campaign 'no_such_campaign' not found (known: default" in capsys.readouterr().err
    assert main(["campaign", str(p), "--draws", "-3", "--out", str(out)]) == 2
    assert main(["campaign", str(p), "--workers", "0", "--out", str(out)]) == 2
    assert not out.exists()


def test_default_campaign_is_valid_and_large_enough():
    c = load_campaign("default")
    assert c.draws >= 500 and c.controllers == run_order()          # every registered law: the registry's list
    assert {"hover_gusts", "crash_recovery"} <= set(c.scenario_names)
    assert {"truth.m", "truth.Jxx", "truth.Jzz", "truth.tau_motor", "truth.F_max", "truth.rotor_1_km",
            "truth.thrust_scale_1", "truth.ground_effect"} <= set(c.dims)
    # the controllers keep their nominal model: nothing in the campaign draws or sets nominal.*
    assert not [k for k in c.dists if k.startswith("nominal.")]
    for ctrl in c.controllers:
        assert c.values[ctrl]["nominal.m"] == c.values[ctrl]["truth.m"] == 0.752


# --- design and paired draws ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("sampling", ["random", "lhs", "sobol"])
def test_design_is_a_function_of_the_master_seed(small_file, sampling):
    text = small_file.read_text().replace('sampling = "sobol"', f'sampling = "{sampling}"')
    data = __import__("tomllib").loads(text)
    a, b = design(parse_campaign(data, "a")), design(parse_campaign(data, "b"))
    assert a.shape == (12, len(parse_campaign(data, "a").dims))
    assert np.array_equal(a, b) and np.all((a >= 0) & (a < 1))
    other = design(parse_campaign(dict(data, seed=8), "c"))
    assert not np.array_equal(a, other)
    if sampling == "lhs":      # one point per stratum in every dimension
        assert all(sorted(np.floor(a[:, j] * 12).astype(int)) == list(range(12)) for j in range(a.shape[1]))
    if sampling == "random":   # one stream per draw: a longer campaign starts with the same draws
        longer = design(parse_campaign(dict(data, draws=20), "d"))
        assert np.array_equal(longer[:12], a)


def test_draws_stay_in_bounds_and_same_as_ties(small):
    u = design(small)
    for d in range(small.draws):
        dr = drawn(small, u[d])
        assert 0.7 <= dr["truth.m"] <= 1.3 and dr["truth.Jyy"] == dr["truth.Jxx"]
        assert 0.02 <= dr["truth.tau_motor"] <= 0.06
        assert -0.022 <= dr["truth.rotor_1_km"] <= -0.010
        assert dr["gust.magnitude_N"] in (1.0, 3.0) and dr["sensors.preset"] in ("none", "gps")
        assert dr["payload.time_s"] == 1.5
    assert draw_seed(small, 3) == draw_seed(small, 3) != draw_seed(small, 4)


def test_draws_are_paired_and_controllers_keep_their_nominal_model(reference, small):
    by = {}
    for r in reference:
        by.setdefault((r["draw"], r["scenario"]), []).append(r)
    for (d, s), rows in by.items():
        assert [r["controller"] for r in rows] == ["pid", "tde"]
        a, b = rows
        drawn_keys = [k for k in a if "." in k]
        assert drawn_keys and all(a[k] == b[k] for k in drawn_keys)      # same vehicle, same environment
        assert a["seed"] == b["seed"]                                     # same noise
        assert a["truth.m"] == pytest.approx(0.752 * a["mismatch.m"])     # nominal.m stays 0.752
        assert a["cmd_increment_N"] != b["cmd_increment_N"]             # two controllers did fly
    hover = [r for r in reference if r["scenario"] == "hover_gusts"]
    assert all("payload_drop" in r and r["payload.mass_kg"] == pytest.approx(r["payload.mass_share"] * r["truth.m"])
               for r in hover)
    crash = [r for r in reference if r["scenario"] == "crash_recovery"]
    assert all(r["fault_duration_s"] == r["motor_fault.duration_s"] for r in crash)
    assert "gust.direction_deg" not in crash[0] and "gust.direction_deg" in hover[0]


def test_a_crash_or_a_broken_flight_is_a_recorded_failure(tmp_path, monkeypatch):
    c = load_campaign(write(tmp_path, """
        name = "weak"
        scenarios = ["hover_gusts"]
        draws = 2
        [duration_s]
        hover_gusts = 3.0
        [vary.truth.thrust_scale_1]
        dist = "uniform"
        low = 0.2
        high = 0.25
        [vary.truth.thrust_scale_2]
        same_as = "truth.thrust_scale_1"
        [vary.truth.thrust_scale_3]
        same_as = "truth.thrust_scale_1"
        [vary.truth.thrust_scale_4]
        same_as = "truth.thrust_scale_1"
        [vary.payload]
        mass_kg = { dist = "choice", values = [0.0, 0.2] }
        time_s = 1.0
        """))
    u = np.array([[0.1, 0.2], [0.9, 0.2]])     # columns: payload.mass_kg, thrust scale
    assert c.dims == ("payload.mass_kg", "truth.thrust_scale_1")
    rows = fly_draw(c, 0, u[0]) + fly_draw(c, 1, u[1])
    assert len(rows) == 2 * len(run_order()) and all(r["failed"] and not r["refused"] and not r["error"] for r in rows)
    assert all(r["fail_ground"] and r["min_z"] <= 0 for r in rows)      # too weak to hover: it falls
    # a flight that raises (here the rollout of one controller) is a row with its error, not a crash; the
    # other controllers, flying the same inputs beside it, fly on
    from mbd.sim.flights import FlightRun
    advance = FlightRun.advance
    victim = run_order()[-1]

    def broken(self, k0, exo):
        if self.controller == victim:
            raise RuntimeError("rollout failed")
        return advance(self, k0, exo)
    monkeypatch.setattr(FlightRun, "advance", broken)
    rows = {r["controller"]: r for r in fly_draw(c, 0, u[0])}
    bad = rows.pop(victim)
    assert bad["failed"] and bad["error"] == "RuntimeError: rollout failed" and not bad["refused"]
    assert rows and "rmse_x" not in bad
    for r in rows.values():
        assert r["truth.thrust_scale_1"] == bad["truth.thrust_scale_1"]
        assert r["error"] == "" and r["fail_ground"] and r["rmse_x"] > 0


# --- statistics --------------------------------------------------------------------------------------------------
def test_wilson_interval_and_sign_test():
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    lo, hi = wilson(2, 40)
    assert lo < 0.05 < hi and hi == pytest.approx(0.1650, abs=1e-3)
    assert sign_test(0, 0) == 1.0
    assert sign_test(37, 3) < 1e-6 < sign_test(25, 15) < 0.2
    assert sign_test(10, 10) == pytest.approx(1.0)


# --- on a real LocalCluster ----------------------------------------------------------------------------------------
def test_rows_are_identical_whatever_the_number_of_workers(small, reference, cluster2, tmp_path):
    info2 = run_campaign(campaign=small, out=tmp_path / "w2", scheduler=cluster2.scheduler_address,
                         echo=quiet, make_plots=False)
    info1 = run_campaign(campaign=small, out=tmp_path / "w1", workers=1, echo=quiet, make_report=False)
    assert info2["key"] == info1["key"] and info2["flown"] == info1["flown"] == 48
    t2, t1 = read_rows(tmp_path / "w2"), read_rows(tmp_path / "w1")
    keys_once(t2, small)
    assert t2.equals(t1)
    same_rows(t2, reference)
    # the rows are an ordinary Parquet dataset, one file per batch
    raw = pq.read_table(tmp_path / "w2" / "rows")
    assert raw.num_rows == 48 and len(list((tmp_path / "w2" / "rows").glob("batch-*.parquet"))) == 4


def test_interrupted_run_resumes_without_duplicates_and_other_content_never_mixes(small, reference, cluster2,
                                                                                     tmp_path):
    out = tmp_path / "out"
    seen = []

    def stop_after_two(res):
        seen.append((res["d0"], res["d1"]))
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(campaign=small, out=out, scheduler=cluster2.scheduler_address, echo=quiet,
                     on_batch=stop_after_two)
    files = sorted(p.name for p in (out / "rows").glob("batch-*.parquet"))
    assert files == sorted(store.batch_name(*b) for b in seen)
    assert not (out / "summary.json").exists()
    assert not list((out / "rows").glob(".*"))          # no partial file left behind
    again = []
    info = run_campaign(campaign=small, out=out, scheduler=cluster2.scheduler_address, echo=quiet,
                        on_batch=lambda r: again.append((r["d0"], r["d1"])), make_plots=False)
    assert info["resumed_batches"] == 2 and len(again) == 2 and not set(again) & set(seen)
    table = read_rows(out)
    keys_once(table, small)
    same_rows(table, reference)
    assert (out / "summary.json").exists() and (out / "report.md").exists()
    # a third run has nothing left to fly
    info = run_campaign(campaign=small, out=out, echo=quiet, make_report=False)
    assert info["flown"] == 0 and info["resumed_batches"] == 4
    # another seed is another content: the old rows move aside, the new ones are alone
    other = parse_campaign(dict(small.raw, seed=8, draws=3), small.where)
    info = run_campaign(campaign=other, out=out, scheduler=cluster2.scheduler_address, echo=quiet,
                        make_report=False)
    assert info["flown"] == 12
    t = read_rows(out)
    assert t.num_rows == 12 and set(t["draw"].to_pylist()) == {0, 1, 2}
    assert (out / "stale").is_dir()
    # and the first content comes back whole when it is run again
    info = run_campaign(campaign=small, out=out, echo=quiet, make_report=False)
    assert info["flown"] == 0
    same_rows(read_rows(out), reference)


def test_a_killed_worker_loses_no_row_and_duplicates_none(small_file, tmp_path):
    from dask.distributed import Client, LocalCluster
    c = load_campaign(small_file, draws=24)
    u = design(c)
    expected = sorted((r for d in range(c.draws) for r in fly_draw(c, d, u[d])),
                      key=lambda r: (r["draw"], r["scenario"], r["controller"]))
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=50)
    try:
        with Client(cluster) as client:
            pids = client.run(os.getpid)
            assert len(pids) == 2
            killed = []

            lost: list[str] = []

            def kill_one(res):
                """Kill, once, a worker process in the middle of a batch (the first one seen busy)."""
                if killed:
                    return
                import time
                t_end = time.monotonic() + 10.0
                busy: dict = {}
                while not busy and time.monotonic() < t_end:
                    busy = {a: list(k) for a, k in client.processing().items() if k and a in pids}
                    if not busy:
                        time.sleep(0.01)
                assert busy, "no worker was flying a batch"
                addr, keys = next(iter(busy.items()))
                os.kill(pids[addr], signal.SIGKILL)
                killed.append(pids[addr])
                lost.extend(keys)

            written = []
            info = run_campaign(campaign=c, out=tmp_path / "out", scheduler=cluster.scheduler_address, echo=quiet,
                                make_plots=False, on_batch=lambda r: (kill_one(r), written.append(r["d0"])))
            assert killed and lost and info["flown"] == 96
            ranges = {f"{d0:07d}-{d1:07d}" for d0, d1 in c.batches()}
            assert all(any(r in k for r in ranges) for k in lost)         # the batch it was flying was flown again
            assert sorted(written) == [b[0] for b in c.batches()]          # each batch written once
            new_pids = client.run(os.getpid)
            assert killed[0] not in new_pids.values()
    finally:
        cluster.close()
    table = read_rows(tmp_path / "out")
    keys_once(table, c)
    same_rows(table, expected)


def test_report_and_plots_are_written(small, cluster2, tmp_path):
    out = tmp_path / "rep"
    run_campaign(campaign=small, out=out, scheduler=cluster2.scheduler_address, echo=quiet)
    doc = json.loads((out / "summary.json").read_text())
    s = doc["scenarios"]["crash_recovery"]
    assert s["headline"][0] == "recovery_s"
    for ctrl in ("pid", "tde"):
        f = s["controllers"][ctrl]["failures"]
        assert f["ci95"][0] <= f["rate"] <= f["ci95"][1] and s["controllers"][ctrl]["n"] == 12
        q = s["controllers"][ctrl]["metrics"]["descent"]
        assert q["median"] <= q["p90"] <= q["worst"]
    p = s["paired"]["tde_vs_pid"]["metrics"]["recovery_s"]
    assert p["better"] + p["worse"] + p["ties"] == 12 and 0 <= p["p_sign"] <= 1
    h = doc["scenarios"]["hover_gusts"]
    assert "payload_drop" in h["headline"] and len(h["influential"]) == 2
    assert set(h["parameters"]) >= {"truth.m", "gust.direction_deg", "payload.mass_share"}
    assert "truth.Jyy" not in h["parameters"]          # tied to truth.Jxx: not a parameter of its own
    md = (out / "report.md").read_text()
    assert "Wilson" in md and "sign-test p" in md and "| pid |" in md and "| tde |" in md
    for s in ("hover_gusts", "crash_recovery"):
        for kind in ("cdf", "sensitivity", "failures"):
            assert (out / "plots" / f"{kind}_{s}.png").stat().st_size > 10_000


def test_a_reflown_draw_equals_its_row(small, cluster2, tmp_path, capsys):
    out = tmp_path / "rf"
    run_campaign(campaign=small, out=out, scheduler=cluster2.scheduler_address, echo=quiet, make_report=False)
    assert main(["sil", "--campaign", str(out), "--draw", "4", "--scenario", "crash_recovery", "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert text.count("identical to the campaign's row") == 2
    got = out / "refly" / "draw4_crash_recovery"
    with np.load(got / "crash_recovery_tde.npz") as z:
        meta = json.loads(str(z["meta"]))
        assert meta["draw"] == 4 and z["log"].shape[0] == 7 * 400
    assert run_refly(out, 7, "hover_gusts", ["tde"], tmp_path / "one", make_plots=True, echo=quiet) == 0
    assert (tmp_path / "one" / "plots" / "hover_gusts.png").exists()
    # the comparison can fail: change one stored figure and the re-flight disagrees
    c = small
    batch = next(b for b in c.batches() if b[0] <= 7 < b[1])
    path = out / "rows" / store.batch_name(*batch)
    t = pq.read_table(path)
    key = t.schema.metadata[store.META_KEY].decode()
    rows = t.to_pylist()
    for r in rows:
        if r["draw"] == 7 and r["scenario"] == "hover_gusts" and r["controller"] == "tde":
            r["rmse_x"] += 1e-9
    store.write_batch(out / "rows", key, t.schema.remove_metadata(), *batch, rows)
    lines = []
    assert run_refly(out, 7, "hover_gusts", ["tde"], tmp_path / "two", make_plots=False, echo=lines.append) == 1
    assert any("rmse_x" in ln and "differ" in ln for ln in lines)
    # bad requests are one line, exit 2
    assert main(["sil", "--campaign", str(out), "--draw", "12", "--scenario", "crash_recovery"]) == 2
    assert main(["sil", "--campaign", str(out), "--draw", "1", "--scenario", "spiral"]) == 2
    assert main(["sil", "--campaign", str(tmp_path), "--draw", "1", "--scenario", "spiral"]) == 2
    assert "not a campaign result folder" in capsys.readouterr().err
