"""The one serialisable code-generation description, built from the blocks.

Everything the templates emit (C API, build files, report) is rendered from
this description alone; CasADi emits the math of the functions it names.
A description is plain data (``to_dict()`` is JSON) and is validated before
anything is written: C identifiers, unique names, finite defaults inside
their ranges.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import asdict, dataclass

import casadi as ca

from mbd.blocks import ContinuousBlock, DiscreteBlock, ModelError

GENERATOR_VERSION = f"mbd-codegen 1.0 (CasADi {ca.__version__})"
_C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_C_KEYWORDS = {"auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else", "enum",
               "extern", "float", "for", "goto", "if", "inline", "int", "long", "register", "restrict", "return",
               "short", "signed", "sizeof", "static", "struct", "switch", "typedef", "union", "unsigned", "void",
               "volatile", "while"}


@dataclass(frozen=True)
class SignalDesc:
    name: str
    unit: str
    doc: str
    lo: float = -math.inf
    hi: float = math.inf
    start: float = 0.0


@dataclass(frozen=True)
class ParamDesc:
    name: str
    unit: str
    doc: str
    lo: float
    hi: float
    default: float
    tunable: bool = False   # may change while the controller runs (gains); switches and vehicle values may not


@dataclass(frozen=True)
class FunctionDesc:
    """A CasADi function as the C sees it: name, work sizes, operation count."""

    name: str
    n_instructions: int
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int

    @staticmethod
    def of(fn: ca.Function) -> "FunctionDesc":
        return FunctionDesc(fn.name(), fn.n_instructions(), fn.sz_arg(), fn.sz_res(), fn.sz_iw(), fn.sz_w())


@dataclass(frozen=True)
class StepDesc:
    """One discrete block of a controller and where its inputs come from."""

    block: str
    doc: str
    period_s: float
    every_ticks: int
    function: FunctionDesc
    inputs: tuple[tuple[str, str], ...]    # (input name, "in" | "held:<block>")
    states: tuple[SignalDesc, ...]
    outputs: tuple[SignalDesc, ...]
    params: tuple[ParamDesc, ...]


@dataclass(frozen=True)
class ControllerDesc:
    prefix: str
    label: str
    tick_s: float
    frame_ticks: int
    inputs: tuple[SignalDesc, ...]
    outputs: tuple[SignalDesc, ...]
    motor_outputs: tuple[str, ...]
    motor_limit_param: tuple[str, str]     # (block, param) bounding every motor command
    steps: tuple[StepDesc, ...]
    design_sections: tuple[tuple[str, str], ...]
    generator: str = GENERATOR_VERSION
    model_hash: str = ""

    def to_dict(self) -> dict:
        return _plain(asdict(self))


@dataclass(frozen=True)
class PlantDesc:
    prefix: str
    label: str
    dt_s: float
    states: tuple[SignalDesc, ...]
    inputs: tuple[SignalDesc, ...]
    outputs: tuple[SignalDesc, ...]
    params: tuple[ParamDesc, ...]
    tick: FunctionDesc
    out: FunctionDesc
    generator: str = GENERATOR_VERSION
    model_hash: str = ""

    def to_dict(self) -> dict:
        return _plain(asdict(self))


def _plain(v):
    """JSON-safe: infinities as strings (JSON has none)."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return "inf" if v > 0 else ("-inf" if v < 0 else "nan")
    return v


def _signals(items) -> tuple[SignalDesc, ...]:
    return tuple(SignalDesc(s.name, s.unit, s.doc, s.lo, s.hi, s.start) for s in items)


def _params(block, values: dict[str, float], fixed: frozenset[str] = frozenset()) -> tuple[ParamDesc, ...]:
    out = []
    for p in block.params:
        v = values.get(p.name, p.default)
        tunable = p.default is None and p.name not in fixed
        out.append(ParamDesc(p.name, p.unit, p.doc, p.lo, p.hi, float("nan") if v is None else float(v), tunable))
    return tuple(out)


def with_hash(desc, sources: list[str]):
    """The description with its model hash: SHA-256 of itself and the math it names."""
    h = hashlib.sha256(json.dumps(desc.to_dict(), sort_keys=True).encode())
    for s in sources:
        h.update(s.encode())
    return type(desc)(**{**desc.__dict__, "model_hash": h.hexdigest()})


DESIGN_SECTIONS = {
    "fpid_tde": "section 3 (FPID-TDE: surface Eq. 7, reaching law Eq. 8, TDE Eqs. 11/15/16), 4a (memory, lag model, accelerometer, filter, integral clamp), set-point mapping (section 3)",
    "fntsm_tde": "section 4 (FNTSM surface Eq. 21, reaching law Eq. 23, TDE Eq. 27), 4a (body-rate form, lag model, filter, mixer priorities), mixer (section 2 mixing)",
    "pid_pos": "section 6 (PX4-style position P, velocity PID), set-point mapping (section 3)",
    "pid_att": "section 6 (attitude P on the quaternion error, body-rate PID), mixer (section 2 mixing, 4a priorities)",
}


