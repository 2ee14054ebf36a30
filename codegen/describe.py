"""Build the description (codegen/description.py) from the blocks, once per run.

For each controller and variant, the blocks are folded (their switches fixed:
mbd.core.blocks.DiscreteBlock.fold), the math of every model is emitted once
(the text is hashed into the model hash and written as ``<prefix>_math.c``),
and the closed loops of each generated controller with each double plant are
laid out by mbd.core.compose.layout, the simulator's own wiring.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import casadi as ca

from mbd.codegen.cmath import controller_math, plant_math
from mbd.codegen.description import (
    PRECISIONS,
    ControllerDesc,
    FunctionDesc,
    LoopDesc,
    ParamDesc,
    PlantDesc,
    SignalDesc,
    StepDesc,
    SwitchDesc,
    SystemDesc,
    validate,
    with_hash,
)
from mbd.core.compose import layout
from mbd.core.hoist import split
from mbd.core.integrators import rk4_tick
from mbd.core.interrupt import checkpoint
from mbd.core.paramset import NOMINAL, TRUTH, section
from mbd.core.schedule import schedule
from mbd.models.controllers import CONTROLLERS, MOTOR_LIMIT, TICK_S, motor_commands
from mbd.models.parameters import default_values, load_nominal, load_vehicle
from mbd.models.vehicle import PLANTS

@dataclass(frozen=True)
class Variant:
    """What a generated controller is: a name (in its prefix) and every value (switches included)."""

    name: str
    values: dict

    @staticmethod
    def named(controller: str, name: str, vehicle=None, nominal=None) -> "Variant":
        return Variant(name, default_values(controller, name, vehicle, nominal))

    @staticmethod
    def of_switches(controller: str, switches: dict[str, int], vehicle=None, nominal=None) -> "Variant":
        """The refined values with other switches (``block.name`` -> index): a study's model."""
        base = default_values(controller, "refined", vehicle, nominal)
        if all(base[k] == v for k, v in switches.items()):
            return Variant("refined", base)
        tag = hashlib.sha256(json.dumps(sorted(switches.items())).encode()).hexdigest()[:6]
        return Variant(f"s{tag}", {**base, **switches})


@dataclass
class Model:
    desc: ControllerDesc | PlantDesc
    functions: list[ca.Function]   # the split functions emitted (derive and step of each block)
    math: str                      # their C (hashed into desc.model_hash)
    stats: dict                    # per emitted function: its body (locals, math calls)
    blocks: list                   # the (folded) blocks it was generated from

    @property
    def folder(self) -> str:
        return self.desc.key if self.desc.kind == "controller" else "plant"


def controller_prefix(key: str, variant: str, precision: str) -> str:
    return "_".join([key] + ([variant] if variant != "refined" else []) + ([precision] if precision != "f64" else []))


def plant_prefix(key: str, precision: str) -> str:
    return key if precision == "f64" else f"{key}_{precision}"


def _signals(items) -> tuple[SignalDesc, ...]:
    return tuple(SignalDesc(s.name, s.unit, s.doc, s.lo, s.hi, s.start) for s in items)


def folded_blocks(key: str, values: dict) -> list:
    """The controller's blocks with their switches fixed at ``values``."""
    out = []
    for b in CONTROLLERS[key].blocks():
        out.append(b.fold({p.name: int(values[f"{b.name}.{p.name}"]) for p in b.switches}))
    return out


def controller_model(key: str, variant: Variant, precision: str) -> Model:
    raw = {b.name: b for b in CONTROLLERS[key].blocks()}
    blocks = folded_blocks(key, variant.values)
    sched = schedule(blocks, TICK_S)
    prefix = controller_prefix(key, variant.name, precision)
    splits = {b.name: split(b.step, (2,), f"{prefix}_{b.name}_compute", f"{prefix}_{b.name}_derive") for b in blocks}
    produced = {s.name: b.name for b in blocks for s in b.outputs}
    inputs, seen, steps = [], set(), []
    for b in blocks:
        src = []
        for s in b.inputs:
            if s.name in produced and produced[s.name] != b.name:
                src.append((s.name, f"held:{produced[s.name]}"))
            else:
                src.append((s.name, "in"))
                if s.name not in seen:
                    seen.add(s.name)
                    inputs.append(s)
        params = []
        for p in b.params:
            v = variant.values[f"{NOMINAL}.{p.model}" if p.kind == "model" else f"{b.name}.{p.name}"]
            params.append(ParamDesc(p.name, p.unit, p.doc, p.lo, p.hi, float(v), p.kind, p.kind != "model"))
        switches = tuple(SwitchDesc(n, raw[b.name].param(n).choice(i), i, raw[b.name].param(n).choices,
                                    raw[b.name].param(n).doc) for n, i in b.folded)
        sp = splits[b.name]
        steps.append(StepDesc(b.name, b.doc, b.period_s, sched.every_of(b.name),
                              FunctionDesc.of(sp.step, sp.n_derived), FunctionDesc.of(sp.derive, sp.n_derived),
                              tuple(src), _signals(b.states), _signals(b.outputs), tuple(params), switches))
    law = CONTROLLERS[key]
    sections = dict(law.sections)
    desc = ControllerDesc(prefix, key, variant.name, precision, law.label, sched, _signals(inputs),
                          tuple(o for st in steps for o in st.outputs), motor_commands(), (law.motor, MOTOR_LIMIT),
                          tuple(steps), tuple((b.name, sections.get(b.name, "")) for b in blocks))
    validate(desc)
    math, stats = controller_math(desc, splits)
    fns = [f for sp in splits.values() for f in (sp.derive, sp.step)]
    return Model(with_hash(desc, [math]), fns, math, stats, blocks)


