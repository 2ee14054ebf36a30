"""Where parameter values come from, under qualified keys (mbd.core.paramset).

- ``truth.*``: the project's vehicle file (``[tool.mbd] vehicle``, else the built-in
  models/params/vehicle.toml) and its airframe's geometry (``rotor_<i>_*``; a ``thrust_scale_<i>`` the
  file does not give is 1), changed by a
  scenario's ``plant_overrides`` and ``--set truth.*``;
- ``nominal.*``: what the controllers believe: by default the vehicle file's
  values of the nominal-model keys, or a nominal-model file (any subset of
  those keys), changed by ``--set nominal.*``;
- ``<block>.*``: the law's gains file (gains and limits; the registry's
  ``Law.gains``), its switches at their defaults, then the variant's values.
"""
from __future__ import annotations

from pathlib import Path

from mbd.core import paths
from mbd.core.errors import ModelError
from mbd.core.paramfile import load_params
from mbd.core.params import Param
from mbd.core.paramset import NOMINAL, TRUTH, ParamSpace
from mbd.models.airframe import VEHICLE_FILE, vehicle_file
from mbd.models.airframe import current as current_airframe
from mbd.models.controllers import CONTROLLERS
from mbd.models.variants import VARIANTS
from mbd.models.vehicle import PLANTS, nominal_params, vehicle_params, vehicle_table

PARAMS_DIR = paths.package_dir("mbd.models") / "params"     # the built-in files (package data)


def load_vehicle(path: Path | None = None) -> dict[str, float]:
    """The vehicle's physical values by plain name (the truth plant's): ``path``, else the project's file,
    with the airframe's geometry."""
    path = path or vehicle_file()
    table = vehicle_table()
    geometry = current_airframe().values()
    file_table = {k: p for k, p in table.items() if k not in geometry}
    out = load_params(path, file_table, require_all=False, skip=("airframe",))
    missing = [k for k in file_table if k not in out and not k.startswith("thrust_scale_")]
    if missing:
        raise ModelError(f"{path}: missing parameter(s) {', '.join(missing)}")
    out.update({k: 1.0 for k in file_table if k not in out})
    out.update(geometry)
    return {k: out[k] for k in table}


def load_nominal(path: Path | None = None, vehicle: dict[str, float] | None = None) -> dict[str, float]:
    """The controllers' nominal model by plain name: the vehicle's values, then a nominal file's."""
    vehicle = vehicle if vehicle is not None else load_vehicle()
    params = nominal_params()
    out = {p.name: vehicle[p.name] for p in params}
    if path is not None:
        out.update(load_params(path, {p.name: p for p in params}, require_all=False))
    return out


def gain_table(controller: str) -> dict[str, Param]:
    """What a gains file gives: every gain and limit of the controller's blocks, qualified."""
    return {f"{b.name}.{p.name}": p for b in CONTROLLERS[controller].blocks() for p in b.params
            if p.kind in ("gain", "limit")}


def gains_file(controller: str) -> Path:
    return CONTROLLERS[controller].gains_file


def load_gains(controller: str, path: Path | None = None) -> dict[str, float]:
    return load_params(path or gains_file(controller), gain_table(controller))


@paths.per_project
def space(controller: str) -> ParamSpace:
    """Every key a flight of ``controller`` accepts (truth.*, nominal.*, its blocks'); built once per process
    (building it builds the controller's CasADi blocks). Shared: read it, never change it."""
    return ParamSpace.of(vehicle_params(), nominal_params(), CONTROLLERS[controller].blocks())


def variant_values(controller: str, variant: str) -> dict[str, float]:
    if variant not in VARIANTS:
        raise ModelError(f"unknown variant '{variant}' (allowed: {', '.join(VARIANTS)})")
    sp = space(controller)
    blocks = {b.name for b in CONTROLLERS[controller].blocks()}
    return {k: sp.parse(k, v, f"variant '{variant}'") for k, v in VARIANTS[variant].items()
            if k.split(".")[0] in blocks}


def default_values(controller: str, variant: str = "refined", vehicle: dict[str, float] | None = None,
                   nominal: dict[str, float] | None = None, gains: dict[str, float] | None = None) -> dict:
    """Every value of a flight of ``controller`` before scenario and command-line changes."""
    vehicle = vehicle if vehicle is not None else load_vehicle()
    nominal = nominal if nominal is not None else load_nominal(vehicle=vehicle)
    values = {f"{TRUTH}.{k}": v for k, v in vehicle.items()}
    values.update({f"{NOMINAL}.{k}": v for k, v in nominal.items()})
    values.update(gains if gains is not None else load_gains(controller))
    for b in CONTROLLERS[controller].blocks():
        for p in b.switches:
            values[f"{b.name}.{p.name}"] = p.default
    values.update(variant_values(controller, variant))
    return values


__all__ = ["PARAMS_DIR", "VEHICLE_FILE", "PLANTS", "vehicle_file", "load_vehicle", "load_nominal", "gain_table",
           "gains_file", "load_gains", "space", "variant_values", "default_values"]
