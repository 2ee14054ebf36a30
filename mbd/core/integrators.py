"""Fixed-step integrators for continuous blocks (no adaptive stepping)."""
from __future__ import annotations

import casadi as ca

from mbd.core.blocks import ContinuousBlock


def rk4_tick(block: ContinuousBlock, dt: float) -> ca.Function:
    """One classical RK4 step of ``block.ode`` over ``dt`` seconds, inputs held.

    The block's projection (e.g. quaternion normalisation) follows the step.
    Built as one SX function so the four stages are inlined and fused.
    """
    x = ca.SX.sym("x", block.nx)
    u = ca.SX.sym("u", block.nu)
    p = ca.SX.sym("p", block.np)
    f = block.ode
    k1 = f(x, u, p)
    k2 = f(x + dt / 2 * k1, u, p)
    k3 = f(x + dt / 2 * k2, u, p)
    k4 = f(x + dt * k3, u, p)
    x_next = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    if block.project is not None:
        x_next = block.project(x_next)
    # common-subexpression elimination merges what the four stages share
    return ca.Function(f"{block.name}_tick", [x, u, p], [x_next], ["x", "u", "p"], ["x_next"], {"cse": True})
