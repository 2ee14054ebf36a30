"""The compiled SIL simulator: one closed loop (plant + controller), rolled out in C.

``Simulator`` composes the blocks, generates the rollout of a chunk of major
frames once (cached on disk by source hash) and runs a whole flight as a few
ctypes calls on preallocated numpy buffers. Gains, switches and vehicle
parameters are a runtime input, so tuning and variants never recompile.
"""
from __future__ import annotations

import ctypes
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from mbd import cbuild
from mbd.blocks import DiscreteBlock, ModelError, Param
from mbd.compose import ClosedLoop, compose, rollout_function
from mbd.models.controllers import CONTROLLERS
from mbd.models.variants import VARIANTS
from mbd.models.vehicle import PLANTS, VEHICLE_PARAMS
from mbd.paramfile import load_params

PARAMS_DIR = Path(__file__).resolve().parent.parent / "models" / "params"
VEHICLE_FILE = PARAMS_DIR / "vehicle.toml"
PLANT_DT_S = 0.0005
VEHICLE_NAMES = {p.name for p in VEHICLE_PARAMS}


def gain_table(blocks: list[DiscreteBlock]) -> list[Param]:
    """Parameters a gains file must give: not vehicle values, not switches."""
    seen, out = set(), []
    for b in blocks:
        for p in b.params:
            if p.name in VEHICLE_NAMES or p.default is not None or p.name in seen:
                continue
            seen.add(p.name)
            out.append(p)
    return out


def load_vehicle(path: Path = VEHICLE_FILE) -> dict[str, float]:
    return load_params(path, VEHICLE_PARAMS)


def load_gains(controller: str, path: Path | None = None) -> dict[str, float]:
    kind = CONTROLLERS[controller]
    blocks = [kind.position(), kind.attitude()]
    return load_params(path or PARAMS_DIR / kind.gains_file, gain_table(blocks))


@dataclass
class SimResult:
    t: np.ndarray                  # log times [s]
    log: np.ndarray                # (n_samples, n_signals)
    names: tuple[str, ...]
    units: tuple[str, ...]
    final_state: np.ndarray        # frame state after the last whole 20 ms frame of the input
    run_s: float                   # wall time of the rollout calls
    meta: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.log[:, self.names.index(name)]

    def has(self, name: str) -> bool:
        return name in self.names


BACKENDS = ("casadi", "c", "c-float", "fmi2", "fmi3")


