"""The one serialisable description: the only interface between the stages.

`make codegen` builds it once per run from the blocks (codegen/describe.py),
writes it as ``generated/description.json`` with its hash, and renders every
artifact from it. The simulator's C and FMU backends, the FMU builder, the
co-simulation master, the SSP writer, `make cross` and `make pil` read the
schedule, tick, signal tables (units, valid ranges), parameter order and kinds,
status codes and vector layouts from it (or from the object it serialises),
never from generated sources.

Plain data: ``to_dict()`` is JSON (infinities as strings), ``from_dict()``
reads it back; :func:`validate` refuses anything the templates could not
render into valid C before anything is written.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import casadi as ca

from mbd.core.compose import LoopLayout
from mbd.core.errors import ModelError
from mbd.core.schedule import Schedule

GENERATOR_VERSION = f"mbd-codegen 2.0 (CasADi {ca.__version__})"
_C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_C_KEYWORDS = {"auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else", "enum",
               "extern", "float", "for", "goto", "if", "inline", "int", "long", "register", "restrict", "return",
               "short", "signed", "sizeof", "static", "struct", "switch", "typedef", "union", "unsigned", "void",
               "volatile", "while"}
# status bits of a generated controller's init() and tick() (and a plant's init())
STATUS = {"OK": 0, "INPUT_INVALID": 1, "OUTPUT_INVALID": 2, "PARAM_INVALID": 4, "NULL_ARGUMENT": 8}
PRECISIONS = {"f64": "double", "f32": "float"}   # precision -> C type


def _num(v):
    """JSON-safe number: infinities as strings (JSON has none)."""
    if isinstance(v, float) and not math.isfinite(v):
        return "inf" if v > 0 else ("-inf" if v < 0 else "nan")
    return v


def _plain(v):
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return _num(v)


def _float(v) -> float:
    return float(v)  # also "inf", "-inf"


@dataclass(frozen=True)
class SignalDesc:
    name: str
    unit: str
    doc: str
    lo: float = -math.inf
    hi: float = math.inf
    start: float = 0.0

    @staticmethod
    def from_dict(d):
        return SignalDesc(d["name"], d["unit"], d["doc"], _float(d["lo"]), _float(d["hi"]), _float(d["start"]))


@dataclass(frozen=True)
class ParamDesc:
    name: str
    unit: str
    doc: str
    lo: float
    hi: float
    default: float
    kind: str               # gain | limit | model | physical (switches are folded, see StepDesc.switches)
    tunable: bool = False   # may change while the controller runs (gains, limits); model values may not

    @staticmethod
    def from_dict(d):
        return ParamDesc(d["name"], d["unit"], d["doc"], _float(d["lo"]), _float(d["hi"]), _float(d["default"]),
                         d["kind"], bool(d["tunable"]))


@dataclass(frozen=True)
class SwitchDesc:
    """A switch fixed when the model was generated: its value and the values it could have had."""

    name: str
    value: str
    index: int
    choices: tuple[str, ...]
    doc: str

    @staticmethod
    def from_dict(d):
        return SwitchDesc(d["name"], d["value"], int(d["index"]), tuple(d["choices"]), d["doc"])


@dataclass(frozen=True)
class FunctionDesc:
    """A generated C function: its name, CasADi's operation count of it, and for a split step the
    number of values derived from the parameters it reads."""

    name: str
    n_instructions: int
    n_derived: int = 0

    @staticmethod
    def of(fn: ca.Function, n_derived: int = 0) -> "FunctionDesc":
        return FunctionDesc(fn.name(), fn.n_instructions(), n_derived)

    @staticmethod
    def from_dict(d):
        return FunctionDesc(d["name"], int(d["n_instructions"]), int(d["n_derived"]))


@dataclass(frozen=True)
class StepDesc:
    """One discrete block of a controller and where its inputs come from."""

    block: str
    doc: str
    period_s: float
    every_ticks: int
    function: FunctionDesc                 # <prefix>_<block>_compute: one step
    derive: FunctionDesc                   # <prefix>_<block>_derive: its parameter-only values
    inputs: tuple[tuple[str, str], ...]    # (input name, "in" | "held:<block>")
    states: tuple[SignalDesc, ...]
    outputs: tuple[SignalDesc, ...]
    params: tuple[ParamDesc, ...]
    switches: tuple[SwitchDesc, ...]

    @staticmethod
    def from_dict(d):
        return StepDesc(d["block"], d["doc"], float(d["period_s"]), int(d["every_ticks"]),
                        FunctionDesc.from_dict(d["function"]), FunctionDesc.from_dict(d["derive"]),
                        tuple(tuple(t) for t in d["inputs"]),
                        tuple(map(SignalDesc.from_dict, d["states"])), tuple(map(SignalDesc.from_dict, d["outputs"])),
                        tuple(map(ParamDesc.from_dict, d["params"])), tuple(map(SwitchDesc.from_dict, d["switches"])))


@dataclass(frozen=True)
class ControllerDesc:
    prefix: str
    key: str                # the law (a registered name)
    variant: str            # refined | literal | s<hash> (a switch set of a study)
    precision: str          # f64 | f32
    label: str
    schedule: Schedule
    inputs: tuple[SignalDesc, ...]
    outputs: tuple[SignalDesc, ...]
    motor_outputs: tuple[str, ...]
    motor_limit_param: tuple[str, str]     # (block, param) bounding every motor command
    steps: tuple[StepDesc, ...]
    design_sections: tuple[tuple[str, str], ...]
    status: dict = field(default_factory=lambda: dict(STATUS))
    generator: str = GENERATOR_VERSION
    model_hash: str = ""

    kind = "controller"

    @property
    def real(self) -> str:
        return PRECISIONS[self.precision]

    @property
    def tick_s(self) -> float:
        return self.schedule.tick_s

    @property
    def frame_ticks(self) -> int:
        return self.schedule.frame_ticks

    def step(self, block: str) -> StepDesc:
        return next(st for st in self.steps if st.block == block)

    def param_default(self, block: str, name: str) -> float:
        return next(q.default for q in self.step(block).params if q.name == name)

    def to_dict(self) -> dict:
        d = _plain(asdict(self))
        d["schedule"] = self.schedule.to_dict()
        return d

    @staticmethod
    def from_dict(d):
        return ControllerDesc(d["prefix"], d["key"], d["variant"], d["precision"], d["label"],
                              Schedule.from_dict(d["schedule"]), tuple(map(SignalDesc.from_dict, d["inputs"])),
                              tuple(map(SignalDesc.from_dict, d["outputs"])), tuple(d["motor_outputs"]),
                              tuple(d["motor_limit_param"]), tuple(map(StepDesc.from_dict, d["steps"])),
                              tuple(tuple(t) for t in d["design_sections"]), dict(d["status"]), d["generator"],
                              d["model_hash"])


@dataclass(frozen=True)
class PlantDesc:
    prefix: str
    key: str                # truth | euler
    precision: str
    label: str
    dt_s: float
    states: tuple[SignalDesc, ...]
    inputs: tuple[SignalDesc, ...]
    outputs: tuple[SignalDesc, ...]
    params: tuple[ParamDesc, ...]
    tick: FunctionDesc             # <prefix>_tick_rk4: one RK4 step of the ODE
    out: FunctionDesc              # <prefix>_sensors: the outputs
    feedthrough: tuple[tuple[str, tuple[str, ...]], ...]  # (output, inputs it depends on directly)
    status: dict = field(default_factory=lambda: dict(STATUS))
    generator: str = GENERATOR_VERSION
    model_hash: str = ""

    kind = "plant"

    @property
    def real(self) -> str:
        return PRECISIONS[self.precision]

    def to_dict(self) -> dict:
        return _plain(asdict(self))

    @staticmethod
    def from_dict(d):
        return PlantDesc(d["prefix"], d["key"], d["precision"], d["label"], float(d["dt_s"]),
                         tuple(map(SignalDesc.from_dict, d["states"])), tuple(map(SignalDesc.from_dict, d["inputs"])),
                         tuple(map(SignalDesc.from_dict, d["outputs"])), tuple(map(ParamDesc.from_dict, d["params"])),
                         FunctionDesc.from_dict(d["tick"]), FunctionDesc.from_dict(d["out"]),
                         tuple((o, tuple(i)) for o, i in d["feedthrough"]), dict(d["status"]), d["generator"],
                         d["model_hash"])


@dataclass(frozen=True)
class LoopDesc:
    """A closed loop of a generated plant and controller (the host rollout; the FMU co-simulation)."""

    name: str
    plant: str             # plant prefix
    controller: str        # controller prefix
    layout: LoopLayout

    def to_dict(self) -> dict:
        return {"name": self.name, "plant": self.plant, "controller": self.controller,
                "layout": _plain(self.layout.to_dict())}

    @staticmethod
    def from_dict(d):
        return LoopDesc(d["name"], d["plant"], d["controller"], LoopLayout.from_dict(d["layout"]))


@dataclass(frozen=True)
class SystemDesc:
    """Everything one `make codegen` run generated: models by prefix, closed loops by name."""

    controllers: dict[str, ControllerDesc]
    plants: dict[str, PlantDesc]
    loops: dict[str, LoopDesc]
    generator: str = GENERATOR_VERSION

    def model(self, prefix: str) -> ControllerDesc | PlantDesc:
        if prefix in self.controllers:
            return self.controllers[prefix]
        if prefix in self.plants:
            return self.plants[prefix]
        raise ModelError(f"the description has no model '{prefix}' (has: "
                         f"{', '.join(sorted(self.controllers) + sorted(self.plants))})")

    def controller(self, key: str, variant: str = "refined", precision: str = "f64") -> ControllerDesc:
        for c in self.controllers.values():
            if (c.key, c.variant, c.precision) == (key, variant, precision):
                return c
        raise ModelError(f"the description has no {precision} '{variant}' controller '{key}'")

    def controller_with(self, key: str, switches: dict[str, int], precision: str = "f64") -> ControllerDesc | None:
        """The controller ``key`` generated with exactly these switches (``block.name`` -> index), or None
        when this tree does not hold that switch set."""
        for c in self.controllers.values():
            if (c.key, c.precision) == (key, precision) and switches == {
                    f"{st.block}.{sw.name}": sw.index for st in c.steps for sw in st.switches}:
                return c
        return None

    def plant(self, key: str, precision: str = "f64") -> PlantDesc:
        for p in self.plants.values():
            if (p.key, p.precision) == (key, precision):
                return p
        raise ModelError(f"the description has no {precision} plant '{key}'")

    def loop(self, plant: str, controller: str) -> LoopDesc:
        """The loop of plant prefix ``plant`` and controller prefix ``controller``."""
        for lp in self.loops.values():
            if (lp.plant, lp.controller) == (plant, controller):
                return lp
        raise ModelError(f"the description has no loop of plant '{plant}' and controller '{controller}'")

    def to_dict(self) -> dict:
        return {"generator": self.generator,
                "controllers": {k: v.to_dict() for k, v in sorted(self.controllers.items())},
                "plants": {k: v.to_dict() for k, v in sorted(self.plants.items())},
                "loops": {k: v.to_dict() for k, v in sorted(self.loops.items())}}

    @property
    def hash(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()

    def to_json(self) -> str:
        return json.dumps({**self.to_dict(), "description_hash": self.hash}, indent=1, sort_keys=True) + "\n"

    @staticmethod
    def from_dict(d) -> "SystemDesc":
        return SystemDesc({k: ControllerDesc.from_dict(v) for k, v in d["controllers"].items()},
                          {k: PlantDesc.from_dict(v) for k, v in d["plants"].items()},
                          {k: LoopDesc.from_dict(v) for k, v in d["loops"].items()}, d["generator"])

    @staticmethod
    def load(path: Path) -> "SystemDesc":
        """Read a description.json; refuse one whose content does not match its hash."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise ModelError(f"{path}: not found (run `make codegen`)") from None
        except (ValueError, UnicodeDecodeError) as exc:
            raise ModelError(f"{path}: not a description ({exc}); run `make codegen`") from None
        try:
            desc = SystemDesc.from_dict(data)
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"{path}: not a description of this generator ({exc!r}); run `make codegen`") from None
        if data.get("description_hash") != desc.hash:
            raise ModelError(f"{path}: its content does not match its hash (edited or damaged); run `make codegen`")
        return desc


