"""The registry of laws: the contract a law meets, the laws of the current project, and the tick.

A law is a :class:`Law`: its blocks (one or more discrete blocks, each with its own period, run in the
given order within a tick), the block that commands the motors (by default the last), its gains file and
how it is shown. A project names the modules that hold its laws (``[tool.mbd] models``, mbd.core.project):
a module of the toolchain or of an installed package, or a ``.py`` file of the project, each with a
module-level ``LAWS`` (a sequence of :class:`Law`); an installed package may also offer laws through the
entry-point group ``mbd.controllers`` (the entry point names a Law, a sequence of them, or a module with
``LAWS``). Every command, report, plot, test and generator takes its laws from here, in registration order.

The contract, checked when a law is registered (one line naming the law and the signal it lacks):

- the motor block outputs every motor command of the vehicle, ``cmd_F_1 .. cmd_F_N`` (N: the airframe's
  motors, ``mbd.models.airframe.n_motors()``; ``mbd.models.common.motor_commands()`` gives the signals and
  ``nominal_geometry()`` / ``nominal_effectiveness(P)`` the nominal rotor geometry), and reads the motor
  limit as its model parameter ``F_max``;
- some block outputs the attitude set-point as a quaternion ``sp_q_w, sp_q_x, sp_q_y, sp_q_z`` (body ->
  earth, Hamilton, w first) and the collective thrust ``sp_thrust`` [N];
- every other output is optional and named by the law (the metrics, ULog topics, plots and the PIL
  derive Euler views from the quaternion where they need them, or take the law's own ``sp_phi``,
  ``sp_theta``, ``sp_psi`` when it has them);
- block names are distinct C identifiers, every period a whole number of ticks, no signal is output twice;
  every block has a state and a parameter (a step counter and a nominal value serve: the generated C
  keeps each in a struct, and C has no empty struct).

TICK_S is the 2 kHz tick of the design page (section 5): the plant integrates one RK4 step per tick, and
every loop period is a whole number of ticks. It is stated here once; the schedule (mbd.core.schedule)
and everything generated from it derive from it.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import metadata
from pathlib import Path
from typing import Callable, Sequence

from mbd.core import paths
from mbd.core.blocks import DiscreteBlock
from mbd.core.errors import ModelError, shown, unknown_key
from mbd.core.schedule import schedule
from mbd.models.vehicle import PLANTS, actuator_inputs

TICK_S = 0.0005
ENTRY_POINTS = "mbd.controllers"
# the contract's signals: the vehicle's motor commands (motor_commands()), the attitude set-point and
# collective thrust
SETPOINT = ("sp_q_w", "sp_q_x", "sp_q_y", "sp_q_z", "sp_thrust")
MOTOR_LIMIT = "F_max"
# names a law cannot take: the generated tree's own folders and the plants' prefixes
RESERVED = {"plant", "host", *PLANTS}
_NAME = re.compile(r"^[a-z][a-z0-9_]{0,31}$")
TICK_KINDS = ("idle", "attitude", "position", "both")     # the PIL's kinds of tick (mbd.app.pil.compare)


@dataclass(frozen=True)
class Law:
    """One law of the registry. ``blocks``: factories of its discrete blocks in run order; ``gains``: its
    gains file (gains and limits of its blocks, mbd.core.paramfile)."""

    name: str                                           # its key: --controller, file and folder names
    label: str                                          # what it is, in captions, reports, headers
    blocks_of: tuple[Callable[[], DiscreteBlock], ...]
    gains: Path
    motor_block: str | None = None                      # the block that commands the motors (default: last)
    short: str = ""                                     # in legends (default: the name in capitals)
    color: str | None = None                            # its line in plots (default: from a palette)
    setpoint_color: str | None = None                   # its set-point's line (default: its colour)
    sections: tuple[tuple[str, str], ...] = ()          # (block, the design-page sections it implements)
    design_map: tuple[tuple[str, str, str], ...] = ()   # rows of generated/REPORT.md: section, source, generated
    # (airframe, tick kind, most instructions): what a tick of that kind (TICK_KINDS) may take on the Cortex-M4F,
    # worst over the PIL records; `make pil` fails where a tick takes more
    tick_budget: tuple[tuple[str, str, int], ...] = ()
    source: str = ""                                    # where it was registered (set by the registry)
    built: tuple[DiscreteBlock, ...] = field(default=(), compare=False, repr=False)

    @property
    def gains_file(self) -> Path:
        return Path(self.gains)

    @property
    def legend(self) -> str:
        return self.short or self.name.upper()

    def blocks(self) -> list[DiscreteBlock]:
        """The law's blocks in run order, switches not yet fixed (built once, when registered)."""
        return list(self.built) if self.built else [f() for f in self.blocks_of]

    @property
    def motor(self) -> str:
        """The name of the block that commands the motors."""
        return self.motor_block or self.blocks()[-1].name


