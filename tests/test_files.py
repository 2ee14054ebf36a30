"""Parameter and scenario files: bad input is refused with a message naming it."""
import shutil

import pytest

from mbd.core.errors import ModelError
from mbd.core.paramfile import load_params, write_params
from mbd.core.params import Param, switch
from mbd.models.parameters import VEHICLE_FILE, gain_table, gains_file, load_gains, load_vehicle
from mbd.models.vehicle import vehicle_params
from mbd.sim.scenario import list_scenarios, load_scenario, parse_scenario


def test_vehicle_file_has_table1_values():
    v = load_vehicle()
    assert (v["g"], v["m"], v["l"], v["Jxx"], v["Jyy"], v["Jzz"]) == (9.8, 0.752, 0.125, 0.0056, 0.0056, 0.0104)
    assert (v["kd"], v["CT"], v["Cd"], v["rho_air"]) == (0.0251, 0.0165, 0.0624, 1.184)
    # thrust-to-weight ratio above 3 (design page section 1)
    assert 4 * v["F_max"] / (v["m"] * v["g"]) > 3.0


@pytest.mark.parametrize("edit, message", [
    (('value = 0.752', 'value = -1.0'), "'m' = -1 is outside the allowed range 0.05 .. 50 kg"),
    (('value = 0.752', 'value = nan'), "'m' = nan is not finite"),
    (('value = 0.752', 'value = "heavy"'), "'m' = 'heavy' is not a number"),
    (('unit = "kg"', 'unit = "g"'), "'m' has unit 'g'; expected 'kg'"),
    (('[m]', '[mass]'), "unknown key 'mass' (nearest: m"),
])
def test_bad_vehicle_file_names_the_key(tmp_path, edit, message):
    text = VEHICLE_FILE.read_text().replace(*edit, 1)
    bad = tmp_path / "vehicle.toml"
    bad.write_text(text)
    with pytest.raises(ModelError) as exc:
        load_vehicle(bad)
    assert str(bad) in str(exc.value)
    assert message in str(exc.value)


def test_missing_parameter_is_named(tmp_path):
    text = VEHICLE_FILE.read_text()
    start = text.index("[F_max]")
    end = text.index("[tau_motor]")
    bad = tmp_path / "vehicle.toml"
    bad.write_text(text[:start] + text[end:])
    with pytest.raises(ModelError, match=r"missing parameter\(s\) F_max$"):
        load_vehicle(bad)


def test_gains_files_hold_every_gain_and_limit_and_tuned_values_lie_in_their_search_interval():
    for ctrl in ("tde", "pid"):
        g = load_gains(ctrl)
        table = gain_table(ctrl)
        assert set(g) == set(table)
        assert {p.kind for p in table.values()} == {"gain", "limit"}
        for k, p in table.items():
            if p.kind == "gain" and "make tune" in _source(ctrl, k):
                lo, hi, _ = p.tune
                assert lo <= g[k] <= hi, k


def _source(ctrl, key):
    import tomllib
    blk, name = key.split(".")
    return tomllib.loads(gains_file(ctrl).read_text())[blk][name]["source"]


def test_gains_file_with_a_misspelt_key_names_the_nearest(tmp_path):
    bad = tmp_path / "gains.toml"
    bad.write_text(gains_file("tde").read_text().replace("[fpid_tde.m_bar]", "[fpid_tde.m_barr]"))
    with pytest.raises(ModelError, match=r"unknown key 'fpid_tde.m_barr' \(nearest: fpid_tde.m_bar"):
        load_gains("tde", bad)


def test_write_params_round_trips_and_is_atomic(tmp_path):
    table = {"blk.a": Param("a", "m", 0.0, 2.0, "a length"), "blk.b": Param("b", "s", 0.0, 1.0, "a time"),
             "blk.mode": switch("mode", ("off", "on"), "on", "a switch")}
    path = tmp_path / "p.toml"
    write_params(path, table, {"blk.a": 1.25, "blk.b": 0.5, "blk.mode": 0}, {"blk.a": "test", "blk.b": "test",
                                                                                  "blk.mode": "test"}, "header line")
    assert load_params(path, table) == {"blk.a": 1.25, "blk.b": 0.5, "blk.mode": 0}
    assert '[blk.mode]\nvalue = "off"' in path.read_text()
    before = path.read_text()
    with pytest.raises(ModelError):
        write_params(path, table, {"blk.a": 5.0, "blk.b": 0.5}, {"blk.a": "x", "blk.b": "x"})
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["p.toml"]


def test_every_scenario_file_loads():
    names = list_scenarios()
    for needed in ("hover_gusts", "crash_recovery", "spiral", "motor_off_sweep"):
        assert needed in names
    for n in names:
        assert load_scenario(n).duration_s > 0


BASE = {"name": "t", "duration_s": 1.0}


@pytest.mark.parametrize("data, message", [
    ({**BASE, "speed": 3}, "'speed': unknown key"),
    ({**BASE, "duration_s": -1.0}, "duration_s: = -1.0; allowed: a number in 0.02 .. 3600.0"),
    ({**BASE, "gust": {"enabled": True, "mean": [1, 2, 3]}}, "gust.mean: unknown key"),
    ({**BASE, "gust": {"mean_N": [1, 2]}}, "gust.mean_N: must be a list of 3 finite numbers"),
    ({**BASE, "reference": {"kind": "figure8"}}, "reference.kind: = 'figure8'; allowed: hold, spiral, steps, circle"),
    ({**BASE, "motor_fault": [{"start_s": 1.0, "duration_s": 0.5, "motors": [5]}]},
     "motor_fault[0].motors: must be \"all\" or a non-empty list of motor numbers 1..4"),
    ({**BASE, "motor_fault": [{"start_s": 1.0, "motors": [1]}]}, "motor_fault[0]: missing key 'duration_s'"),
    ({**BASE, "sensors": {"preset": "rtk"}}, "sensors.preset: = 'rtk'; allowed: none, gps"),
    ({**BASE, "sensors": {"gyro": {"std": [0.1, 0.1, float("nan")]}}}, "sensors.gyro.std: must be a list of 3 finite"),
    ({"duration_s": 1.0}, "missing key 'name'"),
])
def test_bad_scenario_is_rejected_naming_the_key(data, message):
    with pytest.raises(ModelError) as exc:
        parse_scenario(data, "bad.toml")
    assert "bad.toml" in str(exc.value)
    assert message in str(exc.value)


def test_bad_scenario_file_names_the_file(tmp_path):
    src = load_scenario("hover_gusts").path
    bad = tmp_path / "hover.toml"
    shutil.copy(src, bad)
    bad.write_text(bad.read_text().replace("hold_s = 0.1", "hold_s = 0.1\nhold_time = 3"))
    with pytest.raises(ModelError, match=r"hover.toml: gust.hold_time: unknown key"):
        load_scenario(bad)


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(ModelError, match="known: .*hover_gusts"):
        load_scenario("no_such_flight")


def test_block_rejects_bad_names():
    from mbd.core.blocks import Block, Signal
    with pytest.raises(ModelError, match="not a valid C identifier"):
        Block("b", (Signal("1x", "m"),), (), (), ())
    with pytest.raises(ModelError, match="duplicate input name 'x'"):
        Block("b", (Signal("x", "m"), Signal("x", "m")), (), (), ())
    with pytest.raises(ModelError, match="default 'fast' is not one of"):
        switch("mode", ("off", "on"), "fast", "")


def test_vehicle_table_has_a_unit_and_range_for_every_parameter():
    for p in vehicle_params():
        assert p.unit and p.lo <= p.hi
