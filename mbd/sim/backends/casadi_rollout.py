"""Backend ``casadi``: the loop's CasADi rollout of a chunk of frames, generated to C once.

The rollout of ``frames_per_chunk`` major frames (mapaccum) is emitted as C,
compiled (cached by source hash in build/cache/) and called through ctypes on
preallocated numpy buffers: one call per chunk (5 s of flight by default).
"""
from __future__ import annotations

import time

import numpy as np

from mbd.core import cbuild
from mbd.core.compose import rollout_function
from mbd.sim.backends.base import register
from mbd.sim.result import SimResult

# CasADi's C calls the library's fmin/fmax/fabs in C99 mode (a function call each, about a fifth of
# the rollout's instructions) and uses comparisons in C89 mode; the generated controllers and plants
# compare too (mbd.codegen.cemit), so the backends stay bit-identical. gnu89 keeps copysign declared;
# without semantic interposition the compiler may inline its small helpers (casadi_sq, casadi_fmax).
ROLLOUT_CFLAGS = cbuild.DEFAULT_CFLAGS + ("-std=gnu89", "-Werror=implicit-function-declaration",
                                          "-fno-semantic-interposition")


@register("casadi")
class CasadiRollout:
    def __init__(self, sim, name: str):
        self.name = name
        loop = self.loop = sim.loop
        self.frames_per_chunk = max(1, round(sim.chunk_s / loop.frame_s))
        self.ticks_per_chunk = self.frames_per_chunk * loop.frame_ticks
        self.chunk_ticks = self.ticks_per_chunk      # what a streamed flight (FlightRun) hands over per call
        t0 = time.perf_counter()
        fn = rollout_function(loop, self.frames_per_chunk, f"rollout_{sim.tag}")
        source = cbuild.emit_c([fn], fn.name())
        self.emit_s = time.perf_counter() - t0
        self.build = cbuild.compile_shared(source, fn.name(), ROLLOUT_CFLAGS)
        self.compile_s = self.build.seconds
        self._fn = cbuild.CFunction(self.build.path, fn)

    def run(self, exo: np.ndarray, params: np.ndarray, x0: np.ndarray, progress=None) -> SimResult:
        loop = self.loop
        n_ticks, n_exo = exo.shape
        T = self.ticks_per_chunk
        n_chunks = -(-n_ticks // T)
        F = self.frames_per_chunk
        n_log = len(loop.log)
        log = np.empty((n_chunks, F * loop.logs_per_frame * n_log))
        xs = np.empty((F, len(loop.state)))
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
            self._fn([x, chunk_exo, p], [xs, log[c]])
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
