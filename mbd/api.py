"""The Python API, for notebooks and scripts: fly a scenario, look at the flight.

    import mbd
    f = mbd.fly("crash_recovery", "tde", overrides={"fpid_tde.m_bar": 0.5}, seed=3)
    f["p_z"], f.unit("p_z")      # a signal (numpy array) and its unit
    f.metrics["recovery_s"]       # the metrics of `mbd sil`
    f.to_dataframe()              # pandas, when installed (pip install 'mbd-multirotor[notebook]')
    f.plot()                      # matplotlib figure: position vs reference, attitude vs set-point
    f.to_ulog("f.ulg"); f.save("f.npz"); mbd.load("f.npz")
    f.to_rerun("f.rrd", other)    # Rerun recording (3D scene, plots), both flights side by side: mbd view f.rrd
    mbd.use_airframe("hexa_x")    # the airframe of every flight from then on, as --airframe (docs/airframes.md)

Everything is the command line's own path (mbd.sim.flights.FlightRun, mbd.sim.metrics, mbd.app.writers.plots,
mbd.app.writers.ulog): a flight here equals the same flight of `mbd sil` bit for bit. Keys of ``overrides``
are the qualified keys of ``--set`` (``fpid_tde.m_bar``, ``truth.m``, ``nominal.m``, a switch by its
name); unknown keys raise ``mbd.ModelError`` naming the nearest known keys. Every bad argument is a
``mbd.ModelError`` (a ValueError) with the command line's one-line message.
"""
from __future__ import annotations

import json
import numbers
import struct
import zipfile
import zlib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Mapping

import numpy as np

from mbd import backends
from mbd.core.errors import ModelError
from mbd.core.fsutil import atomic_file
from mbd.core.inputfile import open_regular
from mbd.models.controllers import CONTROLLERS, run_order
from mbd.sim.flights import FlightRun
from mbd.sim.metrics import flight_metrics, true_euler
from mbd.sim.result import SimResult
from mbd.sim.scenario import Scenario, list_scenarios, load_scenario, reference
from mbd.sim.values import controller_values

__all__ = ["Flight", "ModelError", "compare", "controllers", "fly", "load", "scenarios", "use_airframe"]
SEED_MAX = 2**32 - 1        # as the command line's --seed and a scenario's seed
NPZ_MEMBERS = ("t", "log", "names", "units", "meta")


def use_airframe(airframe: str | Path):
    """Fly ``airframe`` (a preset name, mbd.models.airframe.presets(), or an airframe .toml file) in this process
    and the processes it starts from now on, as ``--airframe`` does; returns it (its ``n`` motors, rotors)."""
    from mbd.models import airframe as frames
    return frames.select(str(airframe))


def scenarios() -> dict[str, str]:
    """Scenario name -> title, for every scenario file."""
    return {n: load_scenario(n).title for n in list_scenarios()}


def controllers() -> dict[str, str]:
    """Law name -> label, for every law the current project registers (mbd.models.controllers)."""
    return {k: c.label for k, c in CONTROLLERS.items()}


