"""A flight's parameter values, assembled in one place with one precedence rule (later layers win):

    files  <  variant  <  --set  <  scenario  <  campaign draw

- files: ``truth.*`` from the vehicle file; ``nominal.*`` from the vehicle file or a nominal-model
  file; ``<block>.*`` from the controller's gains file, its switches at their defaults;
- variant: the named variant's values (``refined`` / ``literal``: the section 4a switches);
- ``--set``: the run's assignments by qualified key (a campaign's ``[set]`` is its ``--set``);
  ``airframe.<p>`` (a rotor's geometry, ``rotor_<i>_px/py/pz/km``) sets the airframe itself, ``truth.<p>``
  and ``nominal.<p>`` alike (a ``truth.`` or ``nominal.`` key of its own wins); ``airframe`` names the
  airframe of the run, chosen before any model is built (the command line reads it with ``--airframe``);
- scenario: its ``plant_overrides`` (``truth.*`` only: what the controllers believe is not a scenario's);
- campaign draw: the drawn ``truth.*`` / ``nominal.*`` values; a relative one is a factor on the
  value the layers below give.

``controller_values`` makes the first three layers, once per run for each controller;
``flight_values`` puts a flight's scenario and draw on top. Every path that flies (sil, campaign,
tune, cosim, bench, the PIL's records, the HIL, the Python API) flies ``flight_values``.
"""
from __future__ import annotations

from typing import Collection, Iterable, Mapping

from mbd.core.errors import ModelError, unknown_key
from mbd.core.paramset import NOMINAL, TRUTH, ParamSpace
from mbd.models import airframe
from mbd.models.controllers import CONTROLLERS
from mbd.models.parameters import default_values, load_nominal, load_vehicle, space
from mbd.models.vehicle import nominal_params, vehicle_params
from mbd.sim.scenario import Scenario



def _drawable() -> ParamSpace:
    """What a draw may set: the truth plant and the nominal model (the same keys for every controller)."""
    return ParamSpace.of(vehicle_params(), nominal_params(), ())


def apply_overrides(values: dict[str, dict[str, float]], assignments: Mapping[str, str],
                    where: str = "--set") -> None:
    """Apply ``key=value`` text to the values of each controller that has the key (truth.* and
    nominal.* go to all); a key no controller has is an error naming the nearest known keys."""
    spaces = {c: space(c) for c in values}
    for key, text in _airframe_expanded(assignments, where).items():
        takers = [c for c, sp in spaces.items() if key in sp.table]
        if not takers:
            for sp in spaces.values():
                if key in sp.model_refs:
                    sp.param(key, where)   # raises, naming the nominal key to set instead
            raise unknown_key(where, key, {k for sp in spaces.values() for k in sp.table})
        for c in takers:
            values[c][key] = spaces[c].parse(key, text, where)


def _airframe_expanded(assignments: Mapping[str, str], where: str) -> dict[str, str]:
    """``assignments`` with ``airframe.<p>`` as ``truth.<p>`` and ``nominal.<p>`` (under the keys given
    for either of them) and ``airframe`` checked against the run's airframe."""
    out: dict[str, str] = {}
    prefix = airframe.SET_KEY + "."
    allowed = {prefix + p.name: p for p in airframe.rotor_params(airframe.n_motors())}
    for key, text in assignments.items():
        if key == airframe.SET_KEY:
            airframe.check_choice(str(text), where)
        elif key.startswith(prefix):
            if key not in allowed:
                raise unknown_key(where, key, allowed)
            allowed[key].parse(text, f"{where} {key}")        # named as given
            for side in (TRUTH, NOMINAL):
                out[f"{side}.{key[len(prefix):]}"] = text
    out.update((k, v) for k, v in assignments.items() if k != airframe.SET_KEY and not k.startswith(prefix))
    return out


def controller_values(controllers: Iterable[str], variant: str = "refined", nominal_file=None,
                      overrides: Mapping[str, str] | None = None, where: str = "--set") -> dict[str, dict[str, float]]:
    """The run's layers of every controller: files, variant, then ``overrides`` (``--set``, named ``where``)."""
    controllers = tuple(controllers)
    for c in controllers:       # before any lookup by name (a KeyError of a dict otherwise)
        if not isinstance(c, str) or c not in CONTROLLERS:
            raise unknown_key("--controller", str(c), CONTROLLERS)
    vehicle = load_vehicle()
    nominal = load_nominal(nominal_file, vehicle)
    out = {c: default_values(c, variant, vehicle, nominal) for c in controllers}
    apply_overrides(out, overrides or {}, where)
    return out


def flight_values(run: Mapping[str, float], scenario: Scenario | None = None,
                  draw: Mapping[str, float] | None = None, relative: Collection[str] = (),
                  where: str = "draw") -> dict[str, float]:
    """One flight's values: ``run`` (a controller's ``controller_values``), the scenario's plant overrides
    over them, then the campaign's ``draw`` (``truth.*`` / ``nominal.*``; the keys in ``relative`` are
    factors on the value below), each drawn value checked against its range (named ``where.<key>``)."""
    values = dict(run)
    if scenario is not None:
        values.update(scenario.plant_overrides)
    drawable = _drawable().table if draw else {}
    for key, v in (draw or {}).items():
        if key.split(".")[0] not in (TRUTH, NOMINAL) or key not in drawable:
            raise ModelError(f"{where}.{key}: a draw sets truth.* and nominal.* values only")
        values[key] = drawable[key].check(v * values[key] if key in relative else v, f"{where}.{key}")
    return values
