"""Backends ``c`` and ``c-float``: the generated C controller (double / float) with the generated plant.

The closed loop is the generated ``host/rollout_<loop>.c`` of the generated tree
that holds the simulator's controller variant (mbd.codegen.generate.tree):
one C call per flight. Its layout is read from the tree's description and
must be the simulator's own (a stale ``generated/`` is refused).
"""
from __future__ import annotations

import ctypes
import time

import numpy as np

from mbd.codegen.describe import Variant, controller_prefix, plant_prefix
from mbd.codegen.generate import build_host_library, tree
from mbd.core.errors import ModelError
from mbd.sim.result import SimResult


class GeneratedC:
    def __init__(self, sim, name: str):
        self.name = name
        self.loop = sim.loop
        self.emit_s = 0.0
        # a streamed flight (FlightRun) restarts the rollout after whole frames: the schedule's phase is 0 there
        self.chunk_ticks = max(1, round(sim.chunk_s / sim.loop.frame_s)) * sim.loop.frame_ticks
        variant = Variant.of_switches(sim.controller, sim.switches)
        t = tree(sim.controller, variant)
        self.desc = t.desc
        precision = "f32" if name == "c-float" else "f64"
        self.ctrl = t.desc.controller(sim.controller, variant.name, precision)
        lp = t.desc.loop(plant_prefix(sim.plant_kind, "f64"), controller_prefix(sim.controller, variant.name,
                                                                                 precision))
        if lp.layout != sim.loop.layout:
            raise ModelError(f"{t.root}/description.json: loop {lp.name} is not the simulator's "
                             f"(the models changed since it was generated): run `make codegen`")
        self.build = build_host_library(t.root)
        self.compile_s = self.build.seconds
        lib = ctypes.CDLL(str(self.build.path))
        self._rollout = getattr(lib, f"mbd_rollout_{lp.name}")
        self._record = getattr(lib, f"mbd_record_{lp.name}")
        self._record.restype = ctypes.c_int
        self._record.argtypes = [ctypes.c_void_p] * 2 + [ctypes.c_long] + [ctypes.c_void_p] * 5
        self._rollout.restype = ctypes.c_int
        self._rollout.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p,
                                  ctypes.c_void_p, ctypes.c_void_p]
        self._lib = lib

    def run(self, exo, params, x0, progress=None, rec_in=None, rec_out=None) -> SimResult:
        """The whole flight in one call of the generated closed loop."""
        loop = self.loop
        n_ticks = exo.shape[0]
        n_samples = -(-n_ticks // loop.log_every)
        log = np.empty((n_samples, len(loop.log)))
        x_final = np.empty(len(loop.state))
        x = np.ascontiguousarray(x0, dtype=np.float64)
        p = np.ascontiguousarray(params, dtype=np.float64)
        t0 = time.perf_counter()
        if rec_in is None:
            rc = self._rollout(x.ctypes.data, exo.ctypes.data, n_ticks, p.ctypes.data, log.ctypes.data,
                               x_final.ctypes.data)
        else:
            rc = self._record(x.ctypes.data, exo.ctypes.data, n_ticks, p.ctypes.data, log.ctypes.data,
                              x_final.ctypes.data, rec_in.ctypes.data, rec_out.ctypes.data)
        run_s = time.perf_counter() - t0
        if rc != 0:
            raise ModelError(f"generated rollout refused its parameters (status {rc}): a value is outside "
                             f"the range the generated code accepts")
        if progress:
            progress(n_ticks * loop.dt, n_ticks * loop.dt)
        t = np.arange(n_samples) * loop.log_every * loop.dt
        res = SimResult(t, log, loop.log.names, loop.log.units, x_final, run_s)
        res.meta["final_state_time_s"] = n_ticks * loop.dt
        return res

    def record(self, exo, params, x0):
        """Fly and record, per tick, what the controller saw and did.

        Returns (result, inputs, outputs): inputs (n_ticks, n_in) in the order of the generated
        ``<ctrl>_inputs_t`` (the description's controller inputs); outputs (n_ticks, n_out + 1):
        ``<ctrl>_outputs_t`` then the tick status. Values are the controller's own (float-rounded
        for ``c-float``).
        """
        n_ticks = exo.shape[0]
        rec_in = np.empty((n_ticks, len(self.ctrl.inputs)))
        rec_out = np.empty((n_ticks, len(self.ctrl.outputs) + 1))
        res = self.run(exo, params, x0, None, rec_in, rec_out)
        return res, rec_in, rec_out

