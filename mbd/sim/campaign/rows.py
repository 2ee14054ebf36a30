"""The flights of one draw as rows: every scenario with every controller, its drawn values, failure flags
and metrics (a flight that raises is a row with its error, never a crash of the campaign).
"""
from __future__ import annotations

import math
import warnings
from typing import Any, Mapping

import numpy as np

from mbd.core.errors import ModelError
from mbd.core.paramset import TRUTH, mismatch, section
from mbd.sim import feasibility
from mbd.sim.campaign.design import draw_seed, drawn
from mbd.sim.campaign.draws import draw_scenario, draw_values
from mbd.sim.campaign.spec import Campaign
from mbd.sim.flights import FlightRun
from mbd.sim.metrics import FlightMetrics
from mbd.sim.result import SimResult
from mbd.sim.rollout import CASADI
from mbd.sim.scenario import Scenario, reference

HIGHER_IS_BETTER = {"min_z", "track_loss_s"}


def _failure_flags(m: dict, sc: Scenario) -> dict[str, bool]:
    """What went wrong: non-finite, ground contact (from the air), track lost, not recovered."""
    min_z = m.get("min_z")
    ground = (sc.start_position[2] > 0 and min_z is not None and min_z <= 0.0) or bool(m.get("ground_contact"))
    return {"fail_nonfinite": not m.get("finite", False), "fail_ground": bool(ground),
            "fail_track": m.get("track_loss_s") is not None,
            "fail_recovery": "recovered" in m and not m["recovered"]}


def _verdict(flags: Mapping[str, bool], fault_scenario: bool) -> bool:
    """A fault scenario fails when the flight does not recover (a track loss that settles is a recovery);
    any other when it loses the track; both when non-finite or on the ground."""
    return (flags["fail_nonfinite"] or flags["fail_ground"] or flags["fail_recovery"]
            or (flags["fail_track"] and not fault_scenario))


class _PayloadDrop:
    """The deepest sag below the reference height after the payload step [m], chunk by chunk."""

    def __init__(self, sc: Scenario, names, t_step: float):
        self.sc, self.t_step, self.iz = sc, t_step, list(names).index("p_z")
        self.peak, self.seen = -math.inf, False

    def add(self, t: np.ndarray, log: np.ndarray) -> None:
        after = t >= self.t_step
        if after.any():
            drop = reference(self.sc, t[after])["pos"][:, 2] - log[after, self.iz]
            self.peak = float(np.max((self.peak, np.max(drop))))    # NaN, once seen, stays
            self.seen = True

    def result(self) -> float:
        return float(max(0.0, self.peak)) if self.seen else float("nan")


class _Flight:
    """One flight of a draw, streamed: its metrics fed chunk by chunk (a flight of an hour never sits in
    memory), and with ``keep`` its log kept for a re-flown draw's files."""

    def __init__(self, c: Campaign, sc: Scenario, ctrl: str, vals: dict, seed: int, payload_t, keep: bool):
        self.run = FlightRun(sc, ctrl, vals, c.plant, CASADI, seed, assembled=True)
        self.metrics = FlightMetrics(sc, self.run.names)
        self.drop = _PayloadDrop(sc, self.run.names, payload_t) if payload_t is not None else None
        self.kept = [] if keep else None

    def add(self, k0: int, exo: np.ndarray) -> None:
        t, log = self.run.advance(k0, exo)
        self.metrics.add(t, log)
        if self.drop:
            self.drop.add(t, log)
        if self.kept is not None:
            self.kept.append((t, log))

    def result(self) -> dict:
        m = self.metrics.result()
        m["rmse_pos"] = float(math.sqrt(m["rmse_x"] ** 2 + m["rmse_y"] ** 2 + m["rmse_z"] ** 2))
        if self.drop:
            m["payload_drop"] = self.drop.result()
        for k, v in m.items():    # NaN and inf as null: a non-finite flight is flagged, its figures are unknown
            if isinstance(v, float) and not math.isfinite(v):
                m[k] = None
        return m

    def sim_result(self) -> SimResult:
        run = self.run
        res = SimResult(np.concatenate([t for t, _ in self.kept]), np.vstack([lg for _, lg in self.kept]),
                        run.names, run.units, run.final_state, run.run_s)
        res.meta.update(run.meta)
        return res


