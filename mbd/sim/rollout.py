"""The simulator's own backend, ``casadi``: the loop's CasADi frame function generated to C once, driven by a C loop.

CasADi emits the 40-tick major frame (an MX function calling the plant tick,
the plant outputs and the loop steps) and the parameter-only derivation; a
small C driver emitted beside them derives once and calls the frame once per
frame of the chunk. (CasADi's own ``mapaccum`` of 250 frames nests
accumulators that copy the state and the log at every level: a sixth of the
rollout's instructions.) Compiled once (cached by source hash in
build/cache/) and called through ctypes on preallocated numpy buffers: one
call per chunk (5 s of flight by default).
"""
from __future__ import annotations

import ctypes
import time

import casadi as ca
import numpy as np

from mbd.core import cbuild
from mbd.sim.backend import BackendKind
from mbd.sim.result import SimResult

# CasADi's C calls the library's fmin/fmax/fabs in C99 mode (a function call each, about a fifth of
# the rollout's instructions) and uses comparisons in C89 mode; the generated controllers and plants
# compare too (their C emitter), so the backends stay bit-identical. gnu89 keeps copysign declared;
# without semantic interposition the compiler may inline its small helpers (casadi_sq, casadi_fmax).
ROLLOUT_CFLAGS = cbuild.DEFAULT_CFLAGS + ("-std=gnu89", "-Werror=implicit-function-declaration",
                                          "-fno-semantic-interposition")


class CasadiRollout:
    def __init__(self, sim, name: str):
        self.name = name
        loop = self.loop = sim.loop
        self.frames_per_chunk = max(1, round(sim.chunk_s / loop.frame_s))
        self.ticks_per_chunk = self.frames_per_chunk * loop.frame_ticks
        self.chunk_ticks = self.ticks_per_chunk      # what a streamed flight (FlightRun) hands over per call
        t0 = time.perf_counter()
        name = f"rollout_{sim.tag}"
        source = cbuild.emit_c([_renamed(loop.frame, f"{name}_frame"), _renamed(loop.derive, f"{name}_derive")],
                               name) + _driver(name, loop)
        self.emit_s = time.perf_counter() - t0
        self.build = cbuild.compile_shared(source, name, ROLLOUT_CFLAGS)
        self.compile_s = self.build.seconds
        self._lib = ctypes.CDLL(str(self.build.path))
        self._fn = getattr(self._lib, name)
        self._fn.restype = ctypes.c_int
        self._fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long] + [ctypes.c_void_p] * 4
        self.work_size = _sizes(loop)["w"] + 1

    def run(self, exo: np.ndarray, params: np.ndarray, x0: np.ndarray, progress=None) -> SimResult:
        loop = self.loop
        n_ticks, n_exo = exo.shape
        T = self.ticks_per_chunk
        n_chunks = -(-n_ticks // T)
        F = self.frames_per_chunk
        n_log = len(loop.log)
        log = np.empty((n_chunks, F * loop.logs_per_frame * n_log))
        xs = np.empty((F, len(loop.state)))
        w = np.empty(self.work_size)
        x = np.ascontiguousarray(x0, dtype=np.float64)
        p = np.ascontiguousarray(params, dtype=np.float64)
        # the state after the last whole frame of the given input (padding excluded)
        frames_given = n_ticks // loop.frame_ticks
        final = x.copy()
        t0 = time.perf_counter()
        for c in range(n_chunks):
            if (c + 1) * T <= n_ticks:   # a whole chunk: a view of the caller's array, no copy
                chunk_exo = exo[c * T:(c + 1) * T].reshape(F, -1)
            else:                        # the last, partial chunk: pad with the last input row
                chunk_exo = np.empty((T, n_exo))
                chunk_exo[:n_ticks - c * T] = exo[c * T:]
                chunk_exo[n_ticks - c * T:] = exo[-1]
                chunk_exo = chunk_exo.reshape(F, -1)
            if self._fn(x.ctypes.data, chunk_exo.ctypes.data, F, p.ctypes.data, xs.ctypes.data, log[c].ctypes.data,
                        w.ctypes.data):
                raise RuntimeError(f"{self._fn.__name__} failed")
            x = xs[-1].copy()
            k = frames_given - c * F  # frames of this chunk that belong to the input
            if k >= 1:
                final = xs[min(k, F) - 1].copy()
            if progress:
                progress((c + 1) * T * loop.dt, n_chunks * T * loop.dt)
        run_s = time.perf_counter() - t0
        n_samples = -(-n_ticks // loop.log_every)
        log = log.reshape(-1, n_log)[:n_samples]
        t = np.arange(n_samples) * loop.log_every * loop.dt
        res = SimResult(t, log, loop.log.names, loop.log.units, final, run_s)
        res.meta["final_state_time_s"] = frames_given * loop.frame_s
        return res


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    """``fn`` under ``name`` (one call of it): the exported C symbols carry the simulator's tag."""
    ins = fn.mx_in()
    return ca.Function(name, ins, fn.call(ins), fn.name_in(), fn.name_out())


def _sizes(loop) -> dict[str, int]:
    fr, de = loop.frame, loop.derive
    return {k: max(getattr(fr, f"sz_{k}")(), getattr(de, f"sz_{k}")()) for k in ("arg", "res", "iw", "w")}


def _driver(name: str, loop) -> str:
    """``name(x0, exo, n_frames, p, xs, log, w)``: derive once, then one frame call per frame; frame k
    reads exo row block k and writes its end state to xs[k] and its log to log[k]; ``w``: the caller's
    work array of ``work_size(loop)`` doubles (per call, so threads may fly at once)."""
    fr, de = loop.frame, loop.derive
    sz = _sizes(loop)
    n_x, n_e, n_l, n_d = fr.nnz_in(0), fr.nnz_in(1), fr.nnz_out(1), de.nnz_out(0)
    return f"""
/* The rollout's driver (mbd.sim.rollout): derive once, one frame per iteration. */
CASADI_SYMBOL_EXPORT int {name}(const casadi_real* x0, const casadi_real* exo, long n_frames,
                                const casadi_real* p, casadi_real* xs, casadi_real* log, casadi_real* w) {{
  const casadi_real* arg[{sz["arg"]}];
  casadi_real* res[{sz["res"]}];
  casadi_int iw[{sz["iw"] + 1}];
  casadi_real d[{max(n_d, 1)}];
  const casadi_real* x = x0;
  long k;
  arg[0] = p;
  res[0] = d;
  if ({name}_derive(arg, res, iw, w, 0)) return 1;
  for (k = 0; k < n_frames; ++k) {{
    arg[0] = x;
    arg[1] = exo + k * {n_e};
    arg[2] = p;
    arg[3] = d;
    res[0] = xs + k * {n_x};
    res[1] = log + k * {n_l};
    if ({name}_frame(arg, res, iw, w, 0)) return 1;
    x = xs + k * {n_x};
  }}
  return 0;
}}
"""


CASADI = BackendKind("casadi", CasadiRollout, "rollout generated from the blocks (default)")
