"""Fly one scenario with one controller: the shared path of sil, tune and bench."""
from __future__ import annotations

from functools import lru_cache

from mbd.blocks import ModelError
from mbd.models.vehicle import VEHICLE_PARAMS
from mbd.scenario import Scenario, signals
from mbd.simulate import SimResult, Simulator


@lru_cache(maxsize=None)
def simulator(plant: str = "truth", controller: str = "tde", backend: str = "casadi") -> Simulator:
    """One compiled simulator per (plant, controller, backend), built on first use."""
    return Simulator(plant, controller, backend=backend)


def scenario_vehicle(sc: Scenario, vehicle: dict[str, float]) -> dict[str, float]:
    """Vehicle values with the scenario's ``plant_overrides`` applied and checked."""
    out = dict(vehicle)
    table = {p.name: p for p in VEHICLE_PARAMS}
    for k, v in sc.data.get("plant_overrides", {}).items():
        if k not in table:
            raise ModelError(f"scenario '{sc.name}': plant_overrides.{k} is not a vehicle parameter "
                             f"(allowed: {', '.join(table)})")
        out[k] = table[k].check(v, f"scenario '{sc.name}' plant_overrides")
    return out


def fly(sim: Simulator, sc: Scenario, vehicle: dict[str, float], gains: dict[str, float],
        variant: str = "refined", overrides: dict[str, float] | None = None, seed: int | None = None,
        progress=None) -> SimResult:
    veh = scenario_vehicle(sc, vehicle)
    exo = signals(sc, sim.loop.exo.names, sim.loop.dt, seed)
    params = sim.param_vector(veh, gains, variant, overrides)
    x0 = sim.initial_state(veh, sc.start_position, sc.start_yaw)
    res = sim.run(exo, params, x0, progress)
    res.meta.update(scenario=sc.name, controller=sim.controller, plant=sim.plant_kind, variant=variant,
                    backend=sim.backend,
                    seed=sc.seed if seed is None else seed)
    return res
