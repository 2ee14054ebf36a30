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
largest is not used to desaturate (PX4: 0.2 of the normalised matrix). A move when every motor is inside
its range has a zero gain and is skipped. ``clip`` clips the pseudo-inverse's thrusts. ``saturated`` is 1
whenever the motors differ from the plain pseudo-inverse, which is where its thrusts do not fit.

A lost motor (``ok``: each motor's health as the failure detector reports it, 1 running, 0 lost) is taken
out as PX4's allocator takes it out: its column of B is zeroed and the pseudo-inverse of what remains
steers the others, the lost one commanded 0. Where the remaining rotors cannot hold all four axes (a quad),
the yaw row goes: thrust, roll and pitch from the remaining motors, no yaw. With a motor lost the order of
the desaturation changes too: yaw gives way first, then thrust (down only), then roll and pitch. For one
lost motor the inverse is of parameters only (one per motor, computed once); for two or more it is that of
the running rotors' columns, computed in the tick (:func:`_without_all`).

Cost on the target: the sequences are written as selections (``if_else``) so that the generated C
(codegen/cemit.py) computes a branch only where it is the answer: a tick whose pseudo-inverse fits runs
neither desaturation, a tick with every motor running never the lost-motor inverse.
"""
from __future__ import annotations

import casadi as ca

from mbd.models.math3d import clamp

MIXERS = ("clip", "priorities")
MIXER_CLIP, MIXER_PRIORITIES = range(2)
YAW_MARGIN = 0.15        # PX4: share of the motor range yaw may use above the maximum before thrust is lowered
WEAK_SHARE = 0.2         # PX4: entries below this share of the column's largest do not desaturate
RANK_SHARE = 1e-9        # two or more lost: B B^T of the running rotors singular below this share of the whole's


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


def _without_all(B, ok):
    """The inverse that steers the running motors only, for two or more lost: of the reported health, so
    computed in the tick (only then: codegen/cemit.py). Where the running rotors no longer span yaw (their
    B B^T singular against the whole airframe's), the yaw column goes, as for one motor (:func:`keeps_yaw`);
    where they span neither roll nor pitch with it either (a quad on two rotors), they share the thrust."""
    n = B.shape[1]
    Bk = B @ ca.diag(ok >= 0.5)
    spans = [ca.fabs(ca.det(Bk[:r, :] @ Bk[:r, :].T)) > RANK_SHARE * ca.fabs(ca.det(B[:r, :] @ B[:r, :].T))
             for r in (4, 3)]
    no_yaw = ca.horzcat(pseudo_inverse(Bk[0:3, :]), ca.DM.zeros(n, 1))
    thrust_only = ca.horzcat((ok >= 0.5) / ca.fmax(ca.sum1(ok >= 0.5), 1), ca.DM.zeros(n, 3))
    return ca.if_else(spans[0], pseudo_inverse(Bk), ca.if_else(spans[1], no_yaw, thrust_only))


def inverse(B, ok=None, yaw_kept=None):
    """The pseudo-inverse for the motors that run: all of them; one lost (``ok``), the inverse without it (a
    sum over the motors of the inverse without it, weighted 1 for the lost one, 0 for the others: parameters
    only); two or more lost, the inverse of the running ones (:func:`_without_all`)."""
    M = pseudo_inverse(B)
    if ok is None:
        return M
    running = 1
    M_lost = 0
    for k in range(B.shape[1]):
        first = ca.logic_and(running, ok[k] < 0.5)
        M_lost = M_lost + ca.if_else(first, _without(B, k, yaw_kept[k]), ca.DM.zeros(M.shape))
        running = ca.logic_and(running, ok[k] >= 0.5)
    M_lost = ca.if_else(ca.sum1(ok < 0.5) >= 2, _without_all(B, ok), M_lost)
    return ca.if_else(running, M, M_lost)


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


def _desaturate(u, d, lo, hi, lower_only=False):
    """PX4's desaturateActuators along ``d``; ``lower_only``: only moves against ``d`` (thrust: down only).
    Where every motor is inside [lo, hi] PX4's gains are zero: the step is skipped (and its operations
    with it in the generated C, codegen/cemit.py), the motors' values kept as they are."""
    g = _gain(u, d, lo, hi)
    go = g <= 0 if lower_only else 1
    u1 = u + ca.if_else(go, g, 0) * d
    moved = u1 + ca.if_else(go, 0.5 * _gain(u1, d, lo, hi), 0) * d
    outside = ca.sum1(ca.logic_or(u < lo, u > hi)) > 0
    return ca.if_else(outside, moved, u)


def _mix(M, T, tau, lo, hi, mode, lost: bool):
    """PX4's sequence on the inverse ``M`` (N x 4): the pseudo-inverse's thrusts and the desaturated ones.
    All motors running: thrust (down only), roll, pitch, then yaw with its margin, thrust again. A motor lost
    (``lost``): yaw gives way first (the others may hold yaw only with no room, a hexa X), then thrust (down
    only), then roll and pitch. Returns the motors' thrusts in ``mode`` and whether they differ from the
    pseudo-inverse's."""
    dT, dR, dP, dY = M[:, 0], M[:, 1], M[:, 2], M[:, 3]
    u0 = dT * T + dR * tau[0] + dP * tau[1]
    u_plain = u0 + dY * tau[2]                       # the pseudo-inverse
    if lost:
        u = _desaturate(u_plain, dY, lo, hi)
        u = _desaturate(u, dT, lo, hi, lower_only=True)
        u = _desaturate(u, dR, lo, hi)
        u = _desaturate(u, dP, lo, hi)
    else:
        u = _desaturate(u0, dT, lo, hi, lower_only=True)
        u = _desaturate(u, dR, lo, hi)
        u = _desaturate(u, dP, lo, hi)
        u = u + dY * tau[2]
        u = _desaturate(u, dY, lo, hi + YAW_MARGIN * (hi - lo))
        u = _desaturate(u, dT, lo, hi, lower_only=True)
    # where the pseudo-inverse fits, it is the answer (PX4's sequence mixes yaw last, and could cut roll or
    # pitch where yaw would have made room)
    fits = ca.mmin(ca.fmin(u_plain - lo, hi - u_plain)) >= 0
    F_prio = ca.if_else(fits, u_plain, clamp(u, lo, hi))
    F = ca.if_else(mode == MIXER_CLIP, clamp(u_plain, lo, hi), F_prio)
    return F, ca.logic_not(fits)       # in either mode the motors differ from u_plain exactly where it does not fit


def allocate(T, tau, B, F_max, mode=MIXER_PRIORITIES, ok=None, yaw_kept=None):
    """Motor thrusts (N), achievable torques (3) and a saturation flag.

    T: collective thrust [N]; tau: body torques (roll, pitch, yaw) [N m]; B: the effectiveness matrix of
    the nominal geometry (4 x N); F_max: each motor's limit [N] (a number or N of them);
    mode: MIXER_PRIORITIES (PX4's sequential desaturation, default) or MIXER_CLIP (plain clipping);
    ok: each motor's reported health (None: all run); yaw_kept: per motor, whether the others hold yaw
    without it (:func:`keeps_yaw` of the nominal airframe's numbers).

    All motors running, the inverse is of parameters only (computed once, as are the reciprocals of the
    desaturation); a motor lost, the other sequence runs on the inverse without it. Each is computed only
    where it is the answer (the generated C tests which, codegen/cemit.py).
    """
    n = B.shape[1]
    hi = F_max * ca.DM.ones(n) if ca.SX(F_max).numel() == 1 else ca.vertcat(F_max)
    lo = ca.DM.zeros(n)
    F, saturated = _mix(pseudo_inverse(B), T, tau, lo, hi, mode, lost=False)
    if ok is not None:
        lost = ca.sum1(ok < 0.5) > 0
        # a lost motor: commanded 0
        F_lost, sat_lost = _mix(inverse(B, ok, yaw_kept), T, tau, lo, hi * (ok >= 0.5), mode, lost=True)
        F = ca.if_else(lost, F_lost, F)
        saturated = ca.if_else(lost, sat_lost, saturated)
    return F, B[1:4, :] @ F, saturated
