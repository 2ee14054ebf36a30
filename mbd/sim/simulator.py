"""The SIL simulator: one closed loop (plant + controller) flown by a backend.

``Simulator`` folds the controller's switches (they are fixed per simulator:
a new switch set is a new, cached, compiled model), composes the loop, and
hands it to the backend it is given (mbd.sim.backend: the interface; the
caller chooses, the CasADi rollout by default). Gains, limits, the nominal
model and the truth plant's values are a runtime input (the parameter
vector), so tuning and campaigns never recompile. The simulator holds no
physics of its own: the initial trim comes from the plant model.
"""
from __future__ import annotations

import hashlib
from typing import Callable, Mapping

import numpy as np

from mbd.core.compose import ClosedLoop, compose
from mbd.core.errors import ModelError
from mbd.core.paramset import TRUTH, section, switches_of, vector
from mbd.models.controllers import CONTROLLERS, TICK_S, baseline
from mbd.models.parameters import space
from mbd.models.vehicle import PLANTS
from mbd.sim.backend import BackendKind
from mbd.sim.result import SimResult
from mbd.sim.rollout import CASADI


class Simulator:
    """A compiled closed loop of one plant kind and one registered law (default the baseline) with fixed switches.

    ``switches``: ``block.name`` -> value (name or index); the rest at their defaults (refined).
    """

    def __init__(self, plant: str = "truth", controller: str | None = None, switches: Mapping | None = None,
                 backend: BackendKind = CASADI, chunk_s: float = 5.0):
        controller = controller or baseline()
        if plant not in PLANTS:
            raise ModelError(f"unknown plant '{plant}' (allowed: {', '.join(PLANTS)})")
        if controller not in CONTROLLERS:
            raise ModelError(f"unknown controller '{controller}' (allowed: {', '.join(CONTROLLERS)})")
        if not isinstance(backend, BackendKind):
            raise TypeError(f"backend={backend!r}: a BackendKind (mbd.backends.get(name) gives one by name)")
        self.plant_kind, self.controller, self.chunk_s = plant, controller, chunk_s
        self.space = space(controller)
        raw = CONTROLLERS[controller].blocks()
        given = {k: self.space.parse(k, v, "switches") for k, v in (switches or {}).items()}
        for k, p in ((k, self.space.table[k]) for k in given):
            if p.kind != "switch":
                raise ModelError(f"switches: '{k}' is a {p.kind}, not a switch")
        self.blocks = [b.fold(switches_of(given, b)) for b in raw]
        self.switches = {f"{b.name}.{n}": v for b in self.blocks for n, v in b.folded}
        self.plant = PLANTS[plant]()
        self.loop: ClosedLoop = compose(self.plant, self.blocks, TICK_S)
        self.backend = backend(self)

    @property
    def tag(self) -> str:
        """A name for this model: plant, controller and, when not refined, a switch-set tag."""
        defaults = {f"{b.name}.{p.name}": int(p.default) for b in CONTROLLERS[self.controller].blocks()
                    for p in b.switches}
        extra = "" if self.switches == defaults else "_s" + hashlib.sha256(
            repr(sorted(self.switches.items())).encode()).hexdigest()[:6]
        return f"{self.plant_kind}_{self.controller}{extra}"

    # --- parameters and initial state ------------------------------------
    def check_switches(self, values: Mapping[str, float]) -> None:
        """Refuse values whose switches differ from the ones this simulator was compiled with."""
        for k, v in self.switches.items():
            if k in values and int(values[k]) != v:
                p = self.space.table[k]
                raise ModelError(f"{k} = {p.choice(values[k])}: this simulator was compiled with "
                                 f"{p.choice(v)} (use a simulator for that switch set)")

    def param_vector(self, values: Mapping[str, float]) -> np.ndarray:
        """The loop's parameter vector from qualified values (truth.*, nominal.*, <block>.*)."""
        self.check_switches(values)
        return vector(values, self.loop.params.names, self.space)

    def initial_state(self, values: Mapping[str, float], pos=(0.0, 0.0, 0.0), psi: float = 0.0,
                      payload_kg: float = 0.0) -> np.ndarray:
        """Trimmed hover at ``pos`` with yaw ``psi`` (the plant model's trim), controller at rest."""
        truth = section(values, TRUTH)
        p = [self.space.table[f"{TRUTH}.{q.name}"].check(truth[q.name], f"{TRUTH}.{q.name}")
             for q in self.plant.params]
        x = np.array(self.plant.trim(list(pos), psi, payload_kg, p)).ravel()
        return np.asarray(self.loop.initial_state(x), dtype=np.float64)

    # --- rollout ---------------------------------------------------------
    def run(self, exo: np.ndarray, params: np.ndarray, x0: np.ndarray,
            progress: Callable[[float, float], None] | None = None) -> SimResult:
        """Fly ``exo`` (n_ticks, n_exo), one row per plant tick."""
        n_exo = len(self.loop.exo)
        if exo.ndim != 2 or exo.shape[1] != n_exo:
            raise ValueError(f"exogenous signals must be (n_ticks, {n_exo}); got {exo.shape}")
        if not np.all(np.isfinite(exo)):
            raise ValueError("exogenous signals contain non-finite values")
        return self.backend.run(np.ascontiguousarray(exo, dtype=np.float64), params, x0, progress)

    def record(self, exo: np.ndarray, params: np.ndarray, x0: np.ndarray):
        """Fly on generated code and record, per tick, the controller's inputs and outputs (a backend
        with ``record``: mbd.backends.generated_c)."""
        rec = getattr(self.backend, "record", None)
        if rec is None:
            raise ModelError(f"record() needs a generated-code backend (c or c-float), not {self.backend.name}")
        return rec(np.ascontiguousarray(exo, dtype=np.float64), params, x0)
