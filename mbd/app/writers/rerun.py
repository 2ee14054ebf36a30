"""The flights of one scenario as a Rerun recording (``.rrd``): the 3D scene, the time series, a layout.

What the paper shows live in Unreal Engine (its Fig. 7), here as a file that the Rerun viewer (``mbd view``,
native or in a browser) plays back on the simulation's clock, every flight of the scenario side by side:

- **the scene** (``/world``, z up, at ``SCENE_HZ``): the ground and the ground-effect zone; the reference
  path; per flight ``/world/<flight>/``: the flown path, the vehicle (arms and rotors from
  ``positions_of`` (mbd.models.airframe) the flight's truth values, posed by the true state), one thrust arrow per rotor
  scaled by its command (red when the command is at 0 or F_max), a rotor shut down by the scenario drawn
  dark and labelled, the attitude set-point as a ghost frame at the vehicle, the gust force as an arrow,
  payload steps and motor faults as events (markers in the scene, lines in the event log);
- **the time series** (``/plots``, at ``PLOT_HZ``): position against the reference, attitude against the
  set-point, the motor commands, and every other output of each block of the flight's controller (its TDE
  estimates, sliding surfaces ...: what the registry's blocks declare), grouped by block and unit;
- **the info panel** (``/info``): scenario, controllers, variant, seed, plant, backend and the metrics;
- **a blueprint**: a 3D view per controller side by side (a tab per run of a sweep), the panel and the
  event log under them, the plots in tabs beside them.

Rates are chosen here once, at the display's rate: a display shows 60 frames a second, so the scene is written at
50 Hz; a plot is a few hundred pixels wide, so the time series at 200 Hz (5 ms, a sample per pixel of a 2 s
window; the NPZ keeps the 400 Hz log). Never more than the log's rate and never interpolated: every value
written is a logged sample, at its logged time. Everything is sent as columns (``send_columns``): no Python
per sample. `mbd sil` writes in a worker process (``RecordingWriter``) while it plots.
"""
from __future__ import annotations

import gc
import hashlib
import json
import multiprocessing
import queue
import sys
from pathlib import Path
from typing import Mapping

import numpy as np

from mbd.app.writers.rerun_scene import (  # noqa: F401  (the recording's constants, for its readers)
    APP_ID,
    PALETTE,
    PLOT_HZ,
    POSITION,
    ROTOR_COLOR,
    ROTOR_OFF_COLOR,
    SATURATED_COLOR,
    SCENE_HZ,
    THRUST_ARROW_ARMS_AT_FMAX,
    THRUST_COLOR,
    TIMELINE,
    Flown,
    SceneWriter,
    _cols,
    _rgba,
    _slim,
    flights_of,
)
from mbd.models.vehicle import actuator_inputs
from mbd.sim.result import SimResult
from mbd.sim.scenario import Scenario


def write_scenario(path: Path, sc: Scenario, runs: Mapping, metrics: Mapping | None = None) -> Path:
    """``flights_of`` written as one recording at ``path``."""
    return write_recording(path, flights_of(sc, runs, metrics))


def recording_id(flights: list[Flown]) -> str:
    """The same flights give the same id, other flights another (a viewer merges the recordings of one id): what
    was flown and the flown positions and commands."""
    h = hashlib.sha256()
    for f in flights:
        h.update(json.dumps([f.key, f.result.meta], sort_keys=True, default=str).encode())
        h.update(np.ascontiguousarray(_cols(f.result, POSITION + tuple(
            s.name for s in actuator_inputs() if f.result.has(s.name)))).tobytes())
    return h.hexdigest()[:32]


def write_recording(path: Path, flights: list[Flown]) -> Path:
    """Write ``flights`` (one scenario, any number of controllers) as the recording ``path`` (.rrd), replaced
    whole: written beside it and renamed when complete."""
    import rerun as rr
    if not flights:
        raise ValueError("write_recording: no flights")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id(flights), send_properties=False)
    w = SceneWriter(rr, rec, flights)
    try:
        rec.save(tmp)
        rec.send_recording_name(f"{flights[0].scenario.name.split('@')[0]} "
                                f"({flights[0].result.meta.get('backend', '')})")
        w.world()
        for f in flights:
            w.scene(f)
        lay = w.plots()
        w.info()
        rec.send_blueprint(w.blueprint(lay))
        rec.flush()
        rec.disconnect()
        tmp.replace(path)
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise
    return path


# --- writing beside the flights ------------------------------------------------------------
def _serve(jobs, done) -> None:
    """The worker: import Rerun at once (while the caller still flies), then write each job."""
    try:
        import pyarrow as pa
        import rerun  # noqa: F401
        pa.array(["warm"])          # pyarrow's first conversion of a list imports pandas when it is installed
        while (job := jobs.get()) is not None:
            path, sc, runs, metrics = job
            try:
                write_scenario(Path(path), sc, runs, metrics)
                done.put((path, None))
            except Exception as exc:   # noqa: BLE001 - handed to the caller, who raises it
                done.put((path, exc))
    except KeyboardInterrupt:
        pass


class RecordingWriter:
    """Writes the recordings of a run in a worker process, so that importing Rerun and encoding overlap the
    flights and plots of the caller (`mbd sil --rerun`: its cost in docs/changelog.md). ``submit`` hands over one
    scenario's flights; ``close`` waits for every recording and raises the first error; ``abort`` stops the
    worker (the caller discards its output folder). ``inline``: write in the calling process instead."""

    def __init__(self, inline: bool = False):
        self.inline, self.pending, self.proc = inline, 0, None
        if not inline:
            ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
            gc.freeze()               # the worker shares the caller's objects: let its collector leave them alone
            self.jobs, self.done = ctx.Queue(), ctx.Queue()
            self.proc = ctx.Process(target=_serve, args=(self.jobs, self.done), name="mbd-rerun", daemon=True)
            self.proc.start()

    def submit(self, path: Path, sc: Scenario, runs: Mapping, metrics: Mapping | None = None) -> None:
        if self.inline:
            write_scenario(path, sc, runs, metrics)
            return
        runs = {c: _slim(r) if isinstance(r, SimResult) else {k: _slim(v) for k, v in r.items()} for c, r in runs.items()}
        self.jobs.put((str(path), sc, runs, dict(metrics or {})))
        self.pending += 1

    def close(self) -> None:
        if self.proc is None:
            return
        self.jobs.put(None)
        first = None
        while self.pending:
            try:
                path, exc = self.done.get(timeout=0.5)
            except queue.Empty:
                if not self.proc.is_alive():
                    first = first or RuntimeError(f"the Rerun writer stopped (exit code {self.proc.exitcode}) "
                                                  f"with {self.pending} recording(s) unwritten")
                    break
                continue
            self.pending -= 1
            first = first or exc
        self.proc.join(timeout=10)
        self.proc = None
        if first is not None:
            raise first

    def abort(self) -> None:
        if self.proc is not None:
            self.proc.terminate()
            self.proc.join(timeout=10)
            self.proc = None
