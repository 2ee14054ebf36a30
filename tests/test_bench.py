"""What `mbd bench` and `mbd campaign --bench` report: the schema of their figures and how the figures
relate (medians of the runs, ratios of the medians), on short flights and one repeat. No wall time is
asserted: only that each is a measured positive number and that the derived figures follow from them."""
from __future__ import annotations

import json
import math
import re
import statistics
import subprocess
import sys

import pytest
from helpers import mbd, missing_tool

from mbd.app.bench import cosim_speed, hil_speed, run_bench, step_costs
from mbd.models.controllers import CONTROLLERS

SHORT = """
name = "bench_short"
duration_s = 1.0
start = { position_m = [0.0, 0.0, 1.0] }
reference = { kind = "hold", position_m = [0.0, 0.0, 1.0] }
gust = { enabled = true }
sensors = { preset = "gps" }
"""

CAMPAIGN = """
name = "benchsmall"
scenarios = ["hover_gusts"]
controllers = ["pid", "tde"]
draws = 4
seed = 3
batch = 2
[duration_s]
hover_gusts = 1.0
[vary.truth.m]
dist = "uniform"
low = 0.9
high = 1.1
relative = true
"""


def _positive(x) -> bool:
    return isinstance(x, float) and math.isfinite(x) and x > 0


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    path = tmp_path_factory.mktemp("bench") / "bench_short.toml"
    path.write_text(SHORT)
    return path


def test_run_bench_reports_medians_and_real_time_factors_of_every_experiment(short):
    doc = run_bench((str(short),), repeats=3, echo=lambda *a: None, extras=False)
    assert doc["repeats"] == 3 and set(doc["compile"]) == set(CONTROLLERS)
    for c in doc["compile"].values():
        assert _positive(c["emit_s"]) and _positive(c["compile_s"])
    row_keys = {"sim_s", "wall_median_s", "rtf", "walls_s", "rtf_spread"}
    assert set(doc["experiments"]) == {"bench_short"}
    for ctrl, row in doc["experiments"]["bench_short"].items():
        assert ctrl in CONTROLLERS and set(row) == row_keys
        assert row["sim_s"] == 1.0 and len(row["walls_s"]) == 3 and all(_positive(w) for w in row["walls_s"])
        assert row["wall_median_s"] == statistics.median(row["walls_s"])
        assert row["rtf"] == row["sim_s"] / row["wall_median_s"]
        assert row["rtf_spread"] == [min(row["sim_s"] / w for w in row["walls_s"]),
                                     max(row["sim_s"] / w for w in row["walls_s"])]


def test_mbd_bench_prints_one_line_per_experiment_and_controller(short, tmp_path):
    """One line per experiment and law, and the same figures as JSON with the run's date, machine and commit
    (what the docs' speed page is rendered from)."""
    res = mbd("bench", "--repeats", "1", "--scenario", str(short), "--sil-only", "--json", str(tmp_path / "b.json"))
    assert res.returncode == 0, res.stderr
    doc = json.loads((tmp_path / "b.json").read_text())
    assert set(doc["experiments"]["bench_short"]) == set(CONTROLLERS) and doc["repeats"] == 1
    assert {"date", "machine", "commit"} <= set(doc["run_info"]) and doc["run_info"]["date"].startswith("20")
    lines = res.stdout.splitlines()
    assert lines[0].startswith("benchmark: truth plant, 2 kHz RK4, medians over 1 runs")
    for ctrl in CONTROLLERS:
        assert any(re.fullmatch(rf"  compile {ctrl}: CasADi emit [0-9.]+ s \+ C compiler [0-9.]+ s \(once; cached "
                                r"afterwards\)", ln) for ln in lines), ctrl
        assert any(re.fullmatch(rf"  bench_short +{ctrl} +1\.0s +[0-9.]+ms +[0-9]+x \( *[0-9]+-[0-9]+\)", ln)
                   for ln in lines), (ctrl, res.stdout)