class Simulator:
    """A compiled closed loop of one plant kind and one controller kind.

    backend ``casadi``: the CasADi rollout generated from the blocks (default);
    ``c``: the generated C controller and plant (generated/, double);
    ``c-float``: the generated float controller with the double plant;
    ``fmi2`` / ``fmi3``: controller FMU and plant FMU co-simulated by our master (mbd/cosim.py).
    """

    def __init__(self, plant: str = "truth", controller: str = "tde", dt: float = PLANT_DT_S,
                 chunk_s: float = 5.0, backend: str = "casadi"):
        if backend not in BACKENDS:
            raise ModelError(f"unknown backend '{backend}' (allowed: {', '.join(BACKENDS)})")
        self.backend = backend
        if plant not in PLANTS:
            raise ModelError(f"unknown plant '{plant}' (allowed: {', '.join(PLANTS)})")
        if controller not in CONTROLLERS:
            raise ModelError(f"unknown controller '{controller}' (allowed: {', '.join(CONTROLLERS)})")
        self.plant_kind, self.controller = plant, controller
        kind = CONTROLLERS[controller]
        self.plant = PLANTS[plant]()
        self.blocks = [kind.position(), kind.attitude()]
        self.loop: ClosedLoop = compose(self.plant, self.blocks, dt)
        self.frames_per_chunk = max(1, round(chunk_s / self.loop.frame_s))
        self.ticks_per_chunk = self.frames_per_chunk * self.loop.frame_ticks
        t0 = time.perf_counter()
        if backend == "casadi":
            fn = rollout_function(self.loop, self.frames_per_chunk, f"rollout_{plant}_{controller}")
            source = cbuild.emit_c([fn], fn.name())
            self.emit_s = time.perf_counter() - t0
            self.build = cbuild.compile_shared(source, fn.name())
            self._fn = cbuild.CFunction(self.build.path, fn)
        elif backend.startswith("fmi"):
            from mbd.fmu import build_fmus
            self.emit_s = 0.0
            self.build = None
            version = int(backend[3])
            paths = build_fmus(versions=(version,), keys=(controller, plant), echo=lambda *a: None)
            self._fmus = (paths[(controller, version)], paths[(plant, version)], version)
        else:
            from mbd.codegen.generate import build_host_library
            self.emit_s = 0.0
            self.build = build_host_library()
            lib = ctypes.CDLL(str(self.build.path))
            name = f"mbd_rollout_{plant}_{controller}" + ("_f32" if backend == "c-float" else "")
            self._c_rollout = getattr(lib, name)
            self._c_record = getattr(lib, name.replace("mbd_rollout_", "mbd_record_"))
            self._c_record.restype = ctypes.c_int
            self._c_record.argtypes = [ctypes.c_void_p] * 2 + [ctypes.c_long] + [ctypes.c_void_p] * 5
            self._c_rollout.restype = ctypes.c_int
            self._c_rollout.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p,
                                        ctypes.c_void_p, ctypes.c_void_p]
            self._c_lib = lib

    # --- parameters and initial state ------------------------------------
    def param_vector(self, vehicle: dict[str, float], gains: dict[str, float], variant: str = "refined",
                     overrides: dict[str, float] | None = None) -> np.ndarray:
        """All parameters in loop order. ``overrides`` keys are 'block.param'."""
        if variant not in VARIANTS:
            raise ModelError(f"unknown variant '{variant}' (allowed: {', '.join(VARIANTS)})")
        overrides = dict(overrides or {})
        values = {f"{self.plant.name}.{k}": v for k, v in vehicle.items()}
        for b in self.blocks:
            for p in b.params:
                key = f"{b.name}.{p.name}"
                if p.name in gains:
                    values[key] = gains[p.name]
                elif p.name in vehicle:
                    values[key] = vehicle[p.name]
            for k, v in VARIANTS[variant].get(b.name, {}).items():
                values[f"{b.name}.{k}"] = v
        known = set(self.loop.params.names)
        for k in overrides:
            if k not in known:
                raise ModelError(f"override '{k}': no such parameter (form: block.param, e.g. "
                                 f"{self.blocks[0].name}.{self.blocks[0].params[0].name})")
        values.update(overrides)
        vec = []
        tables = [(self.plant.name, self.plant.params)] + [(b.name, b.params) for b in self.blocks]
        for bname, table in tables:
            for p in table:
                key = f"{bname}.{p.name}"
                if key in values:
                    vec.append(p.check(values[key], key))
                elif p.default is not None:
                    vec.append(p.default)
                else:
                    raise ModelError(f"parameter '{key}' has no value (allowed {p.lo} .. {p.hi} {p.unit})")
        return np.asarray(vec, dtype=np.float64)

    def initial_state(self, vehicle: dict[str, float], pos=(0.0, 0.0, 0.0), psi: float = 0.0,
                      payload_kg: float = 0.0) -> np.ndarray:
        """Trimmed hover at ``pos`` with yaw ``psi``: motors at hover thrust."""
        x = []
        for s in self.plant.states:
            x.append(s.start)
        x = np.array(x, dtype=np.float64)
        names = [s.name for s in self.plant.states]
        x[names.index("p_x"):names.index("p_x") + 3] = pos
        if "q_w" in names:
            x[names.index("q_w")] = math.cos(psi / 2)
            x[names.index("q_z")] = math.sin(psi / 2)
        else:
            x[names.index("psi")] = psi
        z = max(pos[2], vehicle["ge_z_min"])
        ratio = vehicle["R_rotor"] / (4 * z)
        k_ge = 1 + vehicle["ground_effect"] * (1 / (1 - ratio * ratio) - 1)
        hover = (vehicle["m"] + payload_kg) * vehicle["g"] / (4 * k_ge) if pos[2] > 0 else 0.0
        for i in range(1, 5):
            x[names.index(f"F_{i}")] = hover
        blocks_x = []
        for b in self.blocks:
            blocks_x += b.x0() + [0.0] * b.ny
        return np.concatenate([x, np.asarray(blocks_x, dtype=np.float64)])

    # --- rollout ---------------------------------------------------------
    def record(self, exo: np.ndarray, params: np.ndarray, x0: np.ndarray):
        """Fly on the generated code and record, per tick, what the controller saw and did.

        Returns (result, inputs, outputs): inputs (n_ticks, n_in) in the order of the generated
        ``<ctrl>_inputs_t``; outputs (n_ticks, n_out + 1): ``<ctrl>_outputs_t`` then the tick status.
        Values are the controller's own (float-rounded for ``c-float``).
        """
        if self.backend == "casadi":
            raise ModelError("record() needs a generated-code backend (c or c-float)")
        n_in = len({s.name for b in self.blocks for s in b.inputs} - {s.name for b in self.blocks for s in b.outputs})
        n_out = sum(b.ny for b in self.blocks)
        n_ticks = exo.shape[0]
        rec_in = np.empty((n_ticks, n_in))
        rec_out = np.empty((n_ticks, n_out + 1))
        res = self._run_c(exo, params, x0, rec_in, rec_out)
        return res, rec_in, rec_out

    def _run_fmu(self, exo: np.ndarray, params: np.ndarray, x0: np.ndarray) -> SimResult:
        from mbd.cosim import run_master
        ctrl_fmu, plant_fmu, version = self._fmus
        log, x_final, run_s = run_master(self.loop, ctrl_fmu, plant_fmu, version, exo, params, x0)
        t = np.arange(log.shape[0]) * self.loop.log_every * self.loop.dt
        res = SimResult(t, log, self.loop.log.names, self.loop.log.units, x_final, run_s)
        res.meta["final_state_time_s"] = exo.shape[0] * self.loop.dt
        return res

    def _run_c(self, exo: np.ndarray, params: np.ndarray, x0: np.ndarray, rec_in=None, rec_out=None) -> SimResult:
        """The whole flight in one call of the generated closed loop."""
        loop = self.loop
        exo = np.ascontiguousarray(exo, dtype=np.float64)
        n_ticks = exo.shape[0]
        n_samples = -(-n_ticks // loop.log_every)
        log = np.empty((n_samples, len(loop.log)))
        x_final = np.empty(len(loop.state))
        x = np.ascontiguousarray(x0, dtype=np.float64)
        p = np.ascontiguousarray(params, dtype=np.float64)
        t0 = time.perf_counter()
        if rec_in is None:
            rc = self._c_rollout(x.ctypes.data, exo.ctypes.data, n_ticks, p.ctypes.data, log.ctypes.data,
                                 x_final.ctypes.data)
        else:
            rc = self._c_record(x.ctypes.data, exo.ctypes.data, n_ticks, p.ctypes.data, log.ctypes.data,
                                x_final.ctypes.data, rec_in.ctypes.data, rec_out.ctypes.data)
        run_s = time.perf_counter() - t0
        if rc != 0:
            raise ModelError(f"generated rollout refused its parameters (status {rc}): a value is outside "
                             f"the range the generated code accepts")
        t = np.arange(n_samples) * loop.log_every * loop.dt
        res = SimResult(t, log, loop.log.names, loop.log.units, x_final, run_s)
        res.meta["final_state_time_s"] = n_ticks * loop.dt
        return res

    def run(self, exo: np.ndarray, params: np.ndarray, x0: np.ndarray,
            progress: Callable[[float, float], None] | None = None) -> SimResult:
        """Fly ``exo`` (n_ticks, n_exo), one row per plant tick, in compiled chunks."""
        loop = self.loop
        n_exo = len(loop.exo)
        if exo.ndim != 2 or exo.shape[1] != n_exo:
            raise ValueError(f"exogenous signals must be (n_ticks, {n_exo}); got {exo.shape}")
        if not np.all(np.isfinite(exo)):
            raise ValueError("exogenous signals contain non-finite values")
        if self.backend.startswith("fmi"):
            return self._run_fmu(exo, params, x0)
        if self.backend != "casadi":
            return self._run_c(exo, params, x0)
        n_ticks = exo.shape[0]
        T = self.ticks_per_chunk
        n_chunks = -(-n_ticks // T)
        exo = np.ascontiguousarray(exo, dtype=np.float64)
        F = self.frames_per_chunk
        n_log = len(loop.log)
        per_frame = loop.logs_per_frame
        log = np.empty((n_chunks, F * per_frame * n_log))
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
        log = log.reshape(-1, n_log)
        n_samples = -(-n_ticks // loop.log_every)
        log = log[:n_samples]
        t = np.arange(n_samples) * loop.log_every * loop.dt
        res = SimResult(t, log, loop.log.names, loop.log.units, final, run_s)
        res.meta["final_state_time_s"] = frames_given * loop.frame_s
        return res
