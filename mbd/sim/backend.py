"""The backend interface: what flies a simulator's composed closed loop.

A ``Simulator`` is given a ``BackendKind`` (a name and how to build the backend for one simulator)
and builds its backend once; the simulator knows nothing else about it. The simulator's own kind is
``mbd.sim.rollout.CASADI`` (the CasADi rollout of the loop); the backends that run generated code
(the C controllers, the FMUs) live above the simulator and the stages that generate code
(``mbd.backends``, which also names every kind for the command line).

A built backend flies the exogenous signals (one row per tick), the parameter vector and the initial
frame state, and returns a SimResult in the loop's log layout. Optional: ``chunk_ticks`` (a streamed
flight restarts it after that many ticks; without it the flight goes in one call) and ``record()``
(the controller's inputs and outputs per tick, for the PIL).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from mbd.sim.result import SimResult


class Backend(Protocol):
    name: str
    emit_s: float          # seconds spent emitting C for this backend (0 when it reuses generated code)
    compile_s: float       # seconds spent compiling (0 when cached)

    def run(self, exo: np.ndarray, params: np.ndarray, x0: np.ndarray, progress=None) -> SimResult: ...


@dataclass(frozen=True)
class BackendKind:
    """A backend by name: ``kind(sim)`` builds it for one Simulator (hashable: simulators are cached by it)."""

    name: str
    build: Callable[[Any, str], Backend]     # (simulator, name) -> backend
    doc: str = ""

    def __call__(self, sim) -> Backend:
        return self.build(sim, self.name)
