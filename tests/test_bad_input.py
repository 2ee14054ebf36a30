"""Bad input (issue 9, defects 1, 4, 5, 6): one line on stderr naming the file and key, exit code 2,
nothing written; physically impossible set-ups refused; output names never from a user path; a
non-finite flight flagged and the run non-zero."""
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
from helpers import mbd, one_line_exit_2

from mbd.app import cli
from mbd.app.sil import run_sil
from mbd.core.errors import ModelError
from mbd.core.npzfile import RowStream
from mbd.core.paramfile import read_toml
from mbd.models.parameters import gains_file
from mbd.sim.metrics import flight_metrics
from mbd.sim.scenario import SCENARIO_DIR, load_scenario, load_scenarios, parse_scenario

SHORT = 'name = "short"\nduration_s = 1.0\n[start]\nposition_m = [0.0, 0.0, 2.0]\n'


# --- defect 1: a scenario given as a path -------------------------------------------------------------
def test_scenario_given_as_a_path_writes_under_out_named_by_its_name(tmp_path):
    """Relative, absolute and ../ paths: outputs are <name>_<controller>.npz inside --out only."""
    (tmp_path / "sc").mkdir()
    (tmp_path / "sc" / "flight.toml").write_text(SHORT)
    work = tmp_path / "work"
    work.mkdir()
    for arg in ("../sc/flight.toml", str(tmp_path / "sc" / "flight.toml")):
        res = mbd("sil", "--scenario", arg, "--controller", "pid", "--no-plots", "--out", "o", cwd=work)
        assert res.returncode == 0, res.stderr
        assert sorted(p.name for p in (work / "o").iterdir()) == [".mbd-output", "short_pid.npz", "summary.json",
                                                                     "table.md"]
        assert sorted(p.name for p in (tmp_path / "sc").iterdir()) == ["flight.toml"]   # nothing beside it
        assert sorted(p.name for p in work.iterdir()) == ["o"]                          # no hidden folder


def test_the_packaged_scenario_by_its_path_flies_like_by_its_name(tmp_path):
    path = SCENARIO_DIR / "crash_recovery.toml"
    doc = run_sil(scenarios=(str(path),), controllers=("tde",), make_plots=False, out=tmp_path / "o",
                  echo=lambda *a: None)
    assert list(doc["experiments"]) == ["crash_recovery"]
    assert (tmp_path / "o" / "crash_recovery_tde.npz").exists()


@pytest.mark.parametrize("name", ["../x", "a/b", "/abs", ".hidden", "-rf", "", "x" * 65, "sp ace", "a\\b"])
def test_a_scenario_name_that_is_no_safe_file_name_is_refused(name):
    with pytest.raises(ModelError, match="name: .*allowed: 1-64 letters"):
        parse_scenario({"name": name, "duration_s": 1.0}, "bad.toml")


def test_sweep_names_are_safe_names():
    sc = load_scenario("motor_off_sweep")
    assert parse_scenario({**sc.data, "name": sc.with_fault_duration(0.5).name, "sweep": {"motor_off_s": [1.0]}},
                          "x").name == "motor_off_sweep@0.5s"


def test_two_scenarios_of_one_name_are_refused(tmp_path):
    (tmp_path / "copy.toml").write_text((SCENARIO_DIR / "hover_gusts.toml").read_text())
    with pytest.raises(ModelError, match="scenario name 'hover_gusts'"):
        load_scenarios(["hover_gusts", str(tmp_path / "copy.toml")])


def test_a_name_without_suffix_is_only_a_packaged_scenario():
    with pytest.raises(ModelError, match="not found"):
        load_scenario("../scenarios/hover_gusts")


# --- defect 4: invalid and physically impossible scenarios ------------------------------------------
BASE = {"name": "t", "duration_s": 2.0}
FAULT = {"start_s": 0.5, "duration_s": 0.5, "motors": [1, 2, 3, 4]}


