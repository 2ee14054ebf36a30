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
4. clip every motor to [0, F_max].

Each move is PX4's ``desaturateActuators``: the gain that brings the worst motor to its limit, then
half the gain that remains; a motor whose entry in the column is weaker than 0.2 of the column's
largest is not used to desaturate (PX4: 0.2 of the normalised matrix). ``clip`` clips the
pseudo-inverse's thrusts. ``saturated`` is 1 whenever the motors differ from the plain pseudo-inverse.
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


def _gain(u, d, lo, hi):
    """PX4's computeDesaturationGain: the move along ``d`` that brings the worst motor to its limit."""
    big = ca.mmax(ca.fabs(d))
    k_min, k_max = 0, 0
    for i in range(u.shape[0]):
        use = ca.fabs(d[i]) >= WEAK_SHARE * big
        d_safe = ca.if_else(use, d[i], 1)
        k_lo = ca.if_else(ca.logic_and(use, u[i] < lo[i]), (lo[i] - u[i]) / d_safe, 0)
        k_hi = ca.if_else(ca.logic_and(use, u[i] > hi[i]), (hi[i] - u[i]) / d_safe, 0)
        k_min = ca.fmin(ca.fmin(k_min, k_lo), k_hi)
        k_max = ca.fmax(ca.fmax(k_max, k_lo), k_hi)
    return k_min + k_max


def _desaturate(u, d, lo, hi, lower_only=False):
    """PX4's desaturateActuators along ``d``; ``lower_only``: only moves against ``d`` (thrust: down only)."""
    g = _gain(u, d, lo, hi)
    go = g <= 0 if lower_only else 1
    u = u + ca.if_else(go, g, 0) * d
    g2 = 0.5 * _gain(u, d, lo, hi)
    return u + ca.if_else(go, g2, 0) * d


def allocate(T, tau, B, F_max, mode=MIXER_PRIORITIES):
    """Motor thrusts (N), achievable torques (3) and a saturation flag.

    T: collective thrust [N]; tau: body torques (roll, pitch, yaw) [N m]; B: the effectiveness matrix of
    the nominal geometry (4 x N); F_max: each motor's limit [N] (a number or N of them);
    mode: MIXER_PRIORITIES (PX4's sequential desaturation, default) or MIXER_CLIP (plain clipping).
    """
    n = B.shape[1]
    M = pseudo_inverse(B)
    hi = F_max * ca.DM.ones(n) if ca.SX(F_max).numel() == 1 else ca.vertcat(F_max)
    lo = ca.DM.zeros(n)
    dT, dR, dP, dY = M[:, 0], M[:, 1], M[:, 2], M[:, 3]
    u0 = dT * T + dR * tau[0] + dP * tau[1]
    u_plain = u0 + dY * tau[2]                       # the pseudo-inverse
    u = _desaturate(u0, dT, lo, hi, lower_only=True)
    u = _desaturate(u, dR, lo, hi)
    u = _desaturate(u, dP, lo, hi)
    u = u + dY * tau[2]
    u = _desaturate(u, dY, lo, hi + YAW_MARGIN * (hi - lo))
    u = _desaturate(u, dT, lo, hi, lower_only=True)
    F_prio = clamp(u, lo, hi)
    F_clip = clamp(u_plain, lo, hi)
    F = ca.if_else(mode == MIXER_CLIP, F_clip, F_prio)
    saturated = ca.sum1(F != u_plain) > 0
    return F, B[1:4, :] @ F, saturated
