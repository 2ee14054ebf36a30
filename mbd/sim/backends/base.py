"""The backend interface and its registry."""
from __future__ import annotations

from typing import Callable, Protocol

import numpy as np

from mbd.core.errors import ModelError
from mbd.sim.result import SimResult


class Backend(Protocol):
    name: str
    emit_s: float          # seconds spent emitting C for this backend (0 when it reuses generated code)
    compile_s: float       # seconds spent compiling (0 when cached)

    def run(self, exo: np.ndarray, params: np.ndarray, x0: np.ndarray, progress=None) -> SimResult: ...


_REGISTRY: dict[str, Callable] = {}


def register(*names: str):
    """Class decorator: ``cls(sim, name)`` builds the backend ``name`` for a Simulator."""
    def deco(cls):
        for n in names:
            _REGISTRY[n] = cls
        return cls
    return deco


def names() -> tuple[str, ...]:
    return tuple(_REGISTRY)


def create(name: str, sim) -> Backend:
    if name not in _REGISTRY:
        raise ModelError(f"unknown backend '{name}' (allowed: {', '.join(_REGISTRY)})")
    return _REGISTRY[name](sim, name)