@pytest.mark.parametrize("data, message", [
    ({**BASE, "start": {"position_m": [0, 0, -5]}}, "start.position_m: = [0, 0, -5] (below the ground"),
    ({**BASE, "reference": {"position_m": [0, 0, -1.0]}}, "reference.position_m: = [0, 0, -1.0] (below the ground"),
    ({**BASE, "start": {"position_m": [1e6, 0, 1]}}, "start.position_m: = [1000000.0, 0, 1]; allowed: |x|, |y| <= 10000"),
    ({**BASE, "payload": [{"time_s": 0.5, "mass_kg": -1.0}]}, "payload[0].mass_kg: = -1.0 makes the total mass -0.248 kg"),
    ({**BASE, "payload": [{"time_s": 0.5, "mass_kg": 0.5}, {"time_s": 1.0, "mass_kg": -1.3}]},
     "payload[1].mass_kg: = -1.3 makes the total mass -0.048"),
    ({**BASE, "metrics": {"window_s": [2.0, 0.0]}}, "metrics.window_s: = [2.0, 0.0] is not a window of the flight"),
    ({**BASE, "metrics": {"window_s": [5.0, 8.0]}}, "metrics.window_s: = [5.0, 8.0] is not a window"),
    ({**BASE, "metrics": {"window_s": [0.0, 3.0]}}, "end <= duration_s = 2 s"),
    ({**BASE, "metrics": {"window_s": [1.0, 1.0]}}, "start + 0.01 s <= end"),
    ({**BASE, "sensors": {"gyro": {"std": [-0.1, 0.0, 0.0]}}}, "sensors.gyro.std: = [-0.1, 0.0, 0.0]; allowed: each in 0 .. 10 rad/s"),
    ({**BASE, "sensors": {"position": {"std": [1e308, 0.0, 0.0]}}}, "sensors.position.std: = [1e+308, 0.0, 0.0]; allowed"),
    ({**BASE, "sensors": {"accel": {"offset": [0.0, 1e9, 0.0]}}}, "sensors.accel.offset"),
    ({**BASE, "gust": {"enabled": True, "mean_N": [1e308, 0, 0]}}, "gust.mean_N: = [1e+308, 0, 0]; allowed: each in -100 .. 100 N"),
    ({**BASE, "gust": {"amplitude_N": [0, 0, -1e5]}}, "gust.amplitude_N"),
    ({**BASE, "motor_fault": [{**FAULT, "start_s": 2.0}]}, "motor_fault[0].start_s: = 2.0 is not inside the flight"),
    ({**BASE, "payload": [{"time_s": 3.0, "mass_kg": 0.1}]}, "payload[0].time_s: = 3.0 is not inside the flight"),
    ({**BASE, "reference": {"kind": "steps", "steps": [{"time_s": 9.0, "position_m": [0, 0, 1]}]}},
     "reference.steps[0].time_s: = 9.0 is not inside the flight"),
    ({**BASE, "reference": {"kind": "circle", "start_s": 2.5}}, "reference.start_s: = 2.5 is not inside the flight"),
    ({**BASE, "reference": {"kind": "steps", "steps": [{"position_m": [0, 0, 1]}]}},
     "reference.steps[0]: missing key 'time_s'"),
    ({**BASE, "payload": [{"mass_kg": 0.1}]}, "payload[0]: missing key 'time_s' (needed: time_s, mass_kg)"),
    ({**BASE, "payload": [{"time_s": 0.1}]}, "payload[0]: missing key 'mass_kg'"),
    ({**BASE, "motor_fault": [{"start_s": 0.5, "motors": [1]}]}, "motor_fault[0]: missing key 'duration_s'"),
    ({**BASE, "motor_fault": [{**FAULT, "motors": [True]}]}, "motor_fault[0].motors: must be \"all\" or a non-empty list"),
    ({**BASE, "sweep": {"motor_off_s": [0.5]}}, "sweep: a sweep varies the first [[motor_fault]]"),
    ({**BASE, "duration_s": 100.0, "reference": {"kind": "spiral", "amplitude_m_per_s": 10.0, "omega_rad_s": 50.0}},
     "reference: the spiral reaches a speed of"),
    ({**BASE, "reference": {"kind": "circle", "radius_m": 1000.0, "omega_rad_s": 50.0}},
     "allowed: at most 150 m/s, the controllers' input range"),
    ({**BASE, "plant_overrides": {"mass": 1.0}}, "plant_overrides: unknown key 'truth.mass' (nearest: truth.m"),
    ({**BASE, "plant_overrides": {"m": 100.0}}, "plant_overrides truth.m: 'm' = 100 is outside the allowed range"),
    ({**BASE, "plant_overrides": {"m": 10**400}}, "plant_overrides.m: must be a finite number"),
    ({**BASE, "seed": 10**30}, "seed: = 1000000000000000000000000000000; allowed: an integer"),
    ({**BASE, "duration_s": 10**400}, "duration_s: = "),
])
def test_an_impossible_scenario_is_refused_naming_the_key(data, message):
    with pytest.raises(ModelError) as exc:
        parse_scenario(data, "bad.toml")
    assert str(exc.value).startswith("bad.toml: ") and message in str(exc.value), str(exc.value)


