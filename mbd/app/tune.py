"""`make tune`: every registered law (or those of --controller) tuned by one optimiser, one cost, one budget.

The optimiser is CMA-ES (the ``cma`` package, seeded) in the normalised gain
space: every parameter of kind ``gain`` is searched over the interval and
scale declared beside it in the law (log or linear; the unit cube is the
bounds), limits are not tuned; it starts from the committed gains with a step
of 0.15 of each interval and the same population and budget for both
controllers. The cost is the same function of the same tuning flights
(models/tuning.py: TUNING_FLIGHTS on the nominal vehicle, SERVICE_FLIGHTS on
vehicles drawn from the service campaign's ranges with a seed of their own;
never the reported experiments) for every law:

    sum over flights of  |RMSE position| [m] + 0.01 * mean RMSE attitude [deg]
                       + 1.0 * mean motor-command increment [N]
                       + 1.0 * share of attitude steps with the mixer saturated
                       + 0.2 * descent + overshoot [m] + 0.2 * recovery time [s]
                         (shutdown flight; 5 if it does not recover)
                       + 20 per flight that loses the track (> 3 m) or touches the ground;
    a flight that goes non-finite costs 1000 instead.
"""
from __future__ import annotations

import math
import time

import numpy as np

from mbd.core import paths
from mbd.core.errors import ModelError
from mbd.core.inputfile import read_toml
from mbd.core.paramfile import write_params
from mbd.models.controllers import CONTROLLERS, run_order
from mbd.models.parameters import gain_table, gains_file, load_gains
from mbd.models.tuning import (
    BUDGET_EVALS,
    POPULATION,
    SERVICE_CAMPAIGN,
    SERVICE_FLIGHTS,
    SERVICE_SEED,
    TUNING_FLIGHTS,
)
from mbd.sim.feasibility import scenario_feasibility
from mbd.sim.flights import FlightRun
from mbd.sim.metrics import flight_metrics
from mbd.sim.scenario import load_scenario
from mbd.sim.values import controller_values

FAIL_PENALTY = 20.0
NON_FINITE_COST = 1e3


def search_space(controller: str) -> dict[str, tuple[float, float, str]]:
    """Qualified gain -> its declared tuning interval and scale."""
    return {k: p.tune for k, p in gain_table(controller).items() if p.kind == "gain"}


def flight_cost(m: dict) -> float:
    if not m["finite"]:
        return NON_FINITE_COST
    c = math.sqrt(m["rmse_x"] ** 2 + m["rmse_y"] ** 2 + m["rmse_z"] ** 2)
    c += 0.01 * (m["rmse_roll"] + m["rmse_pitch"] + m["rmse_yaw"]) / 3
    c += 1.0 * m["cmd_increment_N"]
    c += 1.0 * m["mixer_saturated_share"]
    if "descent" in m:
        c += 0.2 * m["descent"] + m["overshoot"]
        c += 0.2 * m["recovery_s"] if m.get("recovery_s") is not None else 5.0
    if m["max_error"] > 3.0 or m["min_z"] <= 0.0:
        c += FAIL_PENALTY
    return float(c)


def service_vehicles() -> list[tuple[str, dict[str, float]]]:
    """The off-nominal tuning flights: (maneuver, truth.* values) for every entry of SERVICE_FLIGHTS, each
    vehicle the next draw of the service campaign's truth-plant ranges under SERVICE_SEED that can fly the
    maneuver (the campaign's gusts, payload and sensor draws apply to its own scenarios only)."""
    from mbd.sim.campaign import design, drawn, parse_campaign
    from mbd.sim.campaign.draws import draw_values
    from mbd.sim.campaign.spec import campaign_path
    path = campaign_path(SERVICE_CAMPAIGN)
    wanted = [name for name, n in SERVICE_FLIGHTS for _ in range(n)]
    c = parse_campaign(dict(read_toml(path), seed=SERVICE_SEED, draws=16 * len(wanted)), str(path))
    u = design(c)
    ctrl, d, out = c.controllers[0], 0, []
    for name in wanted:
        sc = load_scenario(name)
        while True:
            if d == c.draws:
                raise ModelError(f"{path}: no feasible vehicle for tuning flight {name} in {c.draws} draws")
            vals = draw_values(c, sc, ctrl, drawn(c, u[d]))
            d += 1
            truth = {k: v for k, v in vals.items() if k.startswith("truth.")}
            if scenario_feasibility(sc, {k[6:]: v for k, v in truth.items()}).feasible:
                out.append((name, truth))
                break
    return out


def tuning_plan() -> list[tuple[str, dict[str, float] | None]]:
    """Every tuning flight as (scenario, draw): the nominal flights, then the service vehicles."""
    return [(name, None) for name in TUNING_FLIGHTS] + service_vehicles()


