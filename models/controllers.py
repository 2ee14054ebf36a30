"""The controllers the toolchain carries: a position block and an attitude block each."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from mbd.blocks import DiscreteBlock
from mbd.models.fntsm_tde import fntsm_tde_attitude
from mbd.models.fpid_tde import fpid_tde_position
from mbd.models.pid import pid_attitude, pid_position


@dataclass(frozen=True)
class ControllerKind:
    name: str
    label: str
    position: Callable[[], DiscreteBlock]
    attitude: Callable[[], DiscreteBlock]
    gains_file: str


CONTROLLERS = {
    "tde": ControllerKind("tde", "FPID-TDE + FNTSM-TDE", fpid_tde_position, fntsm_tde_attitude, "gains_tde.toml"),
    "pid": ControllerKind("pid", "cascaded PID", pid_position, pid_attitude, "gains_pid.toml"),
}