NON_FINITE_AT = {
    "duration_s": lambda v: {**BASE, "duration_s": v},
    "start.yaw_rad": lambda v: {**BASE, "start": {"yaw_rad": v}},
    "gust.random_N": lambda v: {**BASE, "gust": {"enabled": True, "random_N": v}},
    "gust.hold_s": lambda v: {**BASE, "gust": {"enabled": True, "hold_s": v}},
    "motor_fault[0].duration_s": lambda v: {**BASE, "motor_fault": [{**FAULT, "duration_s": v}]},
    "sensors.gyro.tau_s": lambda v: {**BASE, "sensors": {"gyro": {"tau_s": v}}},
    "metrics.track_loss_m": lambda v: {**BASE, "metrics": {"track_loss_m": v}},
}


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")])
@pytest.mark.parametrize("key", sorted(NON_FINITE_AT))
def test_a_nan_or_infinite_number_is_refused_naming_the_key(key, value):
    """TOML has nan and inf: every number of a scenario refuses them with its one line (a comparison that
    lets NaN through would pass it on to the signals)."""
    with pytest.raises(ModelError) as exc:
        parse_scenario(NON_FINITE_AT[key](value), "bad.toml")
    assert str(exc.value).startswith(f"bad.toml: {key}: = {value!r}; allowed: a number in "), str(exc.value)


def test_the_truth_mass_of_set_is_checked_against_the_payload_before_any_flight(tmp_path):
    sc = tmp_path / "drop.toml"
    sc.write_text(SHORT + "[[payload]]\ntime_s = 0.5\nmass_kg = -0.5\n")
    out = tmp_path / "o"
    res = mbd("sil", "--scenario", str(sc), "--controller", "pid", "--out", str(out), "--set", "truth.m=0.4")
    one_line_exit_2(res, "drop.toml (with truth.m = 0.4 kg): payload[0].mass_kg", "total mass -0.1 kg")
    assert not out.exists()


def test_every_scenario_file_passes_the_checks():
    for sc in load_scenarios(["hover_gusts", "crash_recovery", "spiral", "motor_off_sweep", "tune_steps",
                              "tune_circle", "tune_fast_circle", "tune_drop"]):
        assert sc.duration_s > 0


def _free_fall(tmp_path):
    """All motors off for the rest of the flight from 2 m, no fault metrics asked for."""
    return parse_scenario({"name": "fall", "duration_s": 2.0, "start": {"position_m": [0, 0, 2.0]},
                           "motor_fault": [{"start_s": 0.2, "duration_s": 5.0, "motors": [1, 2, 3, 4]}]}, "fall")


