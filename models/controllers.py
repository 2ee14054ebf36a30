"""The controllers the toolchain carries (a position block and an attitude block each), and the tick.

TICK_S is the 2 kHz tick of the design page (section 5): the plant integrates
one RK4 step per tick, and every loop period is a whole number of ticks
(attitude every 5, position every 8). It is stated here once; the schedule
(mbd.core.schedule) and everything generated from it derive from it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from mbd.core.blocks import DiscreteBlock
from mbd.models.fntsm_tde import fntsm_tde_attitude
from mbd.models.fpid_tde import fpid_tde_position
from mbd.models.pid import pid_attitude, pid_position

TICK_S = 0.0005


@dataclass(frozen=True)
class ControllerKind:
    name: str
    label: str
    position: Callable[[], DiscreteBlock]
    attitude: Callable[[], DiscreteBlock]
    gains_file: str

    def blocks(self) -> list[DiscreteBlock]:
        """The controller's blocks in run order (position before attitude), switches not yet fixed."""
        return [self.position(), self.attitude()]


CONTROLLERS = {
    "tde": ControllerKind("tde", "FPID-TDE + FNTSM-TDE", fpid_tde_position, fntsm_tde_attitude, "gains_tde.toml"),
    "pid": ControllerKind("pid", "cascaded PID", pid_position, pid_attitude, "gains_pid.toml"),
}