def with_hash(desc, sources: list[str]):
    """The model description with its hash: SHA-256 of itself and the math it names."""
    h = hashlib.sha256(json.dumps(desc.to_dict(), sort_keys=True).encode())
    for s in sources:
        h.update(s.encode())
    return type(desc)(**{**{f.name: getattr(desc, f.name) for f in fields(desc)}, "model_hash": h.hexdigest()})


# --- validation ----------------------------------------------------------------------
def _check_name(kind: str, name: str, where: str) -> None:
    if not _C_IDENT.match(name) or name in _C_KEYWORDS:
        raise ModelError(f"{where}: {kind} name '{name}' is not a valid C identifier")


def _check_unique(kind: str, names, where: str) -> None:
    seen = set()
    for n in names:
        if n in seen:
            raise ModelError(f"{where}: duplicate {kind} name '{n}'")
        seen.add(n)


def _check_params(params, where: str) -> None:
    for p in params:
        _check_name("parameter", p.name, where)
        if not math.isfinite(p.default):
            raise ModelError(f"{where}: parameter '{p.name}' has a non-finite default {p.default}")
        if not p.lo <= p.default <= p.hi:
            raise ModelError(f"{where}: parameter '{p.name}' default {p.default} is outside its range "
                             f"{p.lo} .. {p.hi} {p.unit}")
    _check_unique("parameter", [p.name for p in params], where)