@dataclass
class Flight:
    """One flight: the log with named, unit-annotated signals, what was flown, and its metrics.

    ``f[name]`` is a signal as a numpy array (one sample per 2.5 ms, ``f.t`` [s]); ``f.names`` and
    ``f.units`` list them; ``f.meta`` records scenario, controller, seed, plant, backend, variant, the
    truth plant, the nominal model, their mismatch and the switches; ``f.values`` every qualified
    parameter value of the flight (empty for a flight loaded from an NPZ)."""

    result: SimResult
    scenario: Scenario
    values: dict = field(default_factory=dict)

    # --- the log ---------------------------------------------------------------
    @property
    def t(self) -> np.ndarray:
        return self.result.t

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.result.names)

    @property
    def units(self) -> dict[str, str]:
        """Signal name -> unit (SI; ``1`` for dimensionless)."""
        return dict(zip(self.result.names, self.result.units))

    @property
    def meta(self) -> dict:
        return self.result.meta

    @property
    def controller(self) -> str:
        return self.meta.get("controller", "")

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        if not self.result.has(name):
            raise KeyError(f"no signal '{name}' (signals: {', '.join(self.names)})")
        return self.result[name]

    def __contains__(self, name: str) -> bool:
        return name == "t" or self.result.has(name)

    def unit(self, name: str) -> str:
        return "s" if name == "t" else self.units[name]

    def signals(self, *names: str) -> dict[str, np.ndarray]:
        """Signals by name (all of them without names)."""
        return {n: self[n] for n in (names or self.names)}

    @property
    def euler(self) -> np.ndarray:
        """(n, 3) true roll, pitch, yaw [rad] (ZYX, from the truth plant's quaternion)."""
        return true_euler(self.result)

    @property
    def reference(self) -> dict[str, np.ndarray]:
        """The scenario's reference at ``t``: pos (n, 3) [m], vel [m/s], acc [m/s^2], psi [rad]."""
        return reference(self.scenario, self.t)

    @cached_property
    def metrics(self) -> dict:
        """The flight's metrics, as `mbd sil` reports them (mbd.sim.metrics; docs/metrics.md)."""
        return flight_metrics(self.result, self.scenario)

    def to_dataframe(self):
        """A pandas DataFrame: one column per signal, index ``t`` [s]; ``df.attrs['units']`` and
        ``df.attrs['meta']``. Needs pandas (optional: ``pip install 'mbd-multirotor[notebook]'``)."""
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("Flight.to_dataframe needs pandas: pip install pandas "
                              "(or 'mbd-multirotor[notebook]')") from exc
        df = pd.DataFrame(self.result.log, columns=list(self.names), index=pd.Index(self.t, name="t"))
        df.attrs["units"] = self.units
        df.attrs["meta"] = self.meta
        return df

    # --- views and files ---------------------------------------------------------
    def plot(self, *others: "Flight", attitude: bool = True):
        """Position per axis against the reference and attitude against the set-point, this flight and
        ``others`` (other controllers, same scenario) in one matplotlib Figure (returned, not saved)."""
        from mbd.app.writers import plots
        runs = {}
        for f in (self, *others):
            if f.controller in runs:
                raise ModelError(f"plot: two flights of controller '{f.controller}' (one each)")
            runs[f.controller] = f.result
        return plots.draw_experiment(self.scenario, runs, attitude)

    def save(self, path: str | Path) -> Path:
        """The flight as an NPZ like `mbd sil` writes (t, log, names, units, meta): written beside
        ``path`` and renamed over it (the old file or the whole new one; a link there is replaced,
        not written through)."""
        from mbd.app.writers.npz import write_npz
        path = Path(path)
        with atomic_file(path) as fh:
            write_npz(fh, self.result)
        return path

    def to_ulog(self, path: str | Path) -> Path:
        """The flight as a ULog file for PX4's tools (mbd.app.writers.ulog: PX4's topics in NED / FRD)."""
        from mbd.app.writers.ulog import write_flight_ulog
        return write_flight_ulog(Path(path), self.result, self.scenario, self.values or None)

    def to_rerun(self, path: str | Path, *others: "Flight") -> Path:
        """The flight, with ``others`` (other controllers, same scenario) beside it, as a Rerun recording like
        `mbd sil --rerun` writes (mbd.app.writers.rerun); open it with `mbd view PATH`."""
        from mbd.app.writers.rerun import write_scenario
        runs, metrics = {}, {}
        for f in (self, *others):
            if f.controller in runs:
                raise ModelError(f"to_rerun: two flights of controller '{f.controller}' (one each)")
            runs[f.controller], metrics[f.controller] = f.result, f.metrics
        return write_scenario(Path(path), self.scenario, runs, metrics)

    def __repr__(self) -> str:
        m = self.metrics
        return (f"Flight({self.meta.get('scenario')!r}, {self.controller!r}, {self.scenario.duration_s:g} s, "
                f"seed {self.meta.get('seed')}, {len(self.names)} signals; RMSE x/y/z "
                f"{m['rmse_x']:.3f}/{m['rmse_y']:.3f}/{m['rmse_z']:.3f} m)")


def fly(scenario: str | Path | Scenario = "hover_gusts", controller: str | None = None,
        overrides: Mapping[str, object] | None = None, seed: int | None = None, plant: str = "truth",
        variant: str = "refined", backend: str = "casadi", nominal: str | Path | None = None) -> Flight:
    """Fly ``scenario`` (a name of ``mbd.scenarios()``, a .toml path or a Scenario) with ``controller``
    (a name of ``mbd.controllers()``; default the first registered). ``overrides``: qualified key -> value,
    as ``--set``; ``seed``: instead of the scenario's; ``plant``: ``truth`` or ``euler``; ``variant``:
    ``refined`` or ``literal``; ``backend``: ``casadi``, ``c``, ``c-float``, ``fmi2``, ``fmi3``; ``nominal``:
    a nominal-model parameter file."""
    _check_seed(seed)
    _check_overrides(overrides)
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    controller = controller if controller is not None else next(iter(CONTROLLERS))
    values = controller_values((controller,), variant, Path(nominal) if nominal else None,
                               {k: v for k, v in (overrides or {}).items()})[controller]
    run = FlightRun(sc, controller, values, plant, backends.get(backend), seed)
    res = run.result()
    res.meta["variant"] = variant
    return Flight(res, sc, run.values)


