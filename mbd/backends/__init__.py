"""The backends that run generated code, above both the simulator and the stages that generate it.

Every backend a flight can choose, by name (the interface is mbd.sim.backend; ``Simulator`` takes
one of these kinds and the application chooses):

- ``casadi``: the simulator's own CasADi rollout of the loop, compiled once (mbd.sim.rollout);
- ``c`` / ``c-float``: the generated C controller (double / float) with the generated double plant,
  one call per flight (generated_c.py);
- ``fmi2`` / ``fmi3``: controller FMU and plant FMU co-simulated by our master (fmi.py).

ssp.py runs the same loop as an SSP with fmpy's own master (not a backend of the simulator: its
Jacobi master flies a different loop, one step late). Each backend module is imported when a
simulator first builds it, so naming the backends (the command line's choices) costs nothing.
"""
from __future__ import annotations

from mbd.core.errors import ModelError
from mbd.sim.backend import BackendKind
from mbd.sim.rollout import CASADI


def _generated_c(sim, name: str):
    from mbd.backends.generated_c import GeneratedC
    return GeneratedC(sim, name)


def _fmi(sim, name: str):
    from mbd.backends.fmi import FmiCosim
    return FmiCosim(sim, name)


BACKENDS: dict[str, BackendKind] = {k.name: k for k in (
    CASADI,
    BackendKind("c", _generated_c, "the generated C controller and plant (generated/, run `make codegen` after "
                                   "changing a model)"),
    BackendKind("c-float", _generated_c, "the generated float controller with the double plant"),
    BackendKind("fmi2", _fmi, "controller and plant FMUs (FMI 2.0) co-simulated by our master"),
    BackendKind("fmi3", _fmi, "controller and plant FMUs (FMI 3.0) co-simulated by our master"),
)}


def names() -> tuple[str, ...]:
    return tuple(BACKENDS)


def get(name: str) -> BackendKind:
    """The backend called ``name``, or a one-line ModelError naming the allowed ones."""
    if name not in BACKENDS:
        raise ModelError(f"unknown backend '{name}' (allowed: {', '.join(BACKENDS)})")
    return BACKENDS[name]