def test_the_co_simulation_and_per_step_figures(short):
    co = cosim_speed(str(short), repeats=1, echo=lambda *a: None)
    assert set(co) == set(CONTROLLERS)
    for row in co.values():
        assert set(row) == {"casadi", "fmi2", "fmi3"}
        for b in row.values():
            assert set(b) == {"wall_median_s", "rtf"} and _positive(b["wall_median_s"])
            assert b["rtf"] == 1.0 / b["wall_median_s"]
    steps = step_costs(repeats=1, n_steps=2000, echo=lambda *a: None)
    assert set(steps) == set(CONTROLLERS)
    for loops in steps.values():
        assert len(loops) == 2
        for v in loops.values():
            assert set(v) == {"c_double_ns", "c_float_ns", "casadi_python_ns"} and all(map(_positive, v.values()))


def test_the_hil_line_of_make_bench(short):
    from mbd.codegen.firmware import toolchain as tools
    miss = tools.missing_packages()
    if miss or tools.newlib_tarball() is None:
        missing_tool(f"the HIL bench needs {', '.join(miss) or tools.NEWLIB_SOURCE_PACKAGE}")
    hil = hil_speed(str(short), seconds=0.1, repeats=1, echo=lambda *a: None)
    assert set(hil) == set(CONTROLLERS)
    for row in hil.values():
        assert set(row) == {"rtf_median", "rtf_min", "rtf_max", "ms_per_step_median", "steps", "bytes_per_step"}
        assert row["rtf_min"] <= row["rtf_median"] <= row["rtf_max"] and _positive(row["rtf_median"])
        assert row["steps"] == 60 and _positive(row["bytes_per_step"])     # 0.1 s: 12 due ticks per 20 ms frame


def test_mbd_campaign_bench_writes_its_figures(tmp_path):
    """`mbd campaign FILE --bench`: 1 and 2 workers, one repeat each, the JSON it writes."""
    (tmp_path / "benchsmall.toml").write_text(CAMPAIGN)
    res = subprocess.run([sys.executable, "-m", "mbd", "campaign", "benchsmall.toml", "--bench", "--repeats", "1",
                          "--out", str(tmp_path / "bench")],
                         cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    doc = json.loads((tmp_path / "bench" / "bench_benchsmall.json").read_text())
    assert {"campaign", "draws", "flights", "cores", "repeats", "flights_per_s", "median_flights_per_s",
            "worker_cpu_share", "load_average_before", "flights_per_worker_cpu_s", "date", "speedup_2_vs_1",
            "speedup_best_2_vs_1", "single_flight", "median_flights_per_worker_cpu_s", "per_core_share_of_rollout",
            "per_core_share_of_end_to_end", "run_info"} == set(doc)
    assert {"date", "machine", "commit"} <= set(doc["run_info"])
    assert doc["campaign"] == "benchsmall" and doc["draws"] == 4 and doc["flights"] == 4 * 1 * 2 and doc["repeats"] == 1
    for key in ("flights_per_s", "worker_cpu_share", "flights_per_worker_cpu_s"):
        assert set(doc[key]) == {"1", "2"} and all(len(v) == 1 and _positive(v[0]) for v in doc[key].values()), key
    assert doc["median_flights_per_s"] == {n: statistics.median(v) for n, v in doc["flights_per_s"].items()}
    assert doc["speedup_2_vs_1"] == doc["median_flights_per_s"]["2"] / doc["median_flights_per_s"]["1"]
    assert len(doc["load_average_before"]) == 2
    assert "2 workers / 1:" in res.stdout
    # the same flights alone in the client, beside the campaign: the per-core share follows from the medians
    single = doc["single_flight"]
    assert set(single) == {"rollout_flights_per_cpu_s", "rollout_flights_per_s", "end_to_end_flights_per_cpu_s",
                           "end_to_end_flights_per_s", "inputs_share_of_end_to_end", "rollout_share_of_end_to_end"}
    assert all(len(v) == 1 and _positive(v[0]) for v in single.values())
    assert single["rollout_flights_per_cpu_s"][0] > single["end_to_end_flights_per_cpu_s"][0]   # a part of it
    assert 0 < single["inputs_share_of_end_to_end"][0] + single["rollout_share_of_end_to_end"][0] < 1
    per_core = statistics.median(v for vs in doc["flights_per_worker_cpu_s"].values() for v in vs)
    assert doc["median_flights_per_worker_cpu_s"] == per_core
    assert doc["per_core_share_of_rollout"] == per_core / single["rollout_flights_per_cpu_s"][0]
    assert doc["per_core_share_of_end_to_end"] == per_core / single["end_to_end_flights_per_cpu_s"][0]
    assert "per core the campaign keeps" in res.stdout
