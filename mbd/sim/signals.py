"""The exogenous inputs of a scenario, one row per plant tick, generated in tick ranges.

A flight of an hour has 7.2 million ticks: its inputs are made chunk by chunk
as the rollout consumes them, and the rows do not depend on how the flight is
cut into chunks (tested). A run is a pure function of its scenario and seed:
the gusts and every sensor group draw from streams of their own (spawned from
the seed), so changing one part of a scenario leaves the others' draws alone.
"""
from __future__ import annotations

import math

import numpy as np

from mbd.core import libm
from mbd.core.errors import ModelError
from mbd.sim.scenario import GPS_PRESET, NOISE_GROUPS, Scenario, reference


class _Held:
    """Draws made every ``every`` ticks and held in between, made as far as they are asked for."""

    def __init__(self, rng: np.random.Generator, every: int, width: int, draw, gauss_markov: float = 0.0):
        self.rng, self.every, self.width, self.draw = rng, every, width, draw
        self.a = gauss_markov                      # first-order Gauss-Markov: w[k] = a w[k-1] + b v[k]
        self.b = math.sqrt(1 - gauss_markov * gauss_markov)
        self.start = 0                             # index of the first draw in buf
        self.buf = np.empty((0, width))
        self.last = None                           # the last (filtered) draw, for the recursion

    def _extend(self, upto: int) -> None:
        n_new = upto - (self.start + len(self.buf))
        if n_new <= 0:
            return
        w = self.draw(self.rng, (n_new, self.width))
        if self.a:                                 # in Python floats, a column at a time: the same IEEE
            a, b, cols = self.a, self.b, w.T.tolist()   # arithmetic as numpy's on a row, without two array
            for j, col in enumerate(cols):              # operations per draw
                prev = col[0] if self.last is None else a * self.last[j] + b * col[0]
                col[0] = prev
                for k in range(1, len(col)):
                    prev = col[k] = a * prev + b * col[k]
            self.last = [col[-1] for col in cols]
            w = np.array(cols).T
        self.buf = np.vstack([self.buf, w]) if len(self.buf) else w

    def rows(self, k0: int, k1: int, scale=None) -> np.ndarray:
        """Ticks k0 .. k1 - 1; ``scale`` = (std, offset): each draw times std plus offset (done before the
        draws are repeated over the ticks they hold: the same numbers, made once per draw)."""
        i0, i1 = k0 // self.every, (k1 - 1) // self.every + 1
        if i0 < self.start:
            raise ModelError("signals are made forward only: ask for tick ranges in order")
        drop = min(i0 - self.start, len(self.buf))                # what is behind, before drawing: less
        self.buf, self.start = self.buf[drop:], self.start + drop  # to stack the new draws to
        self._extend(i1)                                            # (a skipped range is drawn all the same)
        self.buf, self.start = self.buf[i0 - self.start:], i0
        held = self.buf[:i1 - i0]
        if scale is not None:
            held = held * scale[0] + scale[1]
        if self.every > 1:
            held = np.repeat(held, self.every, axis=0)
        off = k0 - i0 * self.every
        keep = i1 - 1 - i0                                         # the last draw may hold into the next range
        self.buf, self.start = self.buf[keep:], i1 - 1             # forget what is behind
        return held[off:off + (k1 - k0)]


_KNOWN = frozenset({f"ref_{k}_{a}" for k in ("pos", "vel", "acc") for a in "xyz"} | {"ref_psi", "payload_dm"}
                   | {f"gust_{a}" for a in "xyz"} | {n for names in NOISE_GROUPS.values() for n in names})
_MOTOR = ("motor_on_", "motor_ok_", "motor_stuck_")


def _uniform(lo, hi):
    return lambda rng, shape: rng.uniform(lo, hi, shape)


def _normal(rng, shape):
    return rng.standard_normal(shape)


