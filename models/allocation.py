"""Control allocation: motor thrusts for a collective thrust and body torques, on any airframe.

The pseudo-inverse ``M = B^T (B B^T)^-1`` of the effectiveness matrix B (4 x N: thrust, roll, pitch,
yaw per newton of each rotor, mbd.models.airframe) maps a demand to the motors; it depends on
parameters only, so the generated C computes it once (mbd.core.hoist). Its columns are the directions
along which one axis changes and no other.

``priorities`` (the default) is PX4's sequential desaturation with airmode off
(ControlAllocationSequentialDesaturation::mixAirmodeDisabled): roll and pitch over collective thrust over
yaw, in newtons with the motor range [0, F_max]:

1. mix thrust, roll and pitch; move along the thrust column to unsaturate, lowering thrust only;
2. move along the roll column, then along the pitch column (they give up only what cannot fit);
3. add yaw and move along the yaw column with the upper limit raised by 15 % of the range (some yaw
   at full thrust), then lower the thrust again to bring the motors back below F_max;
4. clip every motor to [0, F_max];

and wherever the pseudo-inverse's thrusts are all inside [0, F_max] they are the answer, untouched.

Each move is PX4's ``desaturateActuators``: the gain that brings the worst motor to its limit, then
half the gain that remains; a motor whose entry in the column is weaker than 0.2 of the column's
largest is not used to desaturate (PX4: 0.2 of the normalised matrix). ``clip`` clips the
pseudo-inverse's thrusts. ``saturated`` is 1 whenever the motors differ from the plain pseudo-inverse.

A lost motor (``ok``: each motor's health as the failure detector reports it, 1 running, 0 lost) is taken
out as PX4's allocator takes it out: its column of B is zeroed and the pseudo-inverse of what remains
steers the others, the lost one commanded 0. Where the remaining rotors cannot hold all four axes (a quad),
the yaw row goes: thrust, roll and pitch from the remaining motors, no yaw. With a motor lost the order of
the desaturation changes too: yaw gives way first, then thrust (down only), then roll and pitch. Every such inverse is of
parameters only (one per motor, computed once); the first lost motor chooses which is used.
"""
from __future__ import annotations

import casadi as ca

from mbd.models.math3d import clamp

MIXERS = ("clip", "priorities")
MIXER_CLIP, MIXER_PRIORITIES = range(2)
YAW_MARGIN = 0.15        # PX4: share of the motor range yaw may use above the maximum before thrust is lowered
WEAK_SHARE = 0.2         # PX4: entries below this share of the column's largest do not desaturate


def pseudo_inverse(B):
    """``B^T (B B^T)^-1`` (N x 4) of a full-rank 4 x N effectiveness matrix."""
    return B.T @ ca.inv(B @ B.T)


def keeps_yaw(B_numbers) -> tuple[bool, ...]:
    """For each motor: whether the others can still hover holding all four axes: thrusts F >= t of the others
    with zero torque and unit total thrust, the largest such t (a linear programme) not below zero. A quad
    without one motor cannot (yaw goes); a hexa X of PX4's alternating spins can only with t = 0, the rotor
    opposite the lost one at zero (Du et al., "Controllability analysis for multirotor helicopter rotor
    degradation and failure", JGCD 2015): it keeps yaw, and yaw gives way first whenever roll and pitch need
    that rotor (:func:`allocate`)."""
    import numpy as np
    from scipy.optimize import linprog
    B = np.array(B_numbers, dtype=float)
    n = B.shape[1]
    out = []
    for k in range(n):
        Bk = np.delete(B, k, axis=1)
        m = n - 1
        # variables (F_1 .. F_m, t): maximise t subject to Bk F = (1, 0, 0, 0), t - F_i <= 0
        res = linprog(np.r_[np.zeros(m), -1.0], A_ub=np.c_[-np.eye(m), np.ones(m)], b_ub=np.zeros(m),
                      A_eq=np.c_[Bk, np.zeros(4)], b_eq=[1.0, 0.0, 0.0, 0.0],
                      bounds=[(0, None)] * m + [(None, None)], method="highs")
        out.append(bool(res.status == 0 and -res.fun >= -1e-12))
    return tuple(out)


def _without(B, k: int, yaw: bool):
    """The inverse that steers the motors but ``k``: zero column k; without yaw, zero the yaw column."""
    n = B.shape[1]
    Bk = ca.horzcat(*[B[:, j] if j != k else ca.DM.zeros(4, 1) for j in range(n)])
    if yaw:
        return pseudo_inverse(Bk)
    return ca.horzcat(pseudo_inverse(Bk[0:3, :]), ca.DM.zeros(n, 1))


