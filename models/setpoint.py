"""Thrust and attitude set-point from a commanded earth-frame force (section 3).

Shared by the FPID-TDE position loop and the PID baseline, so both fly the
same mapping and the same limits.
"""
from __future__ import annotations

import casadi as ca
from mbd.models.math3d import clamp

# exact: T = |F|, exact inversion of F = T R(Theta) e3 (default);
# literal: paper Eq. 19 (corrected): small angles, u1 = Fz
ATTITUDE_MAPS = ("exact", "literal")
ATTITUDE_MAP_EXACT, ATTITUDE_MAP_LITERAL = range(2)


def limit_force(F, T_min, T_max, tilt_max):
    """Saturate thrust and tilt with vertical priority.

    Fz is clamped to [T_min, T_max] first; the horizontal part is then scaled
    to fit both the tilt limit and the total thrust left. Returns the limited
    force and 1.0 where any limit acted (for the anti-windup).
    """
    Fz = clamp(F[2], T_min, T_max)
    h = ca.sqrt(F[0] * F[0] + F[1] * F[1])
    h_max = ca.fmin(Fz * ca.tan(tilt_max), ca.sqrt(ca.fmax(T_max * T_max - Fz * Fz, 0)))
    scale = ca.fmin(1, h_max / ca.fmax(h, 1e-9))
    limited = ca.logic_or(F[2] != Fz, scale < 1)
    return ca.vertcat(F[0] * scale, F[1] * scale, Fz), limited


def attitude_from_force(F, psi_d, psi_meas, m, g, mode):
    """(T, phi_d, theta_d) for force F; ``mode`` selects exact or paper-literal."""
    sp, cp = ca.sin(psi_d), ca.cos(psi_d)
    T_exact = ca.norm_2(F)
    phi_exact = ca.asin(clamp((F[0] * sp - F[1] * cp) / ca.fmax(T_exact, 1e-9), -1, 1))
    theta_exact = ca.atan2(F[0] * cp + F[1] * sp, F[2])
    sm, cm = ca.sin(psi_meas), ca.cos(psi_meas)
    mg = m * g
    phi_lit = (F[0] * sm - F[1] * cm) / mg
    theta_lit = (F[0] * cm + F[1] * sm) / mg
    literal = mode == ATTITUDE_MAP_LITERAL
    return (ca.if_else(literal, F[2], T_exact),
            ca.if_else(literal, phi_lit, phi_exact),
            ca.if_else(literal, theta_lit, theta_exact))
