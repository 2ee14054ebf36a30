"""A flight streamed chunk by chunk is the flight flown whole, bit for bit, on every backend."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import assert_same_bits

from mbd import backends
from mbd.sim.flights import FlightRun
from mbd.sim.scenario import load_scenario
from mbd.sim.signals import signals
from mbd.sim.values import controller_values


@pytest.mark.parametrize("backend", sorted(backends.names()))
@pytest.mark.parametrize("controller", ["tde", "pid"])
def test_streamed_flight_equals_the_whole_flight(backend, controller):
    # 12.3 s: two whole chunks of 5 s and a partial one that ends inside a frame
    sc = dataclasses.replace(load_scenario("crash_recovery"), duration_s=12.3)
    values = controller_values((controller,))[controller]
    run = FlightRun(sc, controller, values, backend=backends.get(backend))
    chunk = getattr(run.sim.backend, "chunk_ticks", None)
    streamed_rows = [len(t) for t, _ in FlightRun(sc, controller, values, backend=backends.get(backend)).chunks()]
    if chunk:           # a restartable backend: really more than one chunk, cut where the backend says
        assert chunk < run.signals.n_ticks / 2 and len(streamed_rows) == -(-run.signals.n_ticks // chunk)
    else:               # the FMUs start from their reset state: the flight streams as one chunk (FlightRun)
        assert streamed_rows == [run.n_samples]
    streamed = run.result()
    exo = signals(sc, run.sim.loop.exo.names, run.sim.loop.dt)
    whole = run.sim.run(exo, run.params, run.x0)
    assert streamed.log.shape == whole.log.shape == (run.n_samples, len(run.names))
    assert_same_bits(streamed.log, whole.log, run.names, backend)
    assert_same_bits(streamed.t, whole.t, None, "t")
    assert_same_bits(streamed.final_state, whole.final_state, None, "final state")
    assert streamed.meta["final_state_time_s"] == pytest.approx(whole.meta["final_state_time_s"])
    # the fault at 5 s is in the second chunk: the flight is not trivially the same in every chunk
    assert np.ptp(streamed["p_z"]) > 0.1
