"""Symbolic math shared by plant and controllers (SI units, z up, ZYX Euler).

Euler angles: roll phi, pitch theta, yaw psi; ``R = Rz(psi) Ry(theta) Rx(phi)``
maps body to earth. Quaternions are Hamilton, scalar first ``(w, x, y, z)``.
"""
from __future__ import annotations

import math

import casadi as ca


def clamp(a, lo, hi):
    return ca.fmin(ca.fmax(a, lo), hi)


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


def quat_rotate(q, v):
    """``R(q) v`` for a unit quaternion without forming R: ``v + w t + q_v x t`` with ``t = 2 q_v x v``."""
    qv = ca.vertcat(q[1], q[2], q[3])
    t = 2 * ca.cross(qv, v)
    return v + q[0] * t + ca.cross(qv, t)


def quat_yaw(q):
    """ZYX yaw of a unit quaternion (the paper-literal mapping's measured yaw)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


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


def euler_trig(e):
    """``(sin phi, cos phi, sin theta, cos theta)`` of Euler angles e (the arguments of the W helpers)."""
    return ca.sin(e[0]), ca.cos(e[0]), ca.sin(e[1]), ca.cos(e[1])


def euler_rate_matrix(trig):
    """W(Theta) with body rates ``w = W Thetad`` (design page section 4); ``trig`` from euler_trig or
    quat_euler_trig."""
    sf, cf, st, ct = trig
    return ca.vertcat(
        ca.horzcat(1, 0, -st),
        ca.horzcat(0, cf, sf * ct),
        ca.horzcat(0, -sf, cf * ct),
    )


def euler_rates_from_body(trig, w, cos_theta_min=1e-3):
    """``Thetad = W^-1 w``; cos(theta) is kept away from 0 (gimbal lock)."""
    sf, cf, st, ct = trig
    ct = ca.if_else(ca.fabs(ct) < cos_theta_min, ca.if_else(ct >= 0, cos_theta_min, -cos_theta_min), ct)
    tt = st / ct
    return ca.vertcat(
        w[0] + sf * tt * w[1] + cf * tt * w[2],
        cf * w[1] - sf * w[2],
        (sf * w[1] + cf * w[2]) / ct,
    )


def euler_rate_matrix_dot(trig, ed):
    """Time derivative of W(Theta) along Thetad = ed."""
    sf, cf, st, ct = trig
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


def sig_pow(a, r):
    """``sig(a)^r`` as ``exp(r log|a|)`` with the sign of a: one log and one exp instead of a power.

    newlib's float ``powf`` costs about 250 instructions on a Cortex-M4F, ``expf`` + ``logf``
    about 170, and the sign is copied (a bit operation) rather than multiplied; ``exp(-inf) = 0``
    makes it exactly 0 at ``a = 0`` (r > 0). Rounding differs from ``pow`` by a few ulp.
    """
    return ca.copysign(ca.exp(r * ca.log(ca.fabs(a))), a)


def abs_pow_pair(a, r):
    """``(|a|^r, |a|^(2 - r))`` for 1 < r < 2 from one log and one exp: the second is ``a^2 / |a|^r``.

    Where ``|a|^r`` is 0 (a = 0, or ``|a|`` so small that the power underflows: below about 1e-19 in
    float) the second is set to 0 instead of 0/0; the true value there is ``|a|^(2 - r)`` of a
    vanishing error, and the law's term with it is discontinuous at 0 anyway."""
    p = ca.exp(r * ca.log(ca.fabs(a)))
    return p, ca.if_else(p > 0, (a * a) / p, 0)


def wrap_angle(a):
    """Wrap to (-pi, pi] by whole turns, with comparisons instead of ``atan2(sin a, cos a)`` (about
    120 instructions less on the target): two steps cover |a| < 5 pi, more than the difference of two
    angles inside the inputs' valid range of +-7 rad."""
    two_pi = 2 * math.pi
    for _ in range(2):
        a = a - two_pi * (a > math.pi) + two_pi * (a <= -math.pi)
    return a