def _setup(c: Campaign, sc0: Scenario, ctrl: str, dr: Mapping[str, Any], row: dict, memo: dict | None = None):
    """The flight's values and its scenario as drawn, their columns put in ``row``; a ModelError when the
    simulator refuses the drawn set-up (a refused draw: not flown). ``memo``: one per draw; the controllers
    of a draw fly the same vehicle, so its scenario and feasibility (from the truth alone) are made once."""
    vals = draw_values(c, sc0, ctrl, dr)
    for k in c.keys_for(sc0.name):     # what was drawn, also when the scenario cannot be flown
        row[k] = vals[k] if k in vals else dr[k]
    truth = section(vals, TRUTH)
    key = (sc0.name, tuple(truth.items()))
    made = memo.get(key) if memo is not None else None
    if made is None:
        sc = draw_scenario(c, sc0, dr, vals[f"{TRUTH}.m"])
        made = (sc, feasibility.scenario_feasibility(sc, truth).row())
        if memo is not None:
            memo[key] = made
    sc, feasible = made
    if c.applies("payload", sc0.name):
        row["payload.mass_kg"] = sc.data["payload"][-1]["mass_kg"]
    for k, v in mismatch(vals).items():
        row[f"mismatch.{k}"] = v
    row.update(feasible)
    return vals, sc


def _error(exc: Exception) -> str:
    return " ".join(f"{type(exc).__name__}: {exc}".split())[:300]


NOT_FLOWN = dict(fail_nonfinite=False, fail_ground=False, fail_track=False, fail_recovery=False)


def fly_draw(c: Campaign, d: int, u: np.ndarray, scenarios=None, controllers=None, keep: bool = False):
    """Every flight of draw ``d`` (design row ``u``): rows, and with ``keep`` the SimResults.

    The controllers of a scenario fly side by side, chunk by chunk, on the same inputs (made once).
    A drawn set-up the simulator refuses is a row with ``refused`` and its reason in ``error`` (not
    flown, not a failure); a flight that raises is a row with its error and ``failed``. Neither stops
    the campaign.
    """
    dr = drawn(c, u)
    seed = draw_seed(c, d)
    rows, results, memo = [], {}, {}
    for sc0 in c.scenarios:
        if scenarios is not None and sc0.name not in scenarios:
            continue
        flights: dict[str, tuple[dict, Scenario, _Flight]] = {}
        for ctrl in c.controllers:
            if controllers is not None and ctrl not in controllers:
                continue
            row: dict[str, Any] = {"draw": d, "scenario": sc0.name, "controller": ctrl, "seed": seed}
            rows.append(row)
            try:
                vals, sc = _setup(c, sc0, ctrl, dr, row, memo)
            except ModelError as exc:         # the drawn vehicle or environment cannot be flown
                row.update(NOT_FLOWN, error=_error(exc), failed=False, refused=True)
                continue
            except Exception as exc:          # a recorded failure, never a crash of the campaign
                row.update(NOT_FLOWN, error=_error(exc), failed=True, refused=False)
                continue
            payload_t = sc.data["payload"][-1]["time_s"] if c.applies("payload", sc0.name) else None
            try:
                flights[ctrl] = (row, sc, _Flight(c, sc, ctrl, vals, seed, payload_t, keep))
            except Exception as exc:
                row.update(NOT_FLOWN, error=_error(exc), failed=True, refused=False)
        _fly_side_by_side(flights)
        for ctrl, (row, sc, fl) in flights.items():
            if "error" in row:
                continue
            try:
                m = fl.result()
            except Exception as exc:
                row.update(NOT_FLOWN, error=_error(exc), failed=True, refused=False)
                continue
            flags = _failure_flags(m, sc)
            row.update(flags, error="", failed=_verdict(flags, "recovered" in m), refused=False)
            row.update(m)
            if keep:
                res = fl.sim_result()
                res.meta.update(campaign=c.name, draw=d, drawn=dict(dr))
                results[(sc0.name, ctrl)] = (sc, res)
    return (rows, results) if keep else rows


def draw_flights(c: Campaign, d: int, u: np.ndarray):
    """(scenario, controller, FlightRun) of every flight of draw ``d`` whose set-up the simulator accepts:
    the flights fly_draw flies, to be flown alone (mbd campaign --bench)."""
    dr, seed = drawn(c, u), draw_seed(c, d)
    for sc0 in c.scenarios:
        for ctrl in c.controllers:
            try:
                vals, sc = _setup(c, sc0, ctrl, dr, {})
            except ModelError:
                continue
            yield sc0.name, ctrl, FlightRun(sc, ctrl, vals, c.plant, CASADI, seed, assembled=True)


def _fly_side_by_side(flights: dict) -> None:
    """Fly every flight chunk by chunk; flights with the same inputs share each chunk of them. A flight
    that raises gets its error in its row and stops; the others fly on."""
    groups: dict = {}
    for ctrl, (row, sc, fl) in flights.items():
        run = fl.run
        groups.setdefault((run.signals.names, run.sim.loop.dt, run.chunk_ticks), []).append(ctrl)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for members in groups.values():
            gen = flights[members[0]][2].run.signals
            live = list(members)
            for k0, exo in gen.chunks(flights[members[0]][2].run.chunk_ticks):
                for ctrl in list(live):
                    row, _, fl = flights[ctrl]
                    try:
                        fl.add(k0, exo)
                    except Exception as exc:
                        row.update(NOT_FLOWN, error=_error(exc), failed=True, refused=False)
                        live.remove(ctrl)
                if not live:
                    break