def _feedthrough(plant) -> tuple:
    """Which inputs each output of the plant depends on directly (structure of d out / d u)."""
    sp = plant.out.sparsity_jac(1, 0)   # outputs x inputs
    rows, cols = sp.get_triplet()
    dep: dict[int, list[int]] = {}
    for r, c in zip(rows, cols):
        dep.setdefault(r, []).append(c)
    return tuple((s.name, tuple(plant.inputs[c].name for c in sorted(dep.get(i, ()))))
                 for i, s in enumerate(plant.outputs))


def plant_model(key: str, vehicle: dict, precision: str) -> Model:
    plant = PLANTS[key]()
    prefix = plant_prefix(key, precision)
    tick = split(rk4_tick(plant, TICK_S), (2,), f"{prefix}_tick_rk4", f"{prefix}_tick_derive")
    out = split(plant.out, (2,), f"{prefix}_sensors", f"{prefix}_sensors_derive")
    params = tuple(ParamDesc(p.name, p.unit, p.doc, p.lo, p.hi, float(vehicle[p.name]), p.kind, False)
                   for p in plant.params)
    desc = PlantDesc(prefix, key, precision, plant.doc, TICK_S, _signals(plant.states), _signals(plant.inputs),
                     _signals(plant.outputs), params, FunctionDesc.of(tick.step, tick.n_derived),
                     FunctionDesc.of(out.step, out.n_derived), _feedthrough(plant))
    validate(desc)
    math, stats = plant_math(desc, tick, out)
    fns = [tick.derive, out.derive, tick.step, out.step]
    return Model(with_hash(desc, [math]), fns, math, stats, [plant])


def loop_desc(cm: Model, pm: Model) -> LoopDesc:
    """The closed loop of a generated controller and plant, laid out as the simulator composes it."""
    lay = layout(pm.blocks[0], cm.blocks, cm.desc.schedule, min(cm.desc.schedule.every))
    return LoopDesc(f"{pm.desc.prefix}_{cm.desc.prefix}", pm.desc.prefix, cm.desc.prefix, lay)


def describe(variants: dict[str, Variant] | None = None, plants=tuple(PLANTS),
             precisions=tuple(PRECISIONS)) -> tuple[SystemDesc, list[Model]]:
    """Every model of a generated tree (controllers ``variants``: key -> Variant, default refined),
    and the loops of each controller with each double plant."""
    vehicle = load_vehicle()
    nominal = load_nominal(vehicle=vehicle)
    variants = variants or {k: Variant.named(k, "refined", vehicle, nominal) for k in CONTROLLERS}
    models, ctrl_models, plant_models = [], [], {}
    for key, var in variants.items():
        for prec in precisions:
            checkpoint()
            m = controller_model(key, var, prec)
            models.append(m)
            ctrl_models.append(m)
    plant_vehicle = section(next(iter(variants.values())).values, TRUTH) if variants else vehicle
    for key in plants:
        for prec in precisions:
            checkpoint()
            m = plant_model(key, plant_vehicle, prec)
            models.append(m)
            if prec == "f64":
                plant_models[key] = m
    loops = {}
    for cm in ctrl_models:
        for pm in plant_models.values():
            checkpoint()
            lp = loop_desc(cm, pm)
            loops[lp.name] = lp
    sysdesc = SystemDesc({m.desc.prefix: m.desc for m in models if m.desc.kind == "controller"},
                         {m.desc.prefix: m.desc for m in models if m.desc.kind == "plant"}, loops)
    return sysdesc, models