def inverse(B, ok=None, yaw_kept=None):
    """The pseudo-inverse for the motors that run: all of them, or (``ok``) without the first lost one."""
    M = pseudo_inverse(B)
    if ok is None:
        return M
    for k in reversed(range(B.shape[1])):
        M = ca.if_else(ok[k] < 0.5, _without(B, k, yaw_kept[k]), M)
    return M


def _gain(u, d, lo, hi):
    """PX4's computeDesaturationGain: the move along ``d`` that brings the worst motor to its limit. A motor
    outside [lo, hi] asks for ``(limit - u) / d``; the reciprocals (0 for the motors not used) depend on
    parameters only."""
    big = ca.mmax(ca.fabs(d))
    k_min, k_max = 0, 0
    for i in range(u.shape[0]):
        use = ca.logic_and(ca.fabs(d[i]) >= WEAK_SHARE * big, ca.fabs(d[i]) > 0)
        r = ca.if_else(use, 1 / ca.if_else(use, d[i], 1), 0)
        k = (clamp(u[i], lo[i], hi[i]) - u[i]) * r
        k_min, k_max = ca.fmin(k_min, k), ca.fmax(k_max, k)
    return k_min + k_max


def _desaturate(u, d, lo, hi, lower_only=False, weight=1):
    """PX4's desaturateActuators along ``d``; ``lower_only``: only moves against ``d`` (thrust: down only);
    ``weight`` 0 skips the step (the motors' values unchanged, bit for bit)."""
    g = _gain(u, d, lo, hi)
    go = ca.logic_and(g <= 0, weight) if lower_only else weight
    u = u + ca.if_else(go, g, 0) * d
    g2 = 0.5 * _gain(u, d, lo, hi)
    return u + ca.if_else(go, g2, 0) * d


def allocate(T, tau, B, F_max, mode=MIXER_PRIORITIES, ok=None, yaw_kept=None):
    """Motor thrusts (N), achievable torques (3) and a saturation flag.

    T: collective thrust [N]; tau: body torques (roll, pitch, yaw) [N m]; B: the effectiveness matrix of
    the nominal geometry (4 x N); F_max: each motor's limit [N] (a number or N of them);
    mode: MIXER_PRIORITIES (PX4's sequential desaturation, default) or MIXER_CLIP (plain clipping);
    ok: each motor's reported health (None: all run); yaw_kept: per motor, whether the others hold yaw
    without it (:func:`keeps_yaw` of the nominal airframe's numbers).
    """
    n = B.shape[1]
    M = inverse(B, ok, yaw_kept)
    hi = F_max * ca.DM.ones(n) if ca.SX(F_max).numel() == 1 else ca.vertcat(F_max)
    if ok is not None:
        hi = hi * (ok >= 0.5)                        # a lost motor: commanded 0
    lo = ca.DM.zeros(n)
    dT, dR, dP, dY = M[:, 0], M[:, 1], M[:, 2], M[:, 3]
    u0 = dT * T + dR * tau[0] + dP * tau[1]
    u_plain = u0 + dY * tau[2]                       # the pseudo-inverse
    if ok is None:
        u = _desaturate(u0, dT, lo, hi, lower_only=True)
        u = _desaturate(u, dR, lo, hi)
        u = _desaturate(u, dP, lo, hi)
        u = u + dY * tau[2]
        u = _desaturate(u, dY, lo, hi + YAW_MARGIN * (hi - lo))
        u = _desaturate(u, dT, lo, hi, lower_only=True)
    else:
        # one sequence for both cases (each step weighted by whether it belongs): all running, PX4's order
        # above; a motor lost, yaw gives way first (the others may hold yaw only with no room, a hexa X),
        # then thrust (down only), then roll and pitch. A weight of 0 leaves the motors' bits as they are.
        lost = ca.sum1(ok < 0.5) > 0
        u = u0 + lost * (dY * tau[2])
        u = _desaturate(u, dY, lo, hi, weight=lost)
        u = _desaturate(u, dT, lo, hi, lower_only=True)
        u = _desaturate(u, dR, lo, hi)
        u = _desaturate(u, dP, lo, hi)
        u = u + (1 - lost) * (dY * tau[2])
        u = _desaturate(u, dY, lo, hi + YAW_MARGIN * (hi - lo), weight=1 - lost)
        u = _desaturate(u, dT, lo, hi, lower_only=True, weight=1 - lost)
    # where the pseudo-inverse fits, it is the answer (PX4's sequence mixes yaw last, and could cut roll or
    # pitch where yaw would have made room)
    fits = ca.logic_and(ca.mmin(u_plain - lo) >= 0, ca.mmin(hi - u_plain) >= 0)
    F_prio = ca.if_else(fits, u_plain, clamp(u, lo, hi))
    F_clip = clamp(u_plain, lo, hi)
    F = ca.if_else(mode == MIXER_CLIP, F_clip, F_prio)
    saturated = ca.sum1(F != u_plain) > 0
    return F, B[1:4, :] @ F, saturated
