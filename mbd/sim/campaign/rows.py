"""The flights of one draw as rows: every scenario with every controller, its drawn values, failure flags
and metrics (a flight that raises is a row with its error, never a crash of the campaign).
"""
from __future__ import annotations

import math
import warnings
from typing import Any, Mapping

import numpy as np

from mbd.core.paramset import TRUTH, mismatch, section
from mbd.sim import feasibility
from mbd.sim.campaign.design import draw_seed, drawn
from mbd.sim.campaign.draws import draw_scenario, draw_values
from mbd.sim.campaign.spec import Campaign
from mbd.sim.flights import model_record, simulator
from mbd.sim.metrics import flight_metrics
from mbd.sim.result import SimResult
from mbd.sim.rollout import CASADI
from mbd.sim.scenario import Scenario, reference
from mbd.sim.signals import signals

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


def _metrics(res: SimResult, sc: Scenario, payload_t: float | None) -> dict:
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = flight_metrics(res, sc)
        m["rmse_pos"] = float(math.sqrt(m["rmse_x"] ** 2 + m["rmse_y"] ** 2 + m["rmse_z"] ** 2))
        if payload_t is not None:
            after = res.t >= payload_t
            zref = reference(sc, res.t)["pos"][:, 2]
            drop = zref[after] - res["p_z"][after]
            m["payload_drop"] = float(max(0.0, np.max(drop))) if drop.size else float("nan")
    for k, v in m.items():    # NaN and inf as null: a non-finite flight is flagged, its figures are unknown
        if isinstance(v, float) and not math.isfinite(v):
            m[k] = None
    return m


def fly_draw(c: Campaign, d: int, u: np.ndarray, scenarios=None, controllers=None, keep: bool = False):
    """Every flight of draw ``d`` (design row ``u``): rows, and with ``keep`` the SimResults.

    A flight that raises is a row with its error and ``failed``; it never stops the campaign.
    """
    dr = drawn(c, u)
    seed = draw_seed(c, d)
    rows, results = [], {}
    for sc0 in c.scenarios:
        if scenarios is not None and sc0.name not in scenarios:
            continue
        exo_cache: dict = {}
        for ctrl in c.controllers:
            if controllers is not None and ctrl not in controllers:
                continue
            row: dict[str, Any] = {"draw": d, "scenario": sc0.name, "controller": ctrl, "seed": seed}
            try:
                vals = draw_values(c, sc0, ctrl, dr)
                for k in c.keys_for(sc0.name):     # what was drawn, also when the scenario cannot be flown
                    row[k] = vals[k] if k in vals else dr[k]
                sc = draw_scenario(c, sc0, dr, vals[f"{TRUTH}.m"])
                if c.applies("payload", sc0.name):
                    row["payload.mass_kg"] = sc.data["payload"][-1]["mass_kg"]
                for k, v in mismatch(vals).items():
                    row[f"mismatch.{k}"] = v
                row.update(feasibility.scenario_feasibility(sc, section(vals, TRUTH)).row())   # from the truth alone
                sim = simulator(c.plant, ctrl, CASADI, vals)
                names = sim.loop.exo.names
                if names not in exo_cache:
                    exo_cache[names] = signals(sc, names, sim.loop.dt, seed)
                res = sim.run(exo_cache[names], sim.param_vector(vals),
                              sim.initial_state(vals, sc.start_position, sc.start_yaw))
                payload_t = sc.data["payload"][-1]["time_s"] if c.applies("payload", sc0.name) else None
                m = _metrics(res, sc, payload_t)
                flags = _failure_flags(m, sc)
                row.update(flags, error="", failed=_verdict(flags, "recovered" in m))
                row.update(m)
                if keep:
                    res.meta.update(scenario=sc.name, controller=ctrl, plant=c.plant, backend=CASADI.name, seed=seed,
                                    campaign=c.name, draw=d, drawn=dict(dr), model=model_record(vals),
                                    switches={k: sim.space.table[k].choice(v) for k, v in sim.switches.items()})
                    results[(sc0.name, ctrl)] = (sc, res)
            except Exception as exc:          # a recorded failure, never a crash of the campaign
                msg = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
                row.update(fail_nonfinite=False, fail_ground=False, fail_track=False, fail_recovery=False,
                           error=msg, failed=True)
            rows.append(row)
    return (rows, results) if keep else rows