def validate(desc: ControllerDesc | PlantDesc) -> None:
    """Refuse a description the templates could not render into valid C."""
    where = f"model '{desc.prefix}'"
    _check_name("prefix", desc.prefix, where)
    if isinstance(desc, ControllerDesc):
        for table, kind in ((desc.inputs, "input"), (desc.outputs, "output")):
            for s in table:
                _check_name(kind, s.name, where)
            _check_unique(kind, [s.name for s in table], where)
        for st in desc.steps:
            w = f"{where}, block '{st.block}'"
            _check_name("block", st.block, w)
            for s in st.states:
                _check_name("state", s.name, w)
                if not math.isfinite(s.start):
                    raise ModelError(f"{w}: state '{s.name}' has a non-finite start value {s.start}")
            _check_unique("state", [s.name for s in st.states], w)
            _check_params(st.params, w)
            if desc.schedule.every_of(st.block) != st.every_ticks:
                raise ModelError(f"{w}: runs every {st.every_ticks} ticks, the schedule says "
                                 f"{desc.schedule.every_of(st.block)}")
        _check_unique("block", [st.block for st in desc.steps], where)
        for m in desc.motor_outputs:
            if m not in {o.name for o in desc.outputs}:
                raise ModelError(f"{where}: motor output '{m}' is not an output")
    else:
        for table, kind in ((desc.states, "state"), (desc.inputs, "input"), (desc.outputs, "output")):
            for s in table:
                _check_name(kind, s.name, where)
            _check_unique(kind, [s.name for s in table], where)
        _check_params(desc.params, where)
