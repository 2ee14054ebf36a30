"""Motor mixer with PX4-like priorities (design page section 4a).

Roll and pitch come first: the collective is lowered if a motor would exceed
F_max, roll/pitch are scaled down only if they cannot fit at all; yaw gets
only the headroom that is left; a final clip keeps every motor in [0, F_max].
"""
from __future__ import annotations

import casadi as ca

from mbd.models.math3d import clamp
from mbd.models.vehicle import MOTOR_SIGNS, motor_torques

MIXERS = ("clip", "priorities")
MIXER_CLIP, MIXER_PRIORITIES = range(2)
# the X frame: motor i pushes roll and pitch with signs (sx, sy), and yaw with sx * sy
assert all(sz == sx * sy for sx, sy, sz in MOTOR_SIGNS) and len({(sx, sy) for sx, sy, _ in MOTOR_SIGNS}) == 4
TINY = 1e-12


def mix(T, tau, F_max, a, c_tau, mode=MIXER_PRIORITIES):
    """Motor thrusts (4), achievable torques (3) and a saturation flag.

    T: collective thrust [N]; tau: body torques (roll, pitch, yaw) [N m];
    a: roll/pitch moment arm [m]; c_tau: yaw torque per thrust [m];
    mode: MIXER_PRIORITIES (PX4-like, default) or MIXER_CLIP (plain clipping).

    Written for the X frame, where motor i gets ``c + sx X + sy Y + sx sy Z``: the roll/pitch
    spread of the motors is ``|X| + |Y|`` either way, and the yaw headroom is the smallest room of
    the two motors each yaw sign pushes up and down, so every priority comes from a few products and
    comparisons instead of a search over the motors.
    """
    X, Y, Z = tau[0] / (4 * a), tau[1] / (4 * a), tau[2] / (4 * c_tau)
    c0 = clamp(T / 4, 0, F_max)
    S = ca.fabs(X) + ca.fabs(Y)                        # the largest roll/pitch part of a motor
    # roll/pitch wider than the motor range: shrink them (rare, huge torques)
    k_range = ca.fmin(1, F_max / ca.fmax(2 * S, TINY))
    # lower the collective so that no motor exceeds F_max; a motor below zero: scale roll/pitch down
    c = ca.fmin(c0, F_max - k_range * S)
    k_low = clamp(c / ca.fmax(k_range * S, TINY), 0, 1)
    kx, ky = k_range * k_low * X, k_range * k_low * Y
    base = [c + sx * kx + sy * ky for sx, sy, _ in MOTOR_SIGNS]
    # yaw in the headroom left: the motors it pushes up need room below F_max, the others above 0
    room_pos = ca.fmin(ca.fmin(F_max - base[0], F_max - base[2]), ca.fmin(base[1], base[3]))   # Z > 0
    room_neg = ca.fmin(ca.fmin(base[0], base[2]), ca.fmin(F_max - base[1], F_max - base[3]))   # Z < 0
    room = ca.if_else(Z >= 0, room_pos, room_neg)
    k_yaw = clamp(room / ca.fmax(ca.fabs(Z), TINY), 0, 1)
    F_prio = ca.vertcat(*[clamp(b + sz * k_yaw * Z, 0, F_max) for b, (_, _, sz) in zip(base, MOTOR_SIGNS)])
    sat_prio = ca.logic_or(ca.logic_or(k_range < 1, k_low < 1), ca.logic_or(k_yaw < 1, T / 4 > c + 1e-9))
    F_plain = ca.vertcat(*[T / 4 + sx * X + sy * Y + sz * Z for sx, sy, sz in MOTOR_SIGNS])
    F_clip = clamp(F_plain, 0, F_max)
    sat_clip = ca.sum1(F_clip != F_plain) > 0
    F = ca.if_else(mode == MIXER_CLIP, F_clip, F_prio)
    saturated = ca.if_else(mode == MIXER_CLIP, sat_clip, sat_prio)
    return F, motor_torques(F, a, c_tau), saturated
