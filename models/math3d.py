"""Symbolic math shared by plant and controllers (SI units, z up, ZYX Euler).

Euler angles: roll phi, pitch theta, yaw psi; ``R = Rz(psi) Ry(theta) Rx(phi)``
maps body to earth. Quaternions are Hamilton, scalar first ``(w, x, y, z)``.
"""
from __future__ import annotations

import casadi as ca


def sig(a, r):
    """``sig(a)^r = |a|^r sign(a)``; finite at a = 0 for r > 0."""
    return ca.sign(a) * ca.power(ca.fabs(a), r)


def clamp(a, lo, hi):
    return ca.fmin(ca.fmax(a, lo), hi)


def wrap_pi(a):
    """Wrap an angle to (-pi, pi] (atan2 of its sine and cosine)."""
    return ca.atan2(ca.sin(a), ca.cos(a))


def quat_to_rot(q):
    """Rotation matrix (body -> earth) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quat_to_euler(q):
    """ZYX Euler angles (phi, theta, psi) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    phi = ca.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = ca.asin(clamp(2 * (w * y - z * x), -1, 1))
    psi = ca.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return ca.vertcat(phi, theta, psi)


def euler_to_rot(e):
    """``R = Rz(psi) Ry(theta) Rx(phi)`` for e = (phi, theta, psi)."""
    cf, sf = ca.cos(e[0]), ca.sin(e[0])
    ct, st = ca.cos(e[1]), ca.sin(e[1])
    cp, sp = ca.cos(e[2]), ca.sin(e[2])
    return ca.vertcat(
        ca.horzcat(cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
        ca.horzcat(sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
        ca.horzcat(-st, ct * sf, ct * cf),
    )


def euler_rate_matrix(e):
    """W(Theta) with body rates ``w = W Thetad`` (design page section 4)."""
    cf, sf = ca.cos(e[0]), ca.sin(e[0])
    ct, st = ca.cos(e[1]), ca.sin(e[1])
    return ca.vertcat(
        ca.horzcat(1, 0, -st),
        ca.horzcat(0, cf, sf * ct),
        ca.horzcat(0, -sf, cf * ct),
    )


def euler_rates_from_body(e, w, cos_theta_min=1e-3):
    """``Thetad = W^-1 w``; cos(theta) is kept away from 0 (gimbal lock)."""
    cf, sf = ca.cos(e[0]), ca.sin(e[0])
    ct = ca.cos(e[1])
    ct = ca.if_else(ca.fabs(ct) < cos_theta_min, ca.if_else(ct >= 0, cos_theta_min, -cos_theta_min), ct)
    tt = ca.sin(e[1]) / ct
    return ca.vertcat(
        w[0] + sf * tt * w[1] + cf * tt * w[2],
        cf * w[1] - sf * w[2],
        (sf * w[1] + cf * w[2]) / ct,
    )


def euler_rate_matrix_dot(e, ed):
    """Time derivative of W(Theta) along Thetad = ed."""
    cf, sf = ca.cos(e[0]), ca.sin(e[0])
    ct, st = ca.cos(e[1]), ca.sin(e[1])
    fd, td = ed[0], ed[1]
    return ca.vertcat(
        ca.horzcat(0, 0, -ct * td),
        ca.horzcat(0, -sf * fd, cf * ct * fd - sf * st * td),
        ca.horzcat(0, -cf * fd, -sf * ct * fd - cf * st * td),
    )


def quat_mul(a, b):
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    return ca.vertcat(
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def lowpass_alpha(period_s, tau_s):
    """One-pole discrete low-pass weight; tau = 0 means no filtering (alpha 1)."""
    return period_s / (tau_s + period_s)