def motor_commands() -> tuple[str, ...]:
    """The names of the airframe's motor commands, ``cmd_F_1 .. cmd_F_N``."""
    return tuple(s.name for s in actuator_inputs())


def check(law: Law) -> Law:
    """``law`` with its blocks built, if it meets the contract (see the module's docstring); else ModelError."""
    where = f"{law.source or 'law'}: law '{shown(law.name)}'"
    if not isinstance(law.name, str) or not _NAME.match(law.name) or law.name in RESERVED:
        raise ModelError(f"{where}: not an allowed name (1-32 lowercase letters, digits and _, starting with a "
                         f"letter; not {', '.join(sorted(RESERVED))})")
    if not law.blocks_of:
        raise ModelError(f"{where}: has no block (a law states one or more blocks)")
    for entry in law.tick_budget:
        if not (isinstance(entry, tuple) and len(entry) == 3 and isinstance(entry[0], str)
                and entry[1] in TICK_KINDS and isinstance(entry[2], int) and entry[2] > 0):
            raise ModelError(f"{where}: tick_budget entry {entry!r} is not (airframe, one of {', '.join(TICK_KINDS)}, "
                             "a positive whole number of instructions)")
    blocks = tuple(f() for f in law.blocks_of)
    for b in blocks:
        if not isinstance(b, DiscreteBlock):
            raise ModelError(f"{where}: {b!r} is not a DiscreteBlock (every block of a law is discrete)")
    names = [b.name for b in blocks]
    if len(set(names)) != len(names):
        raise ModelError(f"{where}: block names repeat ({', '.join(names)})")
    schedule(blocks, TICK_S)        # every period a whole number of ticks
    motor = law.motor_block or names[-1]
    if motor not in names:
        raise ModelError(f"{where}: motor_block '{shown(motor)}' is not one of its blocks ({', '.join(names)})")
    produced: dict[str, str] = {}
    for b in blocks:
        for s in b.outputs:
            if s.name in produced:
                raise ModelError(f"{where}: output '{s.name}' of block '{b.name}' is also an output of block "
                                 f"'{produced[s.name]}'")
            produced[s.name] = b.name
    MOTOR_COMMANDS = motor_commands()
    contract = (f"a law outputs {', '.join(MOTOR_COMMANDS)} from its motor block and {', '.join(SETPOINT)} "
                f"from any block")
    for m in MOTOR_COMMANDS:
        if produced.get(m) != motor:
            raise ModelError(f"{where}: the motor block '{motor}' lacks the motor command '{m}' ({contract})")
    for s in SETPOINT:
        if s not in produced:
            raise ModelError(f"{where}: no block outputs the attitude set-point signal '{s}' ({contract})")
    mb = blocks[names.index(motor)]
    if not any(p.name == MOTOR_LIMIT and p.kind == "model" for p in mb.params):
        raise ModelError(f"{where}: the motor block '{motor}' has no model parameter '{MOTOR_LIMIT}' (its motor "
                         f"limit: mbd.models.common.nominal('F_max'))")
    for b in blocks:      # the generated C keeps each in a struct of its own, and C has no empty struct
        if not b.states or all(p.kind == "switch" for p in b.params):
            raise ModelError(f"{where}: block '{b.name}' has no state or no parameter besides switches (a step "
                             f"counter, mbd.models.common.counter_state(), and a gain or nominal value serve)")
    if not Path(law.gains).is_file():
        raise ModelError(f"{where}: gains file {law.gains}: not found")
    return replace(law, built=blocks)


