"""One draw of a campaign made concrete: the scenario as flown and each controller's values.

The drawn scenario quantities (gust, sensors, payload step, motor shutdown) change a copy of the
scenario, checked as a scenario file is; the drawn truth.* / nominal.* values go through the one
assembly of a flight's values (mbd.sim.values.flight_values: files < variant < [set] < scenario < draw).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from mbd.core.paramset import NOMINAL, TRUTH
from mbd.models.airframe import n_motors
from mbd.sim.campaign.spec import Campaign
from mbd.sim.scenario import GPS_PRESET, NOISE_GROUPS, Scenario, parse_scenario
from mbd.sim.values import flight_values


def _rot(v, ang):
    c, s = math.cos(ang), math.sin(ang)
    return [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]


def draw_scenario(c: Campaign, sc: Scenario, dr: Mapping[str, Any], truth_m: float) -> Scenario:
    """The scenario as flown in a draw: gusts, sensors, payload and motor shutdown drawn."""
    data = {k: (dict(v) if isinstance(v, dict) else list(v) if isinstance(v, list) else v)
            for k, v in sc.data.items()}
    g = {k.split(".", 1)[1]: v for k, v in dr.items() if k.startswith("gust.")}
    if g and c.applies("gust", sc.name):
        gust = dict(data.get("gust", {}), enabled=True)
        mean = list(gust.get("mean_N", [1.8, 1.8, 1.4]))
        amp = list(gust.get("amplitude_N", [0.1, 0.1, 0.075]))
        heading = math.atan2(mean[1], mean[0])
        if "direction_deg" in g:
            turn = math.radians(g["direction_deg"]) - heading
            mean, amp, heading = _rot(mean, turn), _rot(amp, turn), heading + turn
        if "magnitude_N" in g:
            mean = [g["magnitude_N"] * math.cos(heading), g["magnitude_N"] * math.sin(heading), mean[2]]
        gust.update(mean_N=mean, amplitude_N=amp)
        if "random_N" in g:
            gust["random_N"] = g["random_N"]
        data["gust"] = gust
    s = {k.split(".", 1)[1]: v for k, v in dr.items() if k.startswith("sensors.")}
    if s and c.applies("sensors", sc.name):
        sensors = dict(data.get("sensors", {}))
        if "preset" in s:
            sensors["preset"] = s["preset"]
        if "scale" in s:
            k = s["scale"]
            for grp in NOISE_GROUPS:
                if sensors.get("preset", "none") == "gps" or grp in sensors:
                    spec = {**GPS_PRESET[grp], **sensors.get(grp, {})}
                    spec["std"] = [k * x for x in spec["std"]]
                    spec["offset"] = [k * x for x in spec["offset"]]
                    sensors[grp] = spec
        data["sensors"] = sensors
    if c.applies("payload", sc.name):
        mass = dr["payload.mass_kg"] if "payload.mass_kg" in dr else dr["payload.mass_share"] * truth_m
        data["payload"] = list(data.get("payload", [])) + [{"time_s": dr["payload.time_s"], "mass_kg": mass}]
    if c.applies("motor_fault", sc.name):
        faults = [dict(f) for f in sc.faults] or [{"start_s": 0.0, "duration_s": 0.0, "motors": list(range(1, n_motors() + 1))}]
        if c.fault_motors:
            faults[0]["motors"] = list(c.fault_motors)
        for q in ("start_s", "duration_s", "detect_s", "fraction"):
            if f"motor_fault.{q}" in dr:
                faults[0][q] = dr[f"motor_fault.{q}"]
        if "motor_fault.motor" in dr:          # a number outside the airframe's motors: parse_scenario names it
            faults[0]["motors"] = [int(round(dr["motor_fault.motor"]))]
        data["motor_fault"] = faults
    out = parse_scenario(data, f"{c.where}: scenario '{sc.name}' as drawn", truth_m)    # the drawn vehicle's mass
    out.path = sc.path
    return out


def draw_values(c: Campaign, sc: Scenario, controller: str, dr: Mapping[str, Any]) -> dict[str, float]:
    """A controller's values in a draw: its campaign values (files, variant, ``set``), the scenario's
    plant_overrides, then the drawn truth.* / nominal.* values (relative ones as factors)."""
    params = {k: v for k, v in dr.items() if k.split(".")[0] in (TRUTH, NOMINAL)}
    relative = {k for k in params if (c.dists[c.dists[k].same_as] if c.dists[k].kind == "same_as"
                                      else c.dists[k]).relative}
    return flight_values(c.values[controller], sc, params, relative, f"{c.where}: vary")
