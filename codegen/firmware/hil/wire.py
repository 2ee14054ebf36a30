"""The HIL link's wire format, derived from a controller's signal table (generated/description.json).

Host -> firmware, per tick that runs a loop (the due table): the messages carrying what the due loops
read, then ``MBD_TICK`` (the lockstep clock). Firmware -> host: ``HIL_ACTUATOR_CONTROLS``, ``MBD_OUT``
when asked, ``MBD_STATUS``; ``MBD_REPORT`` at the end.

A controller input travels in a standard message when that message has a microsecond time stamp (a
0.5 ms tick must be told from the next one: the millisecond stamps of ATTITUDE, LOCAL_POSITION_NED, ...
cannot), carries it as a float32, and the frame change to PX4's NED/FRD is exact: our earth frame is ENU
z up and the body FLU, so NED is ``(y, x, -z)`` and FRD ``(x, -y, -z)``, swaps and sign changes, no
rounding. Quaternions and yaw angles would round in that change (``(w + z, x + y, x - y, w - z) / sqrt 2``,
``pi/2 - psi``), and the references have no such message: those inputs go in the project dialect, in the
description's own frame and units, one message per set of loops that reads them (``MBD_IN_<blocks>``).
The motor commands go out in ``HIL_ACTUATOR_CONTROLS.controls`` as thrust [N] (the truth plant takes
thrust; a PX4-style normalised command would be thrust / F_max, which rounds), every other output in
``MBD_OUT``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import escape

from mbd.codegen.description import ControllerDesc

NAN = float("nan")
DIALECT_ID0 = 52000     # message ids of the project dialect (free in common.xml)
MAX_PAYLOAD = 255


@dataclass(frozen=True)
class Std:
    """A standard message: its stamp field and (field, signal, sign, unit) with the signal in our frame."""

    name: str
    stamp: str
    fields: tuple[tuple[str, str, int, str], ...]
    fixed: tuple[tuple[str, object], ...] = ()      # other fields, constant


# Earth ENU -> NED: (y, x, -z); body FLU -> FRD: (x, -y, -z). Wire field <- sign * our signal.
STANDARD_IN = (
    Std("HIGHRES_IMU", "time_usec",
        (("xacc", "meas_acc_x", 1, "m/s^2"), ("yacc", "meas_acc_y", -1, "m/s^2"), ("zacc", "meas_acc_z", -1, "m/s^2"),
         ("xgyro", "meas_gyro_x", 1, "rad/s"), ("ygyro", "meas_gyro_y", -1, "rad/s"),
         ("zgyro", "meas_gyro_z", -1, "rad/s")),
        (("fields_updated", 0x3F),)),   # HIGHRES_IMU_UPDATED_XACC .. ZGYRO
    Std("LOCAL_POSITION_NED_COV", "time_usec",
        (("x", "meas_pos_y", 1, "m"), ("y", "meas_pos_x", 1, "m"), ("z", "meas_pos_z", -1, "m"),
         ("vx", "meas_vel_y", 1, "m/s"), ("vy", "meas_vel_x", 1, "m/s"), ("vz", "meas_vel_z", -1, "m/s")),
        # acceleration not estimated, covariance unknown (NaN first, as the spec asks), estimator unknown:
        # MAVLink 2 drops the trailing zeros, 48 bytes of payload
        (("ax", NAN), ("ay", NAN), ("az", NAN), ("covariance", [NAN] + [0.0] * 44), ("estimator_type", 0))),
)
STATUS_FLAGS = {"STALE": 1, "FAILSAFE": 2, "MISSED_TICKS": 4}   # MBD_STATUS.link bits
TICK_FLAGS = {"SEND_OUT": 1, "END": 2}                          # MBD_TICK.flags bits


@dataclass(frozen=True)
class InMsg:
    """One sensor message of the link: standard or dialect; ``signals[i]`` lands in ``wire[i]``."""

    name: str
    msgid: int | None          # dialect messages: their id; standard: None (common.xml's)
    stamp: str
    wire: tuple[str, ...]      # field names (an array element as "name[i]")
    signals: tuple[str, ...]
    signs: tuple[int, ...]
    fixed: tuple = ()
    readers: tuple[str, ...] = ()   # blocks that read at least one of its signals

    @property
    def standard(self) -> bool:
        return self.msgid is None


@dataclass(frozen=True)
class Wire:
    ctrl: ControllerDesc
    dialect: str                    # dialect (XML and module) name
    inputs: tuple[InMsg, ...]       # sensor messages, in the order they are sent
    motors: tuple[str, ...]         # controls[i] <- motors[i]
    others: tuple[str, ...]         # MBD_OUT fields
    tick_us: int

    def due_messages(self, due_blocks: set[str]) -> list[InMsg]:
        return [m for m in self.inputs if due_blocks & set(m.readers)]


def readers(ctrl: ControllerDesc, name: str) -> tuple[str, ...]:
    return tuple(st.block for st in ctrl.steps if (name, "in") in st.inputs)


def wire(ctrl: ControllerDesc) -> Wire:
    """The wire format of a controller: standard messages where exact, the dialect for the rest."""
    units = {s.name: s.unit for s in ctrl.inputs}
    names = [s.name for s in ctrl.inputs]
    carried: set[str] = set()
    msgs: list[InMsg] = []
    for std in STANDARD_IN:
        used = [f for f in std.fields if f[1] in units]
        if not used:
            continue
        for f, sig, _, unit in used:
            if units[sig] != unit:
                raise ValueError(f"{ctrl.prefix}: input '{sig}' is in {units[sig]}, {std.name}.{f} carries {unit}")
        carried |= {f[1] for f in used}
        fixed = tuple(std.fixed) + tuple((f, NAN) for f, sig, _, _ in std.fields if sig not in units)
        msgs.append(InMsg(std.name, None, std.stamp, tuple(f[0] for f in used), tuple(f[1] for f in used),
                          tuple(f[2] for f in used), fixed,
                          tuple(sorted({b for f in used for b in readers(ctrl, f[1])}))))
    groups: dict[tuple[str, ...], list[str]] = {}
    for n in names:
        if n not in carried:
            groups.setdefault(readers(ctrl, n), []).append(n)
    blocks = [st.block for st in ctrl.steps]
    for i, (rd, sigs) in enumerate(sorted(groups.items(), key=lambda g: [blocks.index(b) for b in g[0]])):
        if 8 + 4 * len(sigs) > MAX_PAYLOAD:
            raise ValueError(f"{ctrl.prefix}: {len(sigs)} inputs read by {rd} do not fit one MAVLink message")
        label = "_".join(rd).upper() if rd else "UNREAD"
        msgs.append(InMsg(f"MBD_IN_{label}", DIALECT_ID0 + 10 + i, "time_usec", tuple(sigs), tuple(sigs),
                          (1,) * len(sigs), (), rd))
    motors = tuple(ctrl.motor_outputs)
    if len(motors) > 16:
        raise ValueError(f"{ctrl.prefix}: {len(motors)} motors, HIL_ACTUATOR_CONTROLS carries 16")
    others = tuple(s.name for s in ctrl.outputs if s.name not in motors)
    if 8 + 4 * len(others) > MAX_PAYLOAD:
        raise ValueError(f"{ctrl.prefix}: {len(others)} outputs do not fit MBD_OUT")
    tick_us = ctrl.tick_s * 1e6
    if abs(tick_us - round(tick_us)) > 1e-9:
        raise ValueError(f"{ctrl.prefix}: tick {ctrl.tick_s} s is not a whole number of microseconds")
    return Wire(ctrl, f"mbd_{ctrl.prefix}", tuple(msgs), motors, others, int(round(tick_us)))


# --- the dialect XML ------------------------------------------------------------------------------
def _field(typ: str, name: str, doc: str, units: str | None = None) -> str:
    u = f' units="{escape(units)}"' if units else ""
    return f'      <field type="{typ}" name="{name}"{u}>{escape(doc)}</field>'


def dialect_xml(w: Wire) -> str:
    """The project dialect of one controller: from its signal table, over common.xml."""
    c = w.ctrl
    ins = {s.name: s for s in c.inputs}
    outs = {s.name: s for s in c.outputs}
    L = ['<?xml version="1.0"?>', "<!-- generated by codegen/firmware/hil/wire.py from generated/description.json "
         f"({c.prefix}, model {c.model_hash[:16]}); do not edit -->", "<mavlink>", "  <include>common.xml</include>",
         "  <version>3</version>", "  <dialect>0</dialect>", "  <messages>"]
    stamp = ("uint64_t", "time_usec", "time of the tick from the start of the flight", "us")
    L += [f'    <message id="{DIALECT_ID0}" name="MBD_TICK">',
          "      <description>Host to firmware: every sensor message of this tick has been sent (the "
          "lockstep clock).</description>", _field(*stamp),
          _field("uint8_t", "flags", "bit 0: answer with MBD_OUT; bit 1: end of the flight (answer MBD_REPORT)"),
          "    </message>"]
    L += [f'    <message id="{DIALECT_ID0 + 1}" name="MBD_STATUS">',
          "      <description>Firmware to host, after each answered tick: its status and the instructions of the "
          "previous answered tick (TIM2 under -icount shift=0).</description>", _field(*stamp),
          _field("uint32_t", "instr_rx", "instructions receiving, framing and decoding that tick's messages"),
          _field("uint32_t", "instr_tick", "instructions of the controller tick"),
          _field("uint32_t", "instr_tx", "instructions encoding and sending its answer"),
          _field("uint32_t", "instr_between", "most instructions of a controller tick run before it without "
                 "messages (no loop due, or a lost tick)"),
          _field("uint16_t", "stale_ticks", "ticks since the controller last ran on fresh sensor data"),
          _field("uint8_t", "tick_status", f"status of {c.prefix}_tick on this tick ({c.status})"),
          _field("uint8_t", "link", f"bits {STATUS_FLAGS}"),
          _field("uint8_t", "ticks_run", "controller ticks run for this answer (this one and those before it)"),
          "    </message>"]
    L += [f'    <message id="{DIALECT_ID0 + 2}" name="MBD_OUT">',
          f"      <description>Firmware to host: the outputs of {c.prefix} not in HIL_ACTUATOR_CONTROLS "
          "(description's frame and units).</description>", _field(*stamp)]
    L += [_field("float", n, outs[n].doc, outs[n].unit) for n in w.others] + ["    </message>"]
    counters = ("frames_ok", "crc_errors", "late", "duplicates", "ticks", "refused", "missed", "failsafe_ticks")
    L += [f'    <message id="{DIALECT_ID0 + 3}" name="MBD_REPORT">',
          "      <description>Firmware to host at the end: counters of the whole flight.</description>",
          _field(*stamp)]
    L += [_field("uint32_t", n, n.replace("_", " ")) for n in counters]
    L += [_field("uint32_t", "instr_rx", "last answered tick (see MBD_STATUS)"),
          _field("uint32_t", "instr_tick", "last answered tick"), _field("uint32_t", "instr_tx", "last answered tick"),
          _field("uint32_t", "instr_between", "last answered tick"),
          _field("uint32_t", "counter_overhead", "instructions of two back-to-back counter reads"),
          _field("uint32_t", "nop100", "counter over 100 NOPs (must be 100)"),
          _field("uint32_t", "stack_bytes", "stack ever used"), "    </message>"]
    for m in w.inputs:
        if m.standard:
            continue
        L += [f'    <message id="{m.msgid}" name="{m.name}">',
              f"      <description>Host to firmware: inputs of {c.prefix} read by {', '.join(m.readers) or 'no loop'} "
              "that no standard message carries exactly (description's frame and units).</description>",
              _field(*stamp)]
        L += [_field("float", n, ins[n].doc, ins[n].unit) for n in m.signals] + ["    </message>"]
    L += ["  </messages>", "</mavlink>", ""]
    return "\n".join(L)


def fixed_value(v):
    """A constant field for pymavlink (arrays as lists)."""
    return list(v) if isinstance(v, list) else v


def is_nan(v) -> bool:
    return isinstance(v, float) and math.isnan(v)