# --- where laws come from ------------------------------------------------------------------------
def _module(entry: str):
    """The module of a ``models`` entry: a .py file of the project (absolute path) or a module name."""
    if entry.endswith(".py"):
        path = Path(entry)
        name = f"mbd_project_{hashlib.sha256(str(path).encode()).hexdigest()[:8]}_{path.stem}"
        if name not in sys.modules:
            spec = importlib.util.spec_from_file_location(name, path)
            mod = importlib.util.module_from_spec(spec)
            sys.modules[name] = mod
            try:
                spec.loader.exec_module(mod)
            except BaseException:
                del sys.modules[name]
                raise
        return sys.modules[name]
    try:
        return importlib.import_module(entry)   # layers: plugin (a module the project names)
    except ModuleNotFoundError as exc:
        if exc.name and entry.startswith(exc.name):
            raise ModelError(f"{paths.project().where}: models: no module '{shown(entry)}' (a module name of the "
                             f"toolchain or of an installed package, or a .py file of the project)") from None
        raise


def _laws_of(obj, source: str) -> list[Law]:
    """The laws an entry gives: a Law, a sequence of them, or a module with ``LAWS``."""
    if isinstance(obj, Law):
        obj = [obj]
    elif not isinstance(obj, Sequence):
        obj = getattr(obj, "LAWS", None)
        if obj is None:
            raise ModelError(f"{source}: defines no LAWS (a sequence of mbd.models.controllers.Law)")
    laws = list(obj)
    for law in laws:
        if not isinstance(law, Law):
            raise ModelError(f"{source}: LAWS holds {law!r}, not a mbd.models.controllers.Law")
    return [replace(law, source=source) for law in laws]


def _source(entry: str) -> str:
    root = paths.root()
    p = Path(entry)
    return str(p.relative_to(root)) if entry.endswith(".py") and p.is_relative_to(root) else entry


@dataclass(frozen=True)
class Registry:
    laws: dict[str, Law]          # in registration order
    baseline: str                 # the law the comparison table compares against

    def run_order(self, names) -> tuple[str, ...]:
        """``names`` as a run flies and reports them: the baseline first, then registration order."""
        names = tuple(names)
        for n in names:
            if n not in self.laws:
                raise unknown_key("--controller", n, self.laws)
        order = [self.baseline] + [n for n in self.laws if n != self.baseline]
        return tuple(sorted(set(names), key=order.index))


@paths.per_project
def registry() -> Registry:
    """The laws of the current project: its ``models`` in order, then the installed entry points."""
    proj = paths.project()
    found: list[Law] = []
    for entry in proj.models:
        found += _laws_of(_module(entry), _source(entry))
    for ep in sorted(metadata.entry_points(group=ENTRY_POINTS), key=lambda e: e.name):
        found += _laws_of(ep.load(), f"entry point {ep.name} = {ep.value}")
    laws: dict[str, Law] = {}
    for law in found:
        if law.name in laws:
            raise ModelError(f"{law.source}: law '{law.name}' is also registered by {laws[law.name].source}")
        laws[law.name] = check(law)
    if not laws:
        raise ModelError(f"{proj.where}: registers no law (models: a module with LAWS)")
    baseline = proj.baseline or next(iter(laws))
    if baseline not in laws:
        raise unknown_key(f"{proj.where}: baseline", baseline, laws)
    return Registry(laws, baseline)


class _Laws(Mapping):
    """The current project's laws by name, in registration order (a view of :func:`registry`)."""

    def __getitem__(self, name: str) -> Law:
        return registry().laws[name]

    def __iter__(self):
        return iter(registry().laws)

    def __len__(self) -> int:
        return len(registry().laws)

    def __repr__(self) -> str:
        return f"CONTROLLERS({', '.join(self)})"


CONTROLLERS = _Laws()


def run_order(names=None) -> tuple[str, ...]:
    """The laws of a run (default: every registered law), the baseline first."""
    reg = registry()
    return reg.run_order(reg.laws if names is None else names)


def baseline() -> str:
    return registry().baseline

