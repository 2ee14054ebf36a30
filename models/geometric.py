"""Geometric attitude control on SO(3) (Lee, Leok and McClamroch, "Geometric tracking control of a
quadrotor UAV on SE(3)", IEEE CDC 2010), paired with the PX4-style PID position loop: the example law
that `mbd init` copies into a new project (this file and params/gains_geometric.toml).

The attitude loop (400 Hz) reads the attitude set-point of the contract as a rotation matrix R_d (of
``sp_q_*``) and the measured attitude R (of ``meas_q_*``); it never forms an Euler angle:

    e_R = 1/2 vee(R_d^T R - R^T R_d)           attitude error, body axes (Lee's Eq. 10)
    e_W = W - R^T R_d W_d                      rate error; W_d = 0 here (the set-point's rate is not fed forward)
    M   = J (-k_R e_R - k_W e_W) + W x (J W)   body torque (Lee's Eq. 16 without the feed-forward terms;
                                               the gains per unit inertia, so they are angular accelerations)

with J the nominal inertia and separate gains for roll/pitch and yaw; then the PX4-like priority mixer
(mbd.models.mixer). The position loop, its gains and its set-point mapping are the PID baseline's
(mbd.models.pid). The law registers itself through ``LAWS`` (mbd.models.controllers): a project names
this file in its ``[tool.mbd] models``. Its gains (params/gains_geometric.toml) come from `mbd tune`.
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca

from mbd.core.blocks import DiscreteBlock, Signal, Symbols, pack, vec3
from mbd.core.params import gain, switch
from mbd.models.common import (MEAS_ATT_QUAT, allocate_nominal, counter_state, motor_commands, motor_health, nominal,
                               nominal_geometry)
from mbd.models.controllers import Law
from mbd.models.math3d import quat_normalised, quat_to_rot
from mbd.models.allocation import MIXERS
from mbd.models.pid import pid_position

PERIOD_S = 0.0025
HERE = Path(__file__).resolve().parent

# the contract's set-point: the attitude as a quaternion and the collective thrust, nothing else
SETPOINT_IN = ((Signal("sp_thrust", "N", "collective thrust set-point"),
                Signal("sp_q_w", "1", "attitude set-point quaternion, scalar"))
               + vec3("sp_q", "1", "attitude set-point quaternion, vector"))
PARAMS = (
    gain("kR_rp", "1/s^2", 0.0, 5000.0, "attitude gain per unit inertia, roll and pitch (Lee's k_R / J)",
         (20.0, 800.0, "log")),
    gain("kR_y", "1/s^2", 0.0, 5000.0, "attitude gain per unit inertia, yaw", (2.0, 200.0, "log")),
    gain("kW_rp", "1/s", 0.0, 500.0, "rate gain per unit inertia, roll and pitch (Lee's k_Omega / J)",
         (2.0, 80.0, "log")),
    gain("kW_y", "1/s", 0.0, 500.0, "rate gain per unit inertia, yaw", (0.5, 40.0, "log")),
) + nominal("Jxx", "Jyy", "Jzz") + (
    switch("mixer", MIXERS, "priorities", "allocation: plain clipping or PX4's sequential desaturation"),
) + nominal("F_max")
STATES = (counter_state(),)


def outputs():
    return (motor_commands() + vec3("e_R", "rad", "attitude error vee(R_d^T R - R^T R_d) / 2, body axes")
            + vec3("tau", "N*m", "achievable torque after the allocation") + (Signal("mix_sat", "1", "allocation saturated"),))


def vee(S):
    """The vector of a skew-symmetric 3x3 matrix (hat^-1)."""
    return ca.vertcat(S[2, 1], S[0, 2], S[1, 0])


def geometric_attitude() -> DiscreteBlock:
    OUTPUTS = outputs()
    X, U, P = Symbols("x", STATES), Symbols("u", SETPOINT_IN + MEAS_ATT_QUAT + motor_health()), \
        Symbols("p", PARAMS + nominal_geometry())
    R = quat_to_rot(quat_normalised(U.v("meas_q_w", "meas_q_x", "meas_q_y", "meas_q_z")))
    Rd = quat_to_rot(quat_normalised(U.v("sp_q_w", "sp_q_x", "sp_q_y", "sp_q_z")))
    W = U.v("meas_gyro_x", "meas_gyro_y", "meas_gyro_z")
    e_R = 0.5 * vee(Rd.T @ R - R.T @ Rd)
    kR = ca.vertcat(P["kR_rp"], P["kR_rp"], P["kR_y"])
    kW = ca.vertcat(P["kW_rp"], P["kW_rp"], P["kW_y"])
    J = ca.vertcat(P["Jxx"], P["Jyy"], P["Jzz"])
    M = J * (-kR * e_R - kW * W) + ca.cross(W, J * W)
    F_cmd, tau_ach, sat = allocate_nominal(U["sp_thrust"], M, P, U, P["mixer"])
    x_next = pack(STATES, {"k": X["k"] + 1}, "geo_att states")
    y = pack(OUTPUTS, {**{s.name: F_cmd[i] for i, s in enumerate(OUTPUTS[:F_cmd.shape[0]])},
                       "e_R_x": e_R[0], "e_R_y": e_R[1], "e_R_z": e_R[2],
                       "tau_x": tau_ach[0], "tau_y": tau_ach[1], "tau_z": tau_ach[2], "mix_sat": sat},
             "geo_att outputs")
    step = ca.Function("geo_att_step", [X.vec, U.vec, P.vec], [x_next, y], ["x", "u", "p"], ["x_next", "y"])
    return DiscreteBlock("geo_att", U.table, OUTPUTS, STATES, P.table,
                         "geometric attitude control on SO(3) (Lee, Leok, McClamroch 2010)",
                         period_s=PERIOD_S, step=step)


LAWS = (
    Law("geometric", "PID position + geometric SO(3) attitude (Lee 2010)", (pid_position, geometric_attitude),
        HERE / "params" / "gains_geometric.toml", short="GEO",
        sections=(("pid_pos", "the PID baseline's position loop (mbd.models.pid)"),
                  ("geo_att", "Lee, Leok, McClamroch 2010: attitude error on SO(3), Eqs. 10-11, 16")),
        design_map=(("geometric attitude on SO(3) (Lee et al. 2010)", "`models/geometric.py`",
                     "`geometric/geometric*_math.c`: `*_geo_att_step`"),)),
)
