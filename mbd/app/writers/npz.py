"""What of a flight is written, and its writing as the flight streams (memory bounded by a chunk).

``LogSpec`` is the log's rate and signal set: the scenario's ``[log]`` table
(``rate_hz``, ``signals``), the command line over it (``--log-rate``,
``--log-signals``). The metrics are always taken from every signal at the
loop's full log rate, before any of this: choosing a sparser log never
changes a result.

``record()`` flies a FlightRun once and, per chunk, feeds the metrics, writes
the NPZ (``t``, ``log``, ``names``, ``units``, ``meta``) and keeps a copy for
the plots and the ULog file: every signal at the log rate, thinned further for
flights longer than ``KEEP_MAX_SAMPLES`` (5 min at 400 Hz) so that the copy,
too, stays bounded.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mbd.app.writers.jsonio import dumps
from mbd.core.errors import ModelError, unknown_key
from mbd.core.npzfile import NpzWriter
from mbd.sim.flights import FlightRun
from mbd.sim.metrics import FlightMetrics
from mbd.sim.result import SimResult
from mbd.sim.scenario import Scenario

KEEP_MAX_SAMPLES = 120_000


@dataclass(frozen=True)
class LogSpec:
    rate_hz: float | None = None              # None: the loop's log rate
    signals: tuple[str, ...] | None = None    # None: every logged signal

    @classmethod
    def of(cls, sc: Scenario, rate_hz: float | None = None, signals=None) -> "LogSpec":
        """The scenario's ``[log]`` with the command line's choices over it."""
        log = sc.data.get("log", {})
        r = rate_hz if rate_hz is not None else log.get("rate_hz")
        s = signals if signals is not None else log.get("signals")
        return cls(None if r is None else float(r), None if s is None else tuple(s))

    def where(self, sc: Scenario, cli: bool) -> str:
        return "--log-rate/--log-signals" if cli else f"{sc.path or 'scenario ' + repr(sc.name)}: log"

    def resolve(self, names: tuple[str, ...], base_rate_hz: float, where: str) -> tuple[int, np.ndarray]:
        """(every how many log samples one is written, column indices), or a one-line ModelError."""
        step = 1
        if self.rate_hz is not None:
            ratio = base_rate_hz / self.rate_hz
            step = int(round(ratio))
            if not (step >= 1 and abs(ratio - step) < 1e-9 * ratio):
                rates = ", ".join(f"{base_rate_hz / k:g}" for k in (1, 2, 4, 5, 8, 10, 20, 40))
                raise ModelError(f"{where}: rate_hz = {self.rate_hz:g}; allowed: {base_rate_hz:g} Hz divided by a "
                                 f"whole number ({rates}, ...)")
        if self.signals is None:
            return step, np.arange(len(names))
        if not self.signals:
            raise ModelError(f"{where}: signals = []; allowed: a non-empty list of logged signal names")
        idx = {n: i for i, n in enumerate(names)}
        for s in self.signals:
            if s not in idx:
                raise unknown_key(f"{where}.signals", s, names)
        if len(set(self.signals)) != len(self.signals):
            dup = next(s for s in self.signals if self.signals.count(s) > 1)
            raise ModelError(f"{where}.signals: '{dup}' is listed twice")
        return step, np.array([idx[s] for s in self.signals])


def _every(step: int):
    """Rows of a chunk starting at sample ``s0`` that fall on the global grid of ``step``."""
    return lambda s0, n: slice((-s0) % step, n, step)


def record(run: FlightRun, npz: Path | None, spec: LogSpec = LogSpec(), where: str = "log",
           progress=None) -> tuple[dict, SimResult]:
    """Fly ``run``; (metrics, kept copy). ``npz``: the log file (None: none written)."""
    loop = run.sim.loop
    base_rate = 1.0 / (loop.log_every * loop.dt)
    step, cols = spec.resolve(run.names, base_rate, where)
    n_file = -(-run.n_samples // step)
    keep_step = step * max(1, -(-n_file // KEEP_MAX_SAMPLES))
    n_keep = -(-run.n_samples // keep_step)
    file_rows, keep_rows = _every(step), _every(keep_step)
    metrics = FlightMetrics(run.sc, run.names)
    kept_t, kept_log = np.empty(n_keep), np.empty((n_keep, len(run.names)))
    file_t = np.empty(n_file)
    writer = NpzWriter(npz) if npz is not None else None
    stream = None
    try:
        stream = writer.rows("log", n_file, len(cols)) if writer else None
        s0 = i_file = i_keep = 0
        for t, log in run.chunks(progress):
            metrics.add(t, log)
            fr, kr = file_rows(s0, len(t)), keep_rows(s0, len(t))
            ft = t[fr]
            file_t[i_file:i_file + len(ft)] = ft
            if stream:
                stream.write(log[fr][:, cols])
            i_file += len(ft)
            kt = t[kr]
            kept_t[i_keep:i_keep + len(kt)], kept_log[i_keep:i_keep + len(kt)] = kt, log[kr]
            i_keep += len(kt)
            s0 += len(t)
        if writer:
            stream.close()
            meta = dict(run.meta, log_rate_hz=base_rate / step, log_signals="all" if spec.signals is None else
                        list(spec.signals))
            writer.array("t", file_t)
            writer.array("names", np.array([run.names[i] for i in cols]))
            writer.array("units", np.array([run.units[i] for i in cols]))
            writer.array("meta", np.array(dumps(meta)))
            writer.close()
    except BaseException:
        if writer:                                  # no half-written log file
            for close in ((stream.fh.close,) if stream else ()) + (writer.zf.close,):
                try:
                    close()
                except Exception:   # noqa: BLE001 - already failing: the first error is the one to report
                    pass
            Path(npz).unlink(missing_ok=True)
        raise
    kept = SimResult(kept_t, kept_log, run.names, run.units, run.final_state, run.run_s)
    kept.meta.update(run.meta)
    if keep_step != step:
        kept.meta["kept_every_s"] = keep_step * loop.log_every * loop.dt
    return metrics.result(), kept


def write_npz(path: Path, res: SimResult) -> None:
    """A flight held in memory, as ``record`` writes one (the Python API's ``Flight.save``)."""
    with NpzWriter(path) as w:
        with w.rows("log", *res.log.shape) as rows:
            rows.write(res.log)
        w.array("t", res.t)
        w.array("names", np.array(res.names))
        w.array("units", np.array(res.units))
        w.array("meta", np.array(dumps(res.meta)))
