"""Fly one scenario with one controller: the shared path of sil, tune, bench and campaigns.

Parameter values are flat and qualified (mbd.core.paramset): ``truth.*`` for
the plant, ``nominal.*`` for what the controllers believe, ``<block>.*`` for
gains, limits and switches. A scenario's ``plant_overrides`` change only
``truth.*``; the controllers keep their nominal model unless told otherwise.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Iterable, Mapping

import numpy as np

from mbd.core.errors import ModelError, unknown_key
from mbd.core.paramset import NOMINAL, TRUTH, mismatch, section
from mbd.models.controllers import CONTROLLERS
from mbd.models.parameters import default_values, load_nominal, load_vehicle, space
from mbd.sim.result import SimResult
from mbd.sim.scenario import Scenario, check_mass
from mbd.sim.signals import Signals
from mbd.sim.simulator import Simulator


@lru_cache(maxsize=None)
def _simulator(plant: str, controller: str, backend: str, switches: tuple) -> Simulator:
    return Simulator(plant, controller, dict(switches), backend=backend)


def simulator(plant: str = "truth", controller: str = "tde", backend: str = "casadi",
              values: Mapping[str, float] | None = None) -> Simulator:
    """One compiled simulator per (plant, controller, backend, switch set), built on first use."""
    sp = space(controller)
    sw = tuple(sorted((k, int(v)) for k, v in (values or {}).items()
                      if k in sp.table and sp.table[k].kind == "switch"))
    return _simulator(plant, controller, backend, sw)


def scenario_values(sc: Scenario, values: Mapping[str, float], controller: str) -> dict[str, float]:
    """``values`` with the scenario's ``plant_overrides`` applied to the truth plant (and checked)."""
    out = dict(values)
    sp = space(controller)
    for k, v in sc.data.get("plant_overrides", {}).items():
        out[f"{TRUTH}.{k}"] = sp.parse(f"{TRUTH}.{k}", v, f"scenario '{sc.name}' plant_overrides")
    return out


def check_setups(flights: Iterable[Scenario], values: Mapping[str, Mapping[str, float]]) -> None:
    """Every flight of a run against every controller's values, before the first one flies: a scenario
    that is valid with the vehicle file can still be impossible with ``--set truth.m`` (total mass)."""
    for sc in flights:
        where = str(sc.path) if sc.path else f"scenario '{sc.name}'"
        for c, vals in values.items():
            m = scenario_values(sc, vals, c)[f"{TRUTH}.m"]
            check_mass(sc, m, f"{where} (with truth.m = {m:g} kg)")


def apply_overrides(values: dict[str, dict[str, float]], assignments: Mapping[str, str],
                    where: str = "--set") -> None:
    """Apply ``key=value`` text to the values of each controller that has the key (truth.* and
    nominal.* go to all); a key no controller has is an error naming the nearest known keys."""
    spaces = {c: space(c) for c in values}
    for key, text in assignments.items():
        takers = [c for c, sp in spaces.items() if key in sp.table]
        if not takers:
            for sp in spaces.values():
                if key in sp.model_refs:
                    sp.param(key, where)   # raises, naming the nominal key to set instead
            raise unknown_key(where, key, {k for sp in spaces.values() for k in sp.table})
        for c in takers:
            values[c][key] = spaces[c].parse(key, text, where)


def controller_values(controllers: Iterable[str], variant: str = "refined", nominal_file=None,
                      overrides: Mapping[str, str] | None = None) -> dict[str, dict[str, float]]:
    """Every controller's values: files, variant, then ``overrides`` (``--set``)."""
    controllers = tuple(controllers)
    for c in controllers:       # before any lookup by name (a KeyError of a dict otherwise)
        if not isinstance(c, str) or c not in CONTROLLERS:
            raise unknown_key("--controller", str(c), CONTROLLERS)
    vehicle = load_vehicle()
    nominal = load_nominal(nominal_file, vehicle)
    out = {c: default_values(c, variant, vehicle, nominal) for c in controllers}
    apply_overrides(out, overrides or {})
    return out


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
                 backend: str = "casadi", seed: int | None = None):
        self.sc, self.controller = sc, controller
        self.values = scenario_values(sc, values, controller)
        self.sim = sim = simulator(plant, controller, backend, self.values)
        self.signals = Signals(sc, sim.loop.exo.names, sim.loop.dt, seed)
        self.params = sim.param_vector(self.values)
        self.x0 = sim.initial_state(self.values, sc.start_position, sc.start_yaw)
        loop = sim.loop
        self.names, self.units = loop.log.names, loop.log.units
        self.n_samples = -(-self.signals.n_ticks // loop.log_every)
        if self.n_samples == 0:
            raise ModelError(f"scenario '{sc.name}' is shorter than one log interval")
        self.final_state, self.run_s = None, 0.0
        self.meta = dict(scenario=sc.name, controller=controller, plant=plant, backend=backend,
                         seed=sc.seed if seed is None else seed, model=model_record(self.values),
                         switches={k: sim.space.table[k].choice(v) for k, v in sim.switches.items()})

    def chunks(self, progress=None):
        sim, loop, gen = self.sim, self.sim.loop, self.signals
        size = getattr(sim.backend, "chunk_ticks", None) or gen.n_ticks
        x = self.x0
        self.run_s = 0.0
        for k0, exo in gen.chunks(size):
            res = sim.run(exo, self.params, x)
            self.run_s += res.run_s
            x = res.final_state
            s0 = k0 // loop.log_every
            yield np.arange(s0, s0 + len(res.t)) * loop.log_every * loop.dt, res.log
            self.final_state, self.meta["final_state_time_s"] = x, k0 * loop.dt + res.meta["final_state_time_s"]
            if progress:
                progress((k0 + len(exo)) * loop.dt, gen.n_ticks * loop.dt)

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


def fly(sc: Scenario, controller: str, values: Mapping[str, float], plant: str = "truth", backend: str = "casadi",
        seed: int | None = None, progress=None) -> SimResult:
    """Fly one scenario, the whole log in memory (``FlightRun`` streams it)."""
    return FlightRun(sc, controller, values, plant, backend, seed).result(progress)
