"""Fly one scenario with one controller: the shared path of sil, tune, bench, cosim, the PIL and the API.

Parameter values are flat and qualified (mbd.core.paramset): ``truth.*`` for
the plant, ``nominal.*`` for what the controllers believe, ``<block>.*`` for
gains, limits and switches. A flight's values are assembled by
mbd.sim.values.flight_values (files < variant < --set < scenario < draw); the
compiled simulators are kept here, one per plant, controller, backend and
switch set per process (campaign workers share them too).
"""
from __future__ import annotations

from typing import Iterable, Mapping

import numpy as np

from mbd.core import paths
from mbd.core.errors import ModelError
from mbd.core.paramset import NOMINAL, TRUTH, mismatch, section
from mbd.models.controllers import baseline
from mbd.models.parameters import space
from mbd.sim.backend import BackendKind
from mbd.sim.result import SimResult
from mbd.sim.rollout import CASADI
from mbd.sim.scenario import Scenario, check_mass
from mbd.sim.signals import Signals, signals
from mbd.sim.simulator import Simulator
from mbd.sim.values import flight_values


@paths.per_project
def _simulator(plant: str, controller: str, backend: BackendKind, switches: tuple) -> Simulator:
    return Simulator(plant, controller, dict(switches), backend=backend)


def simulator(plant: str = "truth", controller: str | None = None, backend: BackendKind = CASADI,
              values: Mapping[str, float] | None = None) -> Simulator:
    """One compiled simulator per (project, plant, controller (default the baseline), backend, switch set of
    ``values``), built on first use."""
    controller = controller or baseline()
    sp = space(controller)
    sw = tuple(sorted((k, int(v)) for k, v in (values or {}).items()
                      if k in sp.table and sp.table[k].kind == "switch"))
    return _simulator(plant, controller, backend, sw)


def check_setups(flights: Iterable[Scenario], values: Mapping[str, Mapping[str, float]]) -> None:
    """Every flight of a run against every controller's values, before the first one flies: a scenario
    that is valid with the vehicle file can still be impossible with ``--set truth.m`` (total mass)."""
    for sc in flights:
        where = str(sc.path) if sc.path else f"scenario '{sc.name}'"
        for vals in values.values():
            m = flight_values(vals, sc)[f"{TRUTH}.m"]
            check_mass(sc, m, f"{where} (with truth.m = {m:g} kg)")


def model_record(values: Mapping[str, float]) -> dict:
    """What the flight's plant was and what its controller believed, with their ratios."""
    return {"truth": section(values, TRUTH), "nominal": section(values, NOMINAL), "mismatch": mismatch(values)}


class FlightRun:
    """One flight as a stream of log chunks: memory bounded by a chunk, whatever the flight's length.

    ``chunks()`` yields (t, log) rows in order; afterwards ``final_state``, ``run_s`` and ``meta`` hold
    what ``fly()`` puts in its SimResult. The chunks are the flight the whole-flight rollout flies, bit
    for bit (tests/test_stream.py): the rollout restarts from the state after each chunk's last frame.
    A backend that cannot restart (the FMUs start from their reset state) gets the flight in one chunk.
    """

    def __init__(self, sc: Scenario, controller: str, values: Mapping[str, float], plant: str = "truth",
                 backend: BackendKind = CASADI, seed: int | None = None, sim: Simulator | None = None,
                 draw: Mapping[str, float] | None = None, assembled: bool = False):
        """``values``: the run's values of ``controller`` (mbd.sim.values.controller_values); the flight
        flies ``flight_values(values, sc, draw)`` (``draw``: absolute truth.* / nominal.* values over the
        scenario's, as a campaign draw) on the cached simulator of its switch set, or on ``sim``.
        ``assembled``: ``values`` are already this flight's (a campaign draw's: flight_values applied)."""
        self.sc, self.controller = sc, controller
        self.seed = sc.seed if seed is None else seed
        self.values = dict(values) if assembled else flight_values(values, sc, draw)
        self.sim = sim = sim or simulator(plant, controller, backend, self.values)
        self.signals = Signals(sc, sim.loop.exo.names, sim.loop.dt, seed)
        self.params = sim.param_vector(self.values)
        self.x0 = sim.initial_state(self.values, sc.start_position, sc.start_yaw)
        loop = sim.loop
        self.names, self.units = loop.log.names, loop.log.units
        self.n_samples = -(-self.signals.n_ticks // loop.log_every)
        if self.n_samples == 0:
            raise ModelError(f"scenario '{sc.name}' is shorter than one log interval")
        self.final_state, self.run_s = None, 0.0
        self.meta = dict(scenario=sc.name, controller=controller, plant=sim.plant_kind, backend=sim.backend.name,
                         seed=self.seed, model=model_record(self.values),
                         switches={k: sim.space.table[k].choice(v) for k, v in sim.switches.items()})

    def exo(self) -> np.ndarray:
        """The whole flight's exogenous inputs at once (for flights flown in one call), made afresh: the
        same rows ``chunks()`` flies."""
        return signals(self.sc, self.signals.names, self.signals.dt, self.seed)

    @property
    def chunk_ticks(self) -> int:
        """Ticks per chunk: where the backend restarts (the whole flight for one that cannot)."""
        return getattr(self.sim.backend, "chunk_ticks", None) or self.signals.n_ticks

    def chunks(self, progress=None):
        gen, dt = self.signals, self.sim.loop.dt
        self._x = self.x0
        self.run_s = 0.0
        for k0, exo in gen.chunks(self.chunk_ticks):
            yield self.advance(k0, exo)
            if progress:
                progress((k0 + len(exo)) * dt, gen.n_ticks * dt)

    def advance(self, k0: int, exo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fly ticks ``k0 .. k0 + len(exo) - 1`` (the next chunk, after ``chunks`` started or the one
        before): (t, log) of its samples. Flights that share their inputs (a campaign draw's controllers)
        are each given the same chunk."""
        loop = self.sim.loop
        x = self.x0 if k0 == 0 else self._x
        res = self.sim.run(exo, self.params, x)
        self.run_s = (0.0 if k0 == 0 else self.run_s) + res.run_s
        self._x = self.final_state = res.final_state
        self.meta["final_state_time_s"] = k0 * loop.dt + res.meta["final_state_time_s"]
        s0 = k0 // loop.log_every
        return np.arange(s0, s0 + len(res.t)) * loop.log_every * loop.dt, res.log

    def result(self, progress=None) -> SimResult:
        """The whole flight in memory."""
        log = np.empty((self.n_samples, len(self.names)))
        t = np.empty(self.n_samples)
        i = 0
        for tc, lc in self.chunks(progress):
            log[i:i + len(tc)], t[i:i + len(tc)] = lc, tc
            i += len(tc)
        res = SimResult(t, log, self.names, self.units, self.final_state, self.run_s)
        res.meta.update(self.meta)
        return res


def fly(sc: Scenario, controller: str, values: Mapping[str, float], plant: str = "truth",
        backend: BackendKind = CASADI, seed: int | None = None, progress=None) -> SimResult:
    """Fly one scenario, the whole log in memory (``FlightRun`` streams it)."""
    return FlightRun(sc, controller, values, plant, backend, seed).result(progress)
