"""Exogenous inputs made chunk by chunk are the inputs of the whole flight, and each noise stream is its own."""
from __future__ import annotations

import numpy as np
import pytest

from mbd.models.vehicle import NOISE_INPUTS, disturbance_inputs
from mbd.sim.scenario import parse_scenario
from mbd.sim.signals import Signals, signals

DT = 0.0005
NAMES = tuple(s.name for s in disturbance_inputs() + NOISE_INPUTS)


def _scenario(**extra):
    doc = {"name": "chunks", "duration_s": 3.0, "seed": 11,
           "start": {"position_m": [0.0, 0.0, 1.0]}, "reference": {"kind": "hold", "position_m": [0.0, 0.0, 1.0]},
           "gust": {"enabled": True, "hold_s": 0.013},
           "sensors": {"preset": "gps", "attitude": {"tau_s": 0.05, "hold_s": 0.0035}},
           "motor_fault": [{"start_s": 1.0, "duration_s": 0.4, "motors": [2]}],
           "payload": [{"time_s": 2.1, "mass_kg": 0.2}]}
    doc.update(extra)
    return parse_scenario(doc, "chunks")


@pytest.mark.parametrize("size", [1, 7, 333, 2000, 6001])
def test_chunks_equal_the_whole_flight(size):
    sc = _scenario()
    whole = signals(sc, NAMES, DT)
    parts = [rows for _, rows in Signals(sc, NAMES, DT).chunks(size)]
    assert np.array_equal(np.vstack(parts), whole)
    assert whole.shape == (6000, len(NAMES))
    # the signals are there: gusts vary, noise varies, the fault and the payload show
    assert np.ptp(whole[:, NAMES.index("gust_x")]) > 0.1
    assert np.ptp(whole[:, NAMES.index("noise_att_x")]) > 0
    on2 = whole[:, NAMES.index("motor_on_2")]
    assert on2[2000:2800].max() == 0 and on2[:2000].min() == 1 and on2[2800:].min() == 1


def test_a_change_in_one_group_leaves_the_other_draws_alone():
    a = signals(_scenario(), NAMES, DT)
    b = signals(_scenario(sensors={"preset": "gps", "attitude": {"std": [0.1, 0.1, 0.1]}}), NAMES, DT)
    changed = {n for i, n in enumerate(NAMES) if not np.array_equal(a[:, i], b[:, i])}
    assert changed == {"noise_att_x", "noise_att_y", "noise_att_z"}


def test_ranges_are_asked_for_in_order():
    gen = Signals(_scenario(), NAMES, DT)
    gen.rows(0, 4000)
    with pytest.raises(Exception, match="forward only"):
        gen.rows(0, 10)


def test_a_motor_stuck_at_a_fraction_and_its_detection_delay():
    """motor_on_<i> drops at the fault's start, motor_stuck_<i> holds its fraction of F_max meanwhile, and the
    law's motor_ok_<i> drops detect_s later, all back at the fault's end; a fault without detect_s is never
    reported (the allocator keeps every motor)."""
    names = NAMES + ("motor_ok_1", "motor_ok_2", "motor_ok_3")
    sc = _scenario(motor_fault=[{"start_s": 1.0, "duration_s": 1.0, "motors": [2], "fraction": 0.3, "detect_s": 0.1},
                                {"start_s": 0.5, "duration_s": 0.2, "motors": [3]}])
    rows = signals(sc, names, DT)
    col = {n: rows[:, names.index(n)] for n in names}
    assert col["motor_on_2"][:2000].min() == 1 and col["motor_on_2"][2000:4000].max() == 0
    assert col["motor_on_2"][4000:].min() == 1
    assert np.all(col["motor_stuck_2"][2000:4000] == 0.3) and not col["motor_stuck_2"][:2000].any()
    assert not col["motor_stuck_2"][4000:].any()
    ok2 = col["motor_ok_2"]
    assert ok2[:2200].min() == 1 and ok2[2200:4000].max() == 0 and ok2[4000:].min() == 1
    assert col["motor_on_3"][1000:1400].max() == 0 and col["motor_ok_3"].min() == 1 and col["motor_ok_1"].min() == 1


def test_bad_fault_fraction_or_delay_is_named():
    from mbd.core.errors import ModelError
    for bad in ({"fraction": 1.5}, {"detect_s": -1.0}, {"fraction": "half"}):
        with pytest.raises(ModelError) as err:
            _scenario(motor_fault=[dict({"start_s": 1.0, "duration_s": 1.0, "motors": [2]}, **bad)])
        assert next(iter(bad)) in str(err.value) and "\n" not in str(err.value)
