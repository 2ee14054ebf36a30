"""Motor mixer with PX4-like priorities (design page section 4a).

Roll and pitch come first: the collective is lowered if a motor would exceed
F_max, roll/pitch are scaled down only if they cannot fit at all; yaw gets
only the headroom that is left; a final clip keeps every motor in [0, F_max].
"""
from __future__ import annotations

import casadi as ca
from mbd.models.math3d import clamp
from mbd.models.vehicle import MOTOR_SIGNS, motor_torques


def _scale_to_fit(base, add, lo, hi):
    """Largest k in [0, 1] with lo <= base_i + k add_i <= hi for all motors."""
    k = 1
    for b, d in zip(base, add):
        room_up = (hi - b) / ca.fmax(d, 1e-12)
        room_dn = (b - lo) / ca.fmax(-d, 1e-12)
        k_i = ca.if_else(d > 1e-12, room_up, ca.if_else(d < -1e-12, room_dn, 1))
        k = ca.fmin(k, k_i)
    return clamp(k, 0, 1)


MIXERS = ("clip", "priorities")
MIXER_CLIP, MIXER_PRIORITIES = range(2)


def mix(T, tau, F_max, a, c_tau, mode=MIXER_PRIORITIES):
    """Motor thrusts (4), achievable torques (3) and a saturation flag.

    T: collective thrust [N]; tau: body torques (roll, pitch, yaw) [N m];
    a: roll/pitch moment arm [m]; c_tau: yaw torque per thrust [m];
    mode: MIXER_PRIORITIES (PX4-like, default) or MIXER_CLIP (plain clipping).
    """
    rp = [sx * tau[0] / (4 * a) + sy * tau[1] / (4 * a) for sx, sy, _ in MOTOR_SIGNS]
    yaw = [sz * tau[2] / (4 * c_tau) for _, _, sz in MOTOR_SIGNS]
    rp0 = rp
    c = clamp(T / 4, 0, F_max)
    rp_hi = ca.fmax(ca.fmax(rp[0], rp[1]), ca.fmax(rp[2], rp[3]))
    rp_lo = ca.fmin(ca.fmin(rp[0], rp[1]), ca.fmin(rp[2], rp[3]))
    # roll/pitch wider than the motor range: shrink them (rare, huge torques)
    k_range = ca.fmin(1, F_max / ca.fmax(rp_hi - rp_lo, 1e-12))
    rp = [k_range * r for r in rp]
    rp_hi, rp_lo = k_range * rp_hi, k_range * rp_lo
    # lower the collective so that no motor exceeds F_max
    c = ca.fmin(c, F_max - rp_hi)
    # a motor below zero: scale roll/pitch down toward the collective
    k_low = _scale_to_fit([c] * 4, rp, 0, F_max)
    rp = [k_low * r for r in rp]
    base = [c + r for r in rp]
    k_yaw = _scale_to_fit(base, yaw, 0, F_max)
    F_prio = ca.vertcat(*[clamp(b + k_yaw * y, 0, F_max) for b, y in zip(base, yaw)])
    sat_prio = ca.logic_or(ca.logic_or(k_range < 1, k_low < 1), ca.logic_or(k_yaw < 1, T / 4 > c + 1e-9))
    F_plain = ca.vertcat(*[T / 4 + r + y for r, y in zip(rp0, yaw)])
    F_clip = clamp(F_plain, 0, F_max)
    sat_clip = ca.sum1(F_clip != F_plain) > 0
    F = ca.if_else(mode == MIXER_CLIP, F_clip, F_prio)
    saturated = ca.if_else(mode == MIXER_CLIP, sat_clip, sat_prio)
    return F, motor_torques(F, a, c_tau), saturated