class Objective:
    """Cost of a gain set on the tuning flights (``flights``: scenario names or Scenarios, with the run's
    ``values``, default the committed files); signals computed once."""

    def __init__(self, controller: str, flights=None, values: dict | None = None):
        self.values = values if values is not None else controller_values((controller,))[controller]
        self.flights = []
        for item in tuning_plan() if flights is None else flights:
            name, draw = item if isinstance(item, tuple) else (item, None)
            run = FlightRun(load_scenario(name) if isinstance(name, str) else name, controller, self.values,
                            draw=draw)
            self.sim = run.sim
            self.flights.append((run.sc, run.values, run.exo(), run.x0))
        self.evals = 0

    def __call__(self, gains: dict[str, float]) -> float:
        self.evals += 1
        total = 0.0
        for sc, vals, exo, x0 in self.flights:
            res = self.sim.run(exo, self.sim.param_vector({**vals, **gains}), x0)
            total += flight_cost(flight_metrics(res, sc))
        return total


def _to_unit(space, gains):
    u = []
    for k, (lo, hi, sc) in space.items():
        v = min(max(gains[k], lo), hi)
        u.append((math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo)) if sc == "log" else (v - lo) / (hi - lo))
    return np.array(u)


def _from_unit(space, u):
    out = {}
    for (k, (lo, hi, sc)), x in zip(space.items(), np.clip(u, 0, 1)):
        out[k] = math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo))) if sc == "log" else lo + x * (hi - lo)
    return out


def optimise(controller: str, evals: int = BUDGET_EVALS, seed: int = 0, echo=print,
             objective: Objective | None = None) -> tuple[dict, float, float]:
    """(best gains, cost of the start, cost of the best) after ``evals`` evaluations (the start included)."""
    import cma

    space = search_space(controller)
    obj = objective or Objective(controller)
    x0 = _to_unit(space, obj.values)
    start_cost = obj(_from_unit(space, x0))
    best_u, best_c = x0.copy(), start_cost
    # cma's seed 0 means "from the clock": shift by one so every seed is reproducible
    es = cma.CMAEvolutionStrategy(x0, 0.15, {"bounds": [0.0, 1.0], "popsize": POPULATION, "seed": seed + 1,
                                             "verbose": -9, "tolfun": 0.0, "tolx": 0.0, "tolstagnation": 10**9,
                                             "tolflatfitness": 10**9})
    gen = 0
    while obj.evals < evals:
        cand = es.ask()
        n = min(len(cand), evals - obj.evals)
        costs = [obj(_from_unit(space, np.asarray(c))) for c in cand[:n]]
        if n < len(cand):               # the budget ends inside a generation: no update from a partial one
            i = int(np.argmin(costs))
            if costs[i] < best_c:
                best_c, best_u = float(costs[i]), np.asarray(cand[i]).copy()
            break
        es.tell(cand, costs)
        i = int(np.argmin(costs))
        if costs[i] < best_c:
            best_c, best_u = float(costs[i]), np.asarray(cand[i]).copy()
        gen += 1
        echo(f"  {controller}: generation {gen:2d}, {obj.evals:4d} evaluations, best cost {best_c:.4f}")
    return _from_unit(space, best_u), start_cost, best_c


def run_tune(controllers=None, evals=None, seed=0, write=True, echo=print) -> dict:
    """Tune ``controllers`` (default: every registered law) and rewrite their gains files (with ``write``:
    only files inside the project; a law installed as a package keeps its own)."""
    evals = BUDGET_EVALS if evals is None else evals
    if isinstance(evals, bool) or not isinstance(evals, int) or evals < 2:
        raise ModelError(f"--evals {evals!r}: allowed an integer >= 2 (the start and at least one candidate)")
    controllers = run_order(controllers)
    for ctrl in controllers if write else ():
        f = gains_file(ctrl).resolve()
        if not f.is_relative_to(paths.root()):
            raise ModelError(f"--controller {ctrl}: its gains file {f} is not in the project {paths.root()} "
                             f"(allowed: --dry-run, or a law whose gains file the project holds)")
    out = {}
    for ctrl in controllers:
        t0 = time.perf_counter()
        best, c0, c1 = optimise(ctrl, evals, seed, echo)
        kind = CONTROLLERS[ctrl]
        gains = {**load_gains(ctrl), **best}
        echo(f"{ctrl}: cost {c0:.4f} -> {c1:.4f} in {evals} evaluations ({time.perf_counter() - t0:.0f} s)")
        out[ctrl] = {"gains": gains, "start_cost": c0, "best_cost": c1}
        if write:
            old = {k: v.get("source", "") for k, v in _entries(ctrl).items()}
            sources = {k: (f"make tune (seed {seed}, {evals} evaluations, cost {c1:.4f})" if k in best
                           else old.get(k, "fixed")) for k in gains}
            drawn = ", ".join(f"{name} x {n}" for name, n in SERVICE_FLIGHTS)
            header = (f"{kind.label} gains. Written by `make tune` (mbd/app/tune.py): CMA-ES, "
                      f"{evals} evaluations,\nseed {seed}, on the tuning flights {', '.join(TUNING_FLIGHTS)} "
                      f"(nominal vehicle) and\n{drawn} (vehicles drawn from the {SERVICE_CAMPAIGN} campaign's "
                      f"ranges, seed {SERVICE_SEED}). Entries not tuned keep their source.")
            write_params(gains_file(ctrl), gain_table(ctrl), gains, sources, header)
    return out


def _entries(ctrl: str) -> dict[str, dict]:
    """The gains file's entries by qualified key (for their sources)."""
    data = read_toml(gains_file(ctrl))
    return {f"{blk}.{k}": e for blk, tbl in data.items() for k, e in tbl.items()}
