"""Parameter values of a closed loop under qualified keys, and the ``--set`` grammar.

Keys (the same in parameter files, ``--set``, the tuner, logs and FMU names):

- ``truth.<p>``: the simulated (truth) plant's physical values;
- ``nominal.<p>``: the controllers' nominal model (what they believe);
- ``<block>.<p>``: a controller block's gains, limits and switches.

A block's model references (``fpid_tde.F_max``) are not keys of their own: they
take ``nominal.F_max``, so truth-plant values never reach a controller.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np

from mbd.core.blocks import DiscreteBlock
from mbd.core.errors import ModelError, unknown_key
from mbd.core.params import Param

TRUTH, NOMINAL = "truth", "nominal"


@dataclass(frozen=True)
class ParamSpace:
    """Every key a closed loop of one plant and some controller blocks accepts."""

    table: dict[str, Param]        # settable keys
    model_refs: dict[str, Param]   # <block>.<p> of kind model (read from nominal.<p>)

    @staticmethod
    def of(plant_params: Iterable[Param], nominal_params: Iterable[Param],
           blocks: Iterable[DiscreteBlock]) -> "ParamSpace":
        table = {f"{TRUTH}.{p.name}": p for p in plant_params}
        table.update({f"{NOMINAL}.{p.name}": p for p in nominal_params})
        refs = {}
        for b in blocks:
            for p in b.params:
                key = f"{b.name}.{p.name}"
                if p.kind == "model":
                    if f"{NOMINAL}.{p.model}" not in table:
                        raise ModelError(f"{key} refers to nominal.{p.model}, which the nominal model lacks")
                    refs[key] = p
                else:
                    table[key] = p
        return ParamSpace(table, refs)

    def param(self, key: str, where: str) -> Param:
        if key in self.table:
            return self.table[key]
        if key in self.model_refs:
            raise ModelError(f"{where}: '{key}' is the controller's nominal-model value; "
                             f"set nominal.{self.model_refs[key].model} instead")
        raise unknown_key(where, key, self.table)

    def parse(self, key: str, value, where: str) -> float:
        return float(self.param(key, where).parse(value, f"{where} {key}"))

    def nominal_key(self, key: str) -> str:
        """``nominal.<p>`` of a model reference ``<block>.<p>``."""
        return f"{NOMINAL}.{self.model_refs[key].model}"


def parse_assignments(items: Iterable[str], where: str = "--set") -> dict[str, str]:
    """``key=value`` strings (values still text: a switch may be a name)."""
    out = {}
    for it in items or []:
        if "=" not in it:
            raise ModelError(f"{where} {it!r}: expected key=value, e.g. fpid_tde.m_bar=0.5 or truth.m=0.8")
        k, v = (s.strip() for s in it.split("=", 1))
        if not k or not v:
            raise ModelError(f"{where} {it!r}: expected key=value, e.g. fpid_tde.m_bar=0.5 or truth.m=0.8")
        out[k] = v
    return out


def switches_of(values: Mapping[str, float], block: DiscreteBlock) -> dict[str, int]:
    """The switch values of ``block`` among ``values`` (defaults where none is given)."""
    return {p.name: int(values.get(f"{block.name}.{p.name}", p.default)) for p in block.switches}


def vector(values: Mapping[str, float], names: Iterable[str], space: ParamSpace) -> np.ndarray:
    """Values in the order of a parameter layout; model references read the nominal model."""
    vec = []
    for key in names:
        src = space.nominal_key(key) if key in space.model_refs else key
        if src not in values:
            p = space.table.get(src)
            raise ModelError(f"parameter '{src}' has no value" + (f" (allowed: {p.allowed})" if p else ""))
        vec.append(space.table[src].check(values[src], src))
    return np.asarray(vec, dtype=np.float64)


def section(values: Mapping[str, float], prefix: str) -> dict[str, float]:
    """The values under ``prefix.`` with the prefix removed."""
    head = prefix + "."
    n = len(head)
    return {k[n:]: v for k, v in values.items() if k.startswith(head)}


def mismatch(values: Mapping[str, float]) -> dict[str, float]:
    """truth / nominal for every nominal-model value the truth plant also has (1 where both are 0: a rotor
    in the plane of the centre, pz = 0)."""
    truth, nom = section(values, TRUTH), section(values, NOMINAL)
    return {k: (truth[k] / v if v else 1.0 if truth[k] == 0 else float("nan")) for k, v in sorted(nom.items())
            if k in truth}