def quat_euler_trig(q, cos_min=1e-6):
    """``(sin phi, cos phi, sin theta, cos theta)`` of the ZYX angles of a unit quaternion, without a
    trigonometric call: ``sin theta = 2 (w y - z x)``, ``(sin phi, cos phi) cos theta`` are the last
    row of R, normalised (``cos theta`` kept above ``cos_min`` at the gimbal lock)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    st = clamp(2 * (w * y - z * x), -1, 1)
    a = 2 * (w * x + y * z)          # sin(phi) cos(theta)
    b = 1 - 2 * (x * x + y * y)      # cos(phi) cos(theta)
    ct = ca.fmax(ca.sqrt(a * a + b * b), cos_min)
    return a / ct, b / ct, st, ct


def quat_normalised(q, n_min=1e-6):
    """``q / |q|`` (a measured quaternion may be off unit length; its norm kept above ``n_min``)."""
    return q / ca.fmax(ca.norm_2(q), n_min)


def quat_from_euler(e):
    """Unit quaternion of ZYX Euler angles e = (phi, theta, psi): q = qz(psi) qy(theta) qx(phi)."""
    cf, sf = ca.cos(e[0] / 2), ca.sin(e[0] / 2)
    ct, st = ca.cos(e[1] / 2), ca.sin(e[1] / 2)
    cp, sp = ca.cos(e[2] / 2), ca.sin(e[2] / 2)
    return ca.vertcat(cf * ct * cp + sf * st * sp, sf * ct * cp - cf * st * sp,
                      cf * st * cp + sf * ct * sp, cf * ct * sp - sf * st * cp)


def quat_conj(q):
    """The inverse of a unit quaternion."""
    return ca.vertcat(q[0], -q[1], -q[2], -q[3])


def quat_canonical(q):
    """``q`` or ``-q``, whichever has ``w >= 0``: the same rotation, the shorter way round."""
    return ca.if_else(q[0] >= 0, 1, -1) * q


def rotation_vector(q, n_min=1e-30):
    """The rotation vector (axis times angle, |.| <= pi) of a unit quaternion, taken the short way:
    ``2 atan2(|q_v|, |w|) q_v / |q_v|`` with the sign of ``w`` (one ``atan2`` in all). No branch near the
    identity: ``atan2(n, w) / n`` is accurate down to the smallest normal ``n`` (it is ``1 / w`` to first
    order), and ``n_min`` (a normal float) only keeps ``n = 0`` from dividing by zero, where ``q_v = 0``."""
    qc = quat_canonical(q)
    v = ca.vertcat(qc[1], qc[2], qc[3])
    n = ca.norm_2(v)
    return (2 * ca.atan2(n, qc[0]) / ca.fmax(n, n_min)) * v


def shortest_rotation(a, b, eps=1e-6):
    """The unit quaternion turning unit vector ``a`` onto unit vector ``b`` about ``a x b`` (the shorter
    way), and whether it is defined: it is not for ``b = -a`` (``1 + a.b < eps``)."""
    c = ca.cross(a, b)
    w = 1 + ca.dot(a, b)
    n = ca.sqrt(w * w + ca.dot(c, c))
    return ca.vertcat(w, c) / ca.fmax(n, eps), w > eps


def reduced_attitude_setpoint(q, q_d, yaw_w):
    """PX4's attitude set-point with roll/pitch priority (``AttitudeControl::update``).

    First the reduced set-point: the rotation (in earth axes) that turns the measured thrust axis
    ``R(q) e3`` onto the set-point's ``R(q_d) e3`` by the shortest way, applied to ``q``; then the yaw
    that remains between it and ``q_d`` (a rotation about the set-point thrust axis), scaled by
    ``yaw_w`` in [0, 1]: with 1 the full ``q_d``, with 0 only the thrust axis is controlled. When the
    two thrust axes are opposite the reduced rotation is undefined and ``q_d`` is taken whole.
    """
    e3 = ca.DM([0, 0, 1])
    q_red, ok = shortest_rotation(quat_rotate(q, e3), quat_rotate(q_d, e3))
    q_red = ca.if_else(ok, quat_mul(q_red, q), q_d)
    q_mix = quat_canonical(quat_mul(quat_conj(q_red), q_d))     # about e3 of q_red
    half = yaw_w * ca.atan2(q_mix[3], q_mix[0])                  # half the remaining yaw angle, weighted
    return quat_mul(q_red, ca.vertcat(ca.cos(half), 0, 0, ca.sin(half)))
