"""ctypes wrappers of the host programs of codegen/firmware/hil/build.py: plant stepper, firmware link
logic (shadow), the reference closed loop with the target's libm."""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from mbd.codegen.description import ControllerDesc, PlantDesc
from mbd.core.compose import LoopLayout

P = ctypes.c_void_p
MAX_EVENTS = 64


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


class Plant:
    """The truth plant (generated C) stepped between the firmware's answers (hil_plant.c)."""

    def __init__(self, path: Path, plant: PlantDesc, ctrl: ControllerDesc, layout: LoopLayout, params: np.ndarray,
                 x0: np.ndarray, exo: np.ndarray):
        self.lib = lib = ctypes.CDLL(str(path))
        lib.plant_init.restype = ctypes.c_int
        lib.plant_init.argtypes = [P, P, P, ctypes.c_int, P, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int]
        lib.plant_sense.argtypes = [ctypes.c_long, P]
        lib.plant_advance.argtypes = [ctypes.c_long, ctypes.c_long, P, P, P]
        nx, nu, ny = ctypes.c_int(), ctypes.c_int(), ctypes.c_int()
        lib.plant_sizes(ctypes.byref(nx), ctypes.byref(nu), ctypes.byref(ny))
        if (nx.value, nu.value, ny.value) != (len(plant.states), len(plant.inputs), len(plant.outputs)):
            raise RuntimeError("hil_plant.so does not match the plant of the description")
        pnames = [f"truth.{q.name}" for q in plant.params]
        if list(layout.params.names[:len(pnames)]) != pnames:
            raise RuntimeError("the loop's parameters do not start with the plant's, in its order")
        states = [s.name for s in plant.states]
        outs = [s.name for s in plant.outputs]
        self.ctrl_out_names = list(layout.log.names[len(states) + len(outs):])
        if list(layout.log.names[:len(states) + len(outs)]) != states + outs or \
                sorted(self.ctrl_out_names) != sorted(s.name for s in ctrl.outputs):
            raise RuntimeError("the loop's log is not plant state, plant outputs, controller outputs")
        exo_i = {n: i for i, n in enumerate(layout.exo.names)}
        self.cmds = [n for n, src in layout.plant_inputs if src == "controller"]
        u_from_exo = [exo_i.get(s.name, -1) for s in plant.inputs]
        u_cmd = [[s.name for s in plant.inputs].index(n) for n in self.cmds]
        src = dict(layout.ctrl_inputs)
        cin = [exo_i[s.name] if src[s.name] == "exo" else -1 - outs.index(s.name) for s in ctrl.inputs]
        self.wiring = np.array(u_from_exo + u_cmd + cin, dtype=np.int32)
        self.params = np.ascontiguousarray(params[:len(pnames)], dtype=np.float64)
        self.x0 = np.ascontiguousarray(x0[:len(states)], dtype=np.float64)
        self.exo = np.ascontiguousarray(exo, dtype=np.float64)
        self.n_in, self.n_out = len(ctrl.inputs), len(ctrl.outputs)
        self.n_log = len(layout.log.names)
        self.log_every = layout.log_every
        rc = lib.plant_init(_ptr(self.params), _ptr(self.x0), _ptr(self.exo), self.exo.shape[1], _ptr(self.wiring),
                            len(self.cmds), self.n_in, self.n_out, self.log_every)
        if rc != 0:
            raise RuntimeError(f"truth_init refused the plant's parameters (status {rc})")
        self.cin = np.zeros(self.n_in, dtype=np.float32)

    def sense(self, k: int) -> np.ndarray:
        self.lib.plant_sense(k, _ptr(self.cin))
        return self.cin.copy()

    def advance(self, k0: int, k1: int, cmds: np.ndarray, ctrl_out: np.ndarray, log: np.ndarray) -> None:
        self.lib.plant_advance(k0, k1, _ptr(cmds), _ptr(ctrl_out), _ptr(log))


class Shadow:
    """The firmware's link logic on the host (hil_shadow.c): which ticks the bytes let the firmware run."""

    def __init__(self, path: Path, n_in: int):
        self.lib = lib = ctypes.CDLL(str(path))
        lib.shadow_feed.restype = ctypes.c_int
        lib.shadow_feed.argtypes = [ctypes.c_char_p, ctypes.c_int, P, P, P, ctypes.c_int]
        lib.shadow_counts.argtypes = [P]
        if lib.shadow_n_inputs() != n_in:
            raise RuntimeError("hil_shadow.so does not match the controller")
        lib.shadow_init()
        self.ticks = np.zeros(MAX_EVENTS, dtype=np.uint32)
        self.kinds = np.zeros(MAX_EVENTS, dtype=np.uint8)
        self.inputs = np.zeros((MAX_EVENTS, n_in), dtype=np.float32)

    def feed(self, data: bytes) -> list[tuple[int, int, np.ndarray]]:
        n = self.lib.shadow_feed(data, len(data), _ptr(self.ticks), _ptr(self.kinds), _ptr(self.inputs), MAX_EVENTS)
        if n < 0:
            raise RuntimeError("more than MAX_EVENTS ticks in one lockstep step")
        return [(int(self.ticks[i]), int(self.kinds[i]), self.inputs[i].copy()) for i in range(n)]

    def counts(self) -> dict:
        c = np.zeros(4, dtype=np.uint32)
        self.lib.shadow_counts(_ptr(c))
        return dict(zip(("frames_ok", "crc_errors", "late", "duplicates"), map(int, c)))


def reference_flight(path: Path, loop_name: str, x0: np.ndarray, exo: np.ndarray, params: np.ndarray,
                     n_log: int, log_every: int) -> np.ndarray:
    """The simulator's closed loop (generated rollout) with newlib's float libm: its log."""
    lib = ctypes.CDLL(str(path))
    f = getattr(lib, f"mbd_rollout_{loop_name}")
    f.restype = ctypes.c_int
    f.argtypes = [P, P, ctypes.c_long, P, P, P]
    x = np.ascontiguousarray(x0, dtype=np.float64)
    e = np.ascontiguousarray(exo, dtype=np.float64)
    p = np.ascontiguousarray(params, dtype=np.float64)
    log = np.empty((-(-len(e) // log_every), n_log))
    xf = np.empty_like(x)
    rc = f(_ptr(x), _ptr(e), len(e), _ptr(p), _ptr(log), _ptr(xf))
    if rc != 0:
        raise RuntimeError(f"reference rollout refused its parameters (status {rc})")
    return log
