"""Simulation backends behind one small interface (base.Backend), registered by name.

A backend flies a composed closed loop (mbd.core.compose.ClosedLoop) given the
exogenous signals (one row per tick), the parameter vector and the initial
frame state, and returns a SimResult in the loop's log layout:

- ``casadi``: the CasADi rollout of the loop, compiled once (casadi_rollout.py);
- ``c`` / ``c-float``: the generated C controller (double / float) with the generated double
  plant, one call per flight (generated_c.py);
- ``fmi2`` / ``fmi3``: controller FMU and plant FMU co-simulated by our master (fmi.py).
"""
from mbd.sim.backends import casadi_rollout, fmi, generated_c  # noqa: F401  (they register themselves)
from mbd.sim.backends.base import Backend, create, names  # noqa: F401