def _check_seed(seed) -> None:
    """None, or an integer in 0 .. 2^32-1 (not a bool, a float or a string): the command line's rule."""
    if seed is None:
        return
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise ModelError(f"seed: {seed!r} is not an integer (allowed: 0 .. {SEED_MAX})")
    if not 0 <= seed <= SEED_MAX:
        raise ModelError(f"seed: {seed} is outside the allowed 0 .. {SEED_MAX}")


def _check_overrides(overrides) -> None:
    if overrides is None:
        return
    if not isinstance(overrides, Mapping):
        raise ModelError(f"overrides: a {type(overrides).__name__}; allowed: a mapping of qualified key to value, "
                         f"as --set KEY=VALUE (e.g. {{'fpid_tde.m_bar': 0.5}})")
    for k in overrides:
        if not isinstance(k, str):
            raise ModelError(f"overrides: key {k!r} is not a string; allowed: qualified keys as --set "
                             f"(e.g. 'fpid_tde.m_bar')")


def compare(scenario: str | Path | Scenario = "hover_gusts", controllers=None, **kw) -> dict[str, Flight]:
    """The same scenario flown by each law (default: every registered law, the baseline first): law -> Flight
    (``kw`` as for ``fly``)."""
    if isinstance(controllers, str):       # 'tde' would be the controllers 't', 'd', 'e'
        raise ModelError(f"controllers = {controllers!r}: a string; allowed: a list of controller names "
                         f"({', '.join(CONTROLLERS)}), e.g. [{next(iter(CONTROLLERS))!r}]")
    return {c: fly(scenario, c, **kw) for c in run_order(controllers)}


def load(path: str | Path, scenario: str | Path | Scenario | None = None) -> Flight:
    """A flight from an NPZ of `mbd sil` (or ``Flight.save``); ``scenario`` when its file is not a
    scenario of the project (else found by the name recorded in the NPZ). A file that is not such an NPZ
    is a ModelError naming it."""
    res = _read_flight_npz(Path(path))
    meta = res.meta
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario or meta["scenario"])
    if sc.faults and meta.get("scenario") == sc.name:
        off = Path(path).stem.rsplit("_off", 1)
        if len(off) == 2:               # a flight of a sweep: its fault duration is in its name
            sc = sc.with_fault_duration(float(off[1]))
    return Flight(res, sc)


def _not_a_flight(head: bytes, exc: Exception) -> str:
    """What a file starting with ``head`` is instead of a flight NPZ (never numpy's hint to unpickle it)."""
    if head.startswith(b"PK"):
        if isinstance(exc, ValueError):   # a member numpy refuses: pickled objects, a damaged .npy header
            return "a member is pickled objects or a damaged array (pickled data is never loaded)"
        return "a damaged or truncated zip (NPZ)"
    if head.startswith(b"ULog"):
        return "a ULog file (read it with pyulog), not an NPZ"
    if head.startswith(b"\x93NUMPY"):
        return "a single .npy array, not an NPZ"
    return "not an NPZ (zip) file"


def _read_flight_npz(path: Path) -> SimResult:
    """The flight in an NPZ of `mbd sil` or ``Flight.save``; ModelError for anything else."""
    what = f"{path}: not a flight NPZ of mbd sil or Flight.save"
    with open_regular(path) as fh:
        head = fh.read(8)
        fh.seek(0)
        try:
            with np.load(fh, allow_pickle=False) as z:
                missing = [m for m in NPZ_MEMBERS if m not in z.files]
                if missing:
                    raise ModelError(f"{what} (no {', '.join(missing)})")
                meta = json.loads(str(z["meta"]))
                t, log = z["t"], z["log"]
                names, units = tuple(str(n) for n in z["names"]), tuple(str(u) for u in z["units"])
        except ModelError:
            raise
        except (AttributeError, zipfile.BadZipFile, EOFError, ValueError, OSError, KeyError, TypeError,
                zlib.error, struct.error) as exc:   # np.load returned an array, or the zip or a member is damaged
            raise ModelError(f"{what} ({_not_a_flight(head, exc)})") from None
    if not (isinstance(meta, dict) and "scenario" in meta and log.ndim == 2 and t.shape == (len(log),)
            and len(names) == len(units) == log.shape[1]):
        raise ModelError(f"{what} (its arrays or meta do not fit together)")
    return SimResult(t, log, names, units, np.zeros(0), float("nan"), meta)