class Signals:
    """``rows(k0, k1)``: the exogenous inputs of ticks k0 .. k1 - 1, columns in ``exo_names`` order."""

    def __init__(self, sc: Scenario, exo_names: tuple[str, ...], dt: float, seed: int | None = None):
        self.sc, self.names, self.dt = sc, tuple(exo_names), dt
        self.n_ticks = int(round(sc.duration_s / dt))
        self.next_k = 0
        seed = sc.seed if seed is None else seed
        ss_gust, ss_noise = np.random.SeedSequence(seed).spawn(2)
        gust = sc.data.get("gust", {})
        self.gust = None
        if gust.get("enabled", False):
            rnd = float(gust.get("random_N", 1.0))
            every = max(1, int(round(float(gust.get("hold_s", 0.1)) / dt)))
            self.gust = (np.asarray(gust.get("mean_N", [1.8, 1.8, 1.4]), dtype=float),
                         np.asarray(gust.get("amplitude_N", [0.1, 0.1, 0.075]), dtype=float),
                         float(gust.get("omega_rad_s", 1.0)),
                         _Held(np.random.Generator(np.random.PCG64(ss_gust)), every, 3, _uniform(-rnd, rnd)))
        sensors = sc.data.get("sensors", {})
        groups = dict(GPS_PRESET) if sensors.get("preset", "none") == "gps" else {}
        for g in NOISE_GROUPS:
            if g in sensors:
                groups[g] = {**GPS_PRESET[g], **sensors[g]}
        self.noise = {}
        for (g, names), ss in zip(NOISE_GROUPS.items(), ss_noise.spawn(len(NOISE_GROUPS))):
            spec = groups.get(g)
            if spec is None:
                continue
            every = max(1, int(round(spec["hold_s"] / dt)))
            tau = spec.get("tau_s", 0.0)
            a = math.exp(-every * dt / tau) if tau > 0 else 0.0
            self.noise[g] = (names, np.asarray(spec["std"], dtype=float), np.asarray(spec["offset"], dtype=float),
                             _Held(np.random.Generator(np.random.PCG64(ss)), every, 3, _normal, a))
        missing = [nm for nm in self.names if nm not in _KNOWN and not nm.startswith(_MOTOR)]
        if missing:
            raise ModelError(f"scenario '{sc.name}': no signal for exogenous input(s) {missing}")
        self._col = {nm: j for j, nm in enumerate(self.names)}
        # every motor of the airframe runs (and is known to) unless a fault stops it
        self._ones = [j for j, nm in enumerate(self.names) if nm.startswith(("motor_on_", "motor_ok_"))]

    def rows(self, k0: int, k1: int) -> np.ndarray:
        if k0 < self.next_k:
            raise ModelError(f"signals are made forward only: ticks {k0}.. asked for after ..{self.next_k}")
        self.next_k = k1
        sc, n = self.sc, k1 - k0
        # each input made into its columns of the chunk (exo_names order), three at a time where they sit
        # side by side; no column dict to stack: at 2 kHz that cost as much as the rollout
        out = np.zeros((n, len(self.names)))
        t = np.arange(k0, k1) * self.dt
        ref = reference(sc, t)
        for kind in ("pos", "vel", "acc"):
            self._put(out, tuple(f"ref_{kind}_{a}" for a in "xyz"), ref[kind])
        self._put(out, ("ref_psi",), ref["psi"][:, None])
        if self.gust is not None:
            mean, amp, w, held = self.gust
            d = held.rows(k0, k1)
            self._put(out, ("gust_x", "gust_y", "gust_z"), mean + amp * libm.sin(w * t)[:, None] + d)
        for j in self._ones:
            out[:, j] = 1.0
        for f in sc.faults:
            end = f["start_s"] + f["duration_s"]
            m = (t >= f["start_s"]) & (t < end)
            told = (t >= f["start_s"] + f["detect_s"]) & (t < end) if "detect_s" in f else np.zeros(n, dtype=bool)
            for mot in f["motors"]:
                if f"motor_on_{mot}" in self._col:
                    out[m, self._col[f"motor_on_{mot}"]] = 0.0
                if f"motor_stuck_{mot}" in self._col:
                    out[m, self._col[f"motor_stuck_{mot}"]] = f.get("fraction", 0.0)
                if f"motor_ok_{mot}" in self._col:
                    out[told, self._col[f"motor_ok_{mot}"]] = 0.0
        if sc.data.get("payload"):
            dm = np.zeros(n)
            for ev in sc.data["payload"]:
                dm[t >= ev["time_s"]] += ev["mass_kg"]
            self._put(out, ("payload_dm",), dm[:, None])
        for g, names in NOISE_GROUPS.items():
            if g in self.noise:
                _, std, offset, held = self.noise[g]
                self._put(out, names, held.rows(k0, k1, (std, offset)))
        return out

    def _put(self, out: np.ndarray, names: tuple[str, ...], block) -> None:
        """``block`` (n, len(names)), or a number, into the columns of ``names`` that the loop takes."""
        # column by column also where they sit side by side: numpy copies a long column faster than
        # a block of short rows (measured: 29 against 50 us for 10 000 x 3)
        for i, nm in enumerate(names):
            j = self._col.get(nm)
            if j is not None:
                out[:, j] = block if np.isscalar(block) else block[:, i]

    def chunks(self, size: int):
        """(k0, rows) for consecutive ranges of ``size`` ticks over the whole flight."""
        for k0 in range(0, self.n_ticks, size):
            k1 = min(k0 + size, self.n_ticks)
            yield k0, self.rows(k0, k1)


def signals(sc: Scenario, exo_names: tuple[str, ...], dt: float, seed: int | None = None) -> np.ndarray:
    """Every exogenous input of the whole flight, one row per plant tick (Signals.rows(0, n))."""
    gen = Signals(sc, exo_names, dt, seed)
    return gen.rows(0, gen.n_ticks)