def controller_description(prefix: str, label: str, blocks: list[DiscreteBlock], tick_s: float,
                           param_values: dict[str, dict[str, float]], functions: dict[str, ca.Function],
                           motor_outputs: tuple[str, ...], motor_limit: tuple[str, str],
                           fixed_params: frozenset[str] = frozenset()) -> ControllerDesc:
    """Description of a multirate controller made of ``blocks`` (run in that order)."""
    produced: dict[str, str] = {}
    for b in blocks:
        for s in b.outputs:
            produced[s.name] = b.name
    inputs, seen = [], set()
    steps = []
    frame = 1
    for b in blocks:
        every = round(b.period_s / tick_s)
        if every < 1 or abs(every * tick_s - b.period_s) > 1e-12:
            raise ModelError(f"block '{b.name}': period {b.period_s} s is not a whole number of {tick_s} s ticks")
        frame = frame * every // math.gcd(frame, every)
        src = []
        for s in b.inputs:
            if s.name in produced and produced[s.name] != b.name:
                src.append((s.name, f"held:{produced[s.name]}"))
            else:
                src.append((s.name, "in"))
                if s.name not in seen:
                    seen.add(s.name)
                    inputs.append(s)
        steps.append(StepDesc(b.name, b.doc, b.period_s, every, FunctionDesc.of(functions[b.name]), tuple(src),
                              _signals(b.states), _signals(b.outputs),
                              _params(b, param_values[b.name], fixed_params)))
    outputs = tuple(o for st in steps for o in st.outputs)
    return ControllerDesc(prefix, label, tick_s, frame, _signals(inputs), outputs, tuple(motor_outputs),
                          motor_limit, tuple(steps),
                          tuple((b.name, DESIGN_SECTIONS.get(b.name, "")) for b in blocks))


def plant_description(prefix: str, plant: ContinuousBlock, dt_s: float, values: dict[str, float],
                      tick: ca.Function, out: ca.Function) -> PlantDesc:
    return PlantDesc(prefix, plant.doc, dt_s, _signals(plant.states), _signals(plant.inputs),
                     _signals(plant.outputs), _params(plant, values), FunctionDesc.of(tick), FunctionDesc.of(out))


def _check_name(kind: str, name: str, where: str) -> None:
    if not _C_IDENT.match(name) or name in _C_KEYWORDS:
        raise ModelError(f"{where}: {kind} name '{name}' is not a valid C identifier")


def _check_unique(kind: str, items, where: str) -> None:
    seen = set()
    for it in items:
        if it.name in seen:
            raise ModelError(f"{where}: duplicate {kind} name '{it.name}'")
        seen.add(it.name)


def _check_params(params, where: str) -> None:
    for p in params:
        _check_name("parameter", p.name, where)
        if not math.isfinite(p.default):
            raise ModelError(f"{where}: parameter '{p.name}' has a non-finite default {p.default}")
        if not p.lo <= p.default <= p.hi:
            raise ModelError(f"{where}: parameter '{p.name}' default {p.default} is outside its range "
                             f"{p.lo} .. {p.hi} {p.unit}")
    _check_unique("parameter", params, where)


def validate(desc: ControllerDesc | PlantDesc) -> None:
    """Refuse a description the templates could not render into valid C."""
    where = f"model '{desc.prefix}'"
    _check_name("prefix", desc.prefix, where)
    if isinstance(desc, ControllerDesc):
        for table, kind in ((desc.inputs, "input"), (desc.outputs, "output")):
            for s in table:
                _check_name(kind, s.name, where)
            _check_unique(kind, table, where)
        for st in desc.steps:
            w = f"{where}, block '{st.block}'"
            _check_name("block", st.block, w)
            for s in st.states:
                _check_name("state", s.name, w)
                if not math.isfinite(s.start):
                    raise ModelError(f"{w}: state '{s.name}' has a non-finite start value {s.start}")
            _check_unique("state", st.states, w)
            _check_params(st.params, w)
        _check_unique("block", [type("B", (), {"name": st.block})() for st in desc.steps], where)
        for m in desc.motor_outputs:
            if m not in {o.name for o in desc.outputs}:
                raise ModelError(f"{where}: motor output '{m}' is not an output")
    else:
        for table, kind in ((desc.states, "state"), (desc.inputs, "input"), (desc.outputs, "output")):
            for s in table:
                _check_name(kind, s.name, where)
            _check_unique(kind, table, where)
        _check_params(desc.params, where)
