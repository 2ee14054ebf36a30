"""A flight's figures and files do not depend on the CPU's numpy: the trigonometric functions are the C library's.

numpy's float64 arctan2, arcsin and arccos are its own vectorised approximations on AVX-512 machines and the C
library's on others; the pinned `make sil` figures of one machine differed from another's in their last digits.
mbd.core.libm calls the C library on every machine. The second test stands in for a machine whose numpy rounds
differently: numpy's functions are made one unit in the last place off, and nothing a flight reports moves.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mbd.app.writers.ulog import write_flight_ulog
from mbd.core import libm
from mbd.core.paramset import TRUTH, section
from mbd.sim import feasibility
from mbd.sim.flights import FlightRun
from mbd.sim.metrics import flight_metrics
from mbd.sim.scenario import load_scenario
from mbd.sim.signals import signals
from mbd.sim.values import controller_values

SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 1e-300, -1e-300, 5e-324, 1e300, -1e300, math.inf, -math.inf, math.nan,
           math.pi, -math.pi, math.pi / 2, 1 + 2 ** -52, -(1 + 2 ** -52), 1e22, 2.0 ** 1000]


def _bits(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.int64)


def test_each_function_is_the_c_librarys_bit_for_bit():
    rng = np.random.default_rng(20261223)
    x = np.concatenate([SPECIAL, rng.uniform(-1, 1, 20000), rng.normal(0, 50, 20000), 10.0 ** rng.uniform(-20, 20, 5000)])
    y = rng.permutation(x)
    for ours, c in ((libm.sin, math.sin), (libm.cos, math.cos), (libm.arcsin, math.asin), (libm.arccos, math.acos)):
        want = []
        for v in x:
            try:
                want.append(c(v))
            except ValueError:                 # Python refuses what C answers with NaN (asin(2), sin(inf))
                want.append(math.nan)
        got, want = ours(x), np.array(want)
        same = (_bits(got) == _bits(want)) | (np.isnan(got) & np.isnan(want))
        assert same.all(), (ours.__name__, x[~same][:5])
    got = libm.arctan2(y, x)
    want = np.array([math.atan2(a, b) for a, b in zip(y, x)])
    same = (_bits(got) == _bits(want)) | (np.isnan(got) & np.isnan(want))
    assert same.all(), y[~same][:5]


def test_shapes_scalars_and_strided_views_as_numpy():
    a = np.arange(12.0).reshape(3, 4) / 7
    assert libm.sin(a[:, 1]).tolist() == [math.sin(v) for v in a[:, 1]]            # a strided column
    assert libm.arctan2(a[:, :1], a[0]).shape == (3, 4)                               # broadcast
    assert libm.arctan2(a[:, :1], a[0])[2, 3] == math.atan2(a[2, 0], a[0, 3])
    assert libm.cos(0.25) == math.cos(0.25) and np.ndim(libm.cos(0.25)) == 0
    assert libm.arctan2(1.0, -2.0) == math.atan2(1.0, -2.0) and np.ndim(libm.arctan2(1.0, -2.0)) == 0
    assert libm.arcsin(np.zeros(0)).shape == (0,)


def _one_ulp_off(fn):
    def off(*args, **kw):
        return np.nextafter(fn(*args, **kw), np.inf)
    return off


def _flight_outputs(tmp_path, tag):
    """Inputs, log, metrics, feasibility and ULog bytes of two short flights: gusts and a spiral reference."""
    out = []
    for name in ("hover_gusts", "spiral"):
        sc = dataclasses.replace(load_scenario(name), duration_s=3.0)
        vals = controller_values(("tde",))["tde"]
        run = FlightRun(sc, "tde", vals)
        res = run.result()
        exo = signals(sc, run.sim.loop.exo.names, run.sim.loop.dt)
        feas = feasibility.scenario_feasibility(sc, section(run.values, TRUTH)).row()
        path = write_flight_ulog(tmp_path / f"{tag}_{name}.ulg", res, sc, run.values)
        out.append((exo.tobytes(), res.log.tobytes(), repr(flight_metrics(res, sc)), repr(feas), path.read_bytes()))
    return out


def test_figures_do_not_move_with_numpys_trigonometry(tmp_path, monkeypatch):
    before = _flight_outputs(tmp_path, "before")
    for f in ("sin", "cos", "arcsin", "arccos", "arctan2"):
        monkeypatch.setattr(np, f, _one_ulp_off(getattr(np, f)))
    assert np.sin(0.5) != math.sin(0.5)                    # the stand-in for another machine's numpy is in place
    after = _flight_outputs(tmp_path, "after")
    parts = ("inputs", "log", "metrics", "feasibility", "ULog")
    for (name, b), a in zip(zip(("hover_gusts", "spiral"), before), after):
        for part, x, y in zip(parts, b, a):
            assert x == y, f"{name}: the {part} moved with numpy's trigonometric functions"


@pytest.mark.parametrize("fn", [libm.sin, libm.arctan2])
def test_no_numpy_warning_state_is_needed(fn):
    # NaN and infinity in, NaN out, no exception: a non-finite flight's metrics are computed as before
    args = (np.array([math.nan, math.inf, 1.0]),) * (2 if fn is libm.arctan2 else 1)
    r = fn(*args)
    assert math.isnan(r[0]) and r[2] == (math.sin(1.0) if fn is libm.sin else math.atan2(1.0, 1.0))
