"""Views of a flight's logged signals that every reader takes the same way: metrics, plots, ULog, the PIL.

A law outputs its attitude set-point as a quaternion (the registry's contract, mbd.models.controllers);
where a reader needs Euler angles of it, they are the law's own ``sp_phi``, ``sp_theta``, ``sp_psi`` when it
outputs all three, else the ZYX angles of ``sp_q_*``. ``log`` is anything with ``log[name]`` (a column)
and ``log.has(name)``: a SimResult, a chunk of rows.
"""
from __future__ import annotations

import numpy as np

from mbd.core import libm
from mbd.models.controllers import motor_commands as motor_command_names

SETPOINT_EULER = ("sp_phi", "sp_theta", "sp_psi")
SETPOINT_QUAT = ("sp_q_w", "sp_q_x", "sp_q_y", "sp_q_z")


def quat_euler(w, x, y, z) -> np.ndarray:
    """(n, 3) ZYX roll, pitch, yaw [rad] of unit quaternions (w first, body -> earth)."""
    phi = libm.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = libm.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    psi = libm.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([phi, theta, psi])


def true_euler(log) -> np.ndarray:
    """(n, 3) true roll, pitch, yaw [rad] from the logged plant state."""
    if log.has("q_w"):
        return quat_euler(*(log[f"q_{c}"] for c in "wxyz"))
    return np.column_stack([log["phi"], log["theta"], libm.wrap(log["psi"])])


def setpoint_quaternion(log) -> np.ndarray:
    """(n, 4) the attitude set-point, unit quaternions w first (normalised as the laws normalise it)."""
    q = np.column_stack([log[n] for n in SETPOINT_QUAT])
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def setpoint_euler(log) -> np.ndarray:
    """(n, 3) the attitude set-point as ZYX angles [rad]: the law's own when it outputs them, else of its
    quaternion."""
    if all(log.has(n) for n in SETPOINT_EULER):
        return np.column_stack([log[n] for n in SETPOINT_EULER])
    return quat_euler(*setpoint_quaternion(log).T)


def motor_commands(log, names: tuple[str, ...] | None = None) -> np.ndarray:
    """(n, N) the motor commands ``cmd_F_1 .. cmd_F_N`` [N] (N from the vehicle; ``names``: those names, looked
    up once by a reader of many chunks)."""
    return np.column_stack([log[n] for n in (names or motor_command_names())])


class Columns:
    """Named columns of a (n, k) array (the SimResult interface the views read)."""

    def __init__(self, names, log):
        self._i, self.log = {n: k for k, n in enumerate(names)}, log

    def __getitem__(self, name):
        return self.log[:, self._i[name]]

    def has(self, name):
        return name in self._i
