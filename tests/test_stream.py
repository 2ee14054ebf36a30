"""A flight streamed chunk by chunk is the flight flown whole, bit for bit, on every restartable backend."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mbd import backends
from mbd.sim.flights import FlightRun
from mbd.sim.scenario import load_scenario
from mbd.sim.signals import signals
from mbd.sim.values import controller_values


@pytest.mark.parametrize("backend", ["casadi", "c"])
@pytest.mark.parametrize("controller", ["tde", "pid"])
def test_streamed_flight_equals_the_whole_flight(backend, controller):
    # 12.3 s: two whole chunks of 5 s and a partial one that ends inside a frame
    sc = dataclasses.replace(load_scenario("crash_recovery"), duration_s=12.3)
    values = controller_values((controller,))[controller]
    run = FlightRun(sc, controller, values, backend=backends.get(backend))
    assert getattr(run.sim.backend, "chunk_ticks") < run.signals.n_ticks / 2   # really more than one chunk
    streamed = run.result()
    exo = signals(sc, run.sim.loop.exo.names, run.sim.loop.dt)
    whole = run.sim.run(exo, run.params, run.x0)
    assert streamed.log.shape == whole.log.shape == (run.n_samples, len(run.names))
    assert np.array_equal(streamed.log, whole.log)
    assert np.array_equal(streamed.t, whole.t)
    assert np.array_equal(streamed.final_state, whole.final_state, equal_nan=True)
    assert streamed.meta["final_state_time_s"] == pytest.approx(whole.meta["final_state_time_s"])
    # the fault at 5 s is in the second chunk: the flight is not trivially the same in every chunk
    assert np.ptp(streamed["p_z"]) > 0.1