def test_a_crash_is_flagged_without_fault_metrics(tmp_path):
    from mbd.sim.flights import fly
    from mbd.sim.values import controller_values
    sc = _free_fall(tmp_path)
    res = fly(sc, "pid", controller_values(("pid",))["pid"])
    m = flight_metrics(res, sc)
    assert m["crashed"] and m["finite"] and "recovered" not in m
    assert 0.2 + 0.55 < m["crash_s"] < 0.2 + 0.75          # about sqrt(2 h / g) after the motors stop
    hover = load_scenario("hover_gusts")
    m = flight_metrics(fly(hover, "pid", controller_values(("pid",))["pid"]), hover)
    assert not m["crashed"] and m["crash_s"] is None


def test_a_non_finite_flight_is_flagged_and_the_run_exits_1(tmp_path, monkeypatch, capsys):
    from mbd.sim.flights import FlightRun
    real_chunks = FlightRun.chunks

    def diverging(self, progress=None):       # what a diverging law does to the log, from 0.5 s on
        for t, log in real_chunks(self, progress):
            log[t >= 0.5, :] = np.nan
            yield t, log
    monkeypatch.setattr(FlightRun, "chunks", diverging)
    sc = tmp_path / "s.toml"
    sc.write_text(SHORT)
    rc = cli.main(["sil", "--scenario", str(sc), "--controller", "tde", "--no-plots", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "1 flight(s) went non-finite: short/tde" in err[0], err
    m = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert m["meta"]["complete"] is False and m["meta"]["non_finite"] == ["short/tde"]
    flight = m["experiments"]["short"]["tde"]
    assert flight["finite"] is False and flight["crashed"] is True and flight["crash_s"] == pytest.approx(0.5, abs=0.01)


# --- defect 5: tracebacks instead of one-line errors --------------------------------------------------
@pytest.mark.parametrize("content, message", [
    (b"\xff\xfe\x00\x81binary", "not a text file (not UTF-8)"),
    (b"name = \"x\"\nduration_s = [", "not valid TOML"),
    (None, "is a folder, not a file"),
])
def test_unreadable_scenario_and_parameter_files_give_one_line(tmp_path, content, message):
    bad = tmp_path / "bad.toml"
    if content is None:
        bad.mkdir()
    else:
        bad.write_bytes(content)
    for args in (("--scenario", str(bad)), ("--scenario", "hover_gusts", "--nominal", str(bad))):
        res = mbd("sil", *args, "--out", str(tmp_path / "o"))
        one_line_exit_2(res, str(bad), message)
    assert not (tmp_path / "o").exists()


def test_a_file_without_read_permission_gives_one_line(tmp_path, monkeypatch):
    bad = tmp_path / "locked.toml"
    bad.write_text(SHORT)
    bad.chmod(0)
    if os.geteuid() == 0:      # root reads anything: make the read fail as it does for a user
        def refuse(*a, **k):
            raise PermissionError(13, "Permission denied")
        monkeypatch.setattr(os, "open", refuse)     # how mbd.core.inputfile opens the file
    with pytest.raises(ModelError, match="locked.toml: not readable"):
        read_toml(bad)


@pytest.mark.parametrize("args, words", [
    (("sil", "--seed", "-1"), ("--seed", "-1 is outside the allowed 0 .. 4294967295")),
    (("sil", "--seed", "x"), ("--seed", "'x' is not an integer (allowed: 0 .. 4294967295)")),
    (("bench", "--repeats", "0"), ("--repeats", "0 is outside the allowed 1 .. 1000")),
    (("sil", "--scenario", "no_such"), ("scenario 'no_such' not found",)),
    (("sil", "--controller", "lqr"), ("--controller 'lqr'",)),
])
def test_bad_command_line_values_give_one_line(tmp_path, args, words):
    res = mbd(*args, "--out", str(tmp_path / "o")) if args[0] == "sil" else mbd(*args)
    one_line_exit_2(res, *words)
    assert not (tmp_path / "o").exists()


def test_a_missing_c_compiler_gives_one_line(tmp_path):
    res = mbd("sil", "--scenario", "hover_gusts", "--controller", "pid", "--out", str(tmp_path / "o"),
              env={"CC": "/no/such/cc", "MBD_CACHE_DIR": str(tmp_path / "cache")})
    one_line_exit_2(res, "CC='/no/such/cc': C compiler not found")
    assert not (tmp_path / "o").exists()


def test_an_unwritable_out_gives_one_line_before_any_flight(tmp_path):
    (tmp_path / "file").write_text("x")
    res = mbd("sil", "--scenario", "hover_gusts", "--out", str(tmp_path / "file" / "o"))
    one_line_exit_2(res, "file is a file, not a folder")
    assert (tmp_path / "file").read_text() == "x"


def test_a_full_disk_gives_one_line_and_keeps_the_old_output(tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    sc = tmp_path / "s.toml"
    sc.write_text(SHORT)
    argv = ["sil", "--scenario", str(sc), "--controller", "pid", "--no-plots", "--out", str(out)]
    assert cli.main(argv) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def full(self, rows):
        raise OSError(28, "No space left on device", "log.npy")
    monkeypatch.setattr(RowStream, "write", full)
    capsys.readouterr()
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o", "s.toml"]


# --- defect 6: tune --evals -------------------------------------------------------------------------
@pytest.mark.parametrize("evals", ["0", "-5", "1"])
def test_tune_refuses_a_budget_without_a_search_and_keeps_the_gains_file(evals):
    before = hashlib.sha256(gains_file("tde").read_bytes()).hexdigest()
    res = mbd("tune", "--controller", "tde", "--evals", evals)
    one_line_exit_2(res, "--evals", "allowed 2 .. 1000000 (the start and at least one candidate)")
    assert hashlib.sha256(gains_file("tde").read_bytes()).hexdigest() == before


def test_run_tune_refuses_a_budget_without_a_search_too():
    from mbd.app.tune import run_tune
    with pytest.raises(ModelError, match="--evals 0: allowed an integer >= 2"):
        run_tune(("tde",), 0, write=False)


def test_run_bench_refuses_no_repeats():
    from mbd.app.bench import run_bench
    with pytest.raises(ModelError, match="--repeats 0"):
        run_bench(("hover_gusts",), 0)


def test_the_scenario_dir_is_left_alone():
    """No output of any test lands beside the packaged scenarios (defect 1's absolute-path case)."""
    assert all(p.suffix == ".toml" for p in Path(SCENARIO_DIR).iterdir())


def test_keys_holding_a_newline_still_give_one_line(tmp_path):
    """Found by the property tests: a --set key or a quoted TOML key may hold a newline."""
    from mbd.core.paramfile import load_params
    from mbd.core.paramset import parse_assignments
    from mbd.models.vehicle import vehicle_table
    from mbd.sim.values import apply_overrides, controller_values
    p = tmp_path / "p.toml"
    p.write_text('"a\\nb" = 1\n')
    cases = [lambda: apply_overrides(controller_values(("pid",)), parse_assignments(["0\n0=0"])),
             lambda: load_params(p, vehicle_table()),
             lambda: parse_scenario({"name": "x", "duration_s": 1.0, "a\nb": 1}, "s.toml"),
             lambda: parse_scenario({"name": "x", "duration_s": 1.0, "gust": {"a\nb": 1}}, "s.toml"),
             lambda: load_scenario("no\nsuch")]
    for case in cases:
        with pytest.raises(ModelError) as exc:
            case()
        assert "\n" not in str(exc.value) and "\\n" in str(exc.value), str(exc.value)
