"""Thrust and attitude set-point from a commanded earth-frame force (section 3).

Shared by the FPID-TDE position loop and the PID baseline, so both fly the
same mapping and the same limits.
"""
from __future__ import annotations

import casadi as ca

from mbd.core.params import gain, limit
from mbd.models.math3d import clamp, quat_from_euler

# exact: T = |F|, exact inversion of F = T R(Theta) e3 (default);
# literal: paper Eq. 19 (corrected): small angles, u1 = Fz
ATTITUDE_MAPS = ("exact", "literal")
ATTITUDE_MAP_EXACT, ATTITUDE_MAP_LITERAL = range(2)

# the limits of the mapping and the filter of the differenced attitude set-point, declared once for
# every position loop that flies this mapping
SETPOINT_PARAMS = (
    limit("tilt_max", "rad", 0.1, 1.45, "tilt limit of the force set-point"),
    limit("T_min_frac", "1", 0.0, 0.5, "lowest collective thrust as a share of N F_max (N motors)"),
    limit("T_max_frac", "1", 0.5, 1.0, "highest collective thrust as a share of N F_max (N motors)"),
    gain("tau_sp", "s", 0.0, 1.0, "filter of the differenced attitude set-point", (0.005, 0.5, "log")),
)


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


def attitude_from_force(F, psi_d, psi_meas, m, g, mode, quaternion: bool = False):
    """(T, phi_d, theta_d) for force F (and the same attitude as a quaternion with ``quaternion``);
    ``mode`` selects exact or paper-literal.

    Exact: T = |F|, sin phi_d = (Fx sin psi_d - Fy cos psi_d) / T, theta_d the angle of
    (Fx cos psi_d + Fy sin psi_d, Fz), taken as an arcsine of its sine (Fz >= 0 after the thrust
    limits, so |theta_d| <= 90 deg; an arcsine costs half an arctangent on the target). The heading's
    sine and cosine come from its half angle by the double-angle formulas, and the quaternion
    qz(psi_d) qy(theta_d) qx(phi_d) from half angles got from the full ones with square roots: two
    trigonometric calls in all.
    """
    sh, ch = ca.sin(psi_d / 2), ca.cos(psi_d / 2)
    sp, cp = 2 * sh * ch, ch * ch - sh * sh
    T_exact = ca.norm_2(F)
    s_phi = clamp((F[0] * sp - F[1] * cp) / ca.fmax(T_exact, 1e-9), -1, 1)
    b = F[0] * cp + F[1] * sp
    r = ca.fmax(ca.sqrt(b * b + F[2] * F[2]), 1e-9)
    s_theta, c_theta = b / r, F[2] / r
    phi_exact = ca.asin(s_phi)
    theta_exact = ca.asin(s_theta)
    sm, cm = ca.sin(psi_meas), ca.cos(psi_meas)
    mg = m * g
    phi_lit = (F[0] * sm - F[1] * cm) / mg
    theta_lit = (F[0] * cm + F[1] * sm) / mg
    literal = mode == ATTITUDE_MAP_LITERAL
    out = (ca.if_else(literal, F[2], T_exact), ca.if_else(literal, phi_lit, phi_exact),
           ca.if_else(literal, theta_lit, theta_exact))
    if not quaternion:
        return out
    # half angles: cos(x/2) = sqrt((1 + cos x) / 2) >= 0 for |x| <= 180 deg, sin(x/2) = sin x / (2 cos(x/2))
    cph = ca.sqrt((1 + ca.sqrt(ca.fmax(1 - s_phi * s_phi, 0))) / 2)
    sph = s_phi / (2 * cph)
    cth = ca.fmax(ca.sqrt(ca.fmax((1 + c_theta) / 2, 0)), 1e-9)
    sth = s_theta / (2 * cth)
    q_exact = ca.vertcat(cph * cth * ch + sph * sth * sh, sph * cth * ch - cph * sth * sh,
                         cph * sth * ch + sph * cth * sh, cph * cth * sh - sph * sth * ch)
    q_literal = quat_from_euler(ca.vertcat(phi_lit, theta_lit, psi_d))
    return out + (ca.if_else(literal, q_literal, q_exact),)
