"""One HIL flight: the firmware on QEMU flies the truth plant on the host, in lockstep over MAVLink 2.

Per tick on which a loop is due (the description's schedule): the plant's sensors of that tick, the
messages of the wire format that carry what the due loops read (stamped with the tick), then MBD_TICK;
the plant integrates only once the firmware's answer of that tick has come, with its commands held
until the next such tick (the firmware runs the ticks in between itself: no loop is due on them, their
outputs are the held ones). The host feeds the same bytes to its copy of the firmware's link logic
(hil_shadow.c) and waits for exactly the answers that copy says will come: when faults take a tick's
clock, no answer comes and the commands stay held, as a real vehicle's would (before the first answer:
the declared failsafe thrust). The end of the flight is sent until that copy says it was recognised:
a damaged last frame can leave the framer inside a frame that would swallow it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mbd.app.hil.faults import Injector, LinkFaults
from mbd.app.hil.hostlib import Plant, Shadow
from mbd.app.hil.link import FirmwareError, Link, link_cpu, pinned, wall
from mbd.codegen.firmware.hil.build import FAILSAFE_THRUST_N, Programs
from mbd.codegen.firmware.hil.wire import TICK_FLAGS, fixed_value
from mbd.sim.flights import FlightRun
from mbd.sim.signals import Signals

EV_TICK, EV_END = 1, 2
FRAME_MAX = 280   # bytes of the longest MAVLink 2 frame (10 header, 255 payload, 2 CRC, 13 signature)


@dataclass
class Flight:
    """What a HIL flight leaves: the log and, per answered tick, what the firmware said."""

    log: np.ndarray                       # (n_samples, n_log), the loop's layout
    ticks: np.ndarray                     # answered ticks
    controls: np.ndarray                  # (n_answered, n_motors) float32 as sent
    status: np.ndarray                    # tick status
    link: np.ndarray                      # MBD_STATUS.link bits
    stale: np.ndarray                     # MBD_STATUS.stale_ticks
    instr: np.ndarray                     # (n_answered, 4) rx, tick, tx, between (of each answered tick)
    outputs: dict = field(default_factory=dict)   # tick -> MBD_OUT values (float32, others order)
    inputs: dict = field(default_factory=dict)    # tick -> inputs the firmware ran it on (shadow), float32
    sent: dict = field(default_factory=dict)      # tick -> inputs the host sent (float32)
    report: dict = field(default_factory=dict)    # MBD_REPORT
    shadow: dict = field(default_factory=dict)    # the shadow's counts
    faults: dict = field(default_factory=dict)
    n_ticks: int = 0
    steps: int = 0
    bytes_out: int = 0
    bytes_in: int = 0
    wall_s: float = 0.0
    qemu_exit: int | None = None


def flight_exo(run: FlightRun, n: int) -> np.ndarray:
    """The flight's exogenous inputs of its first ``n`` ticks (a fresh stream: the same rows)."""
    loop = run.sim.loop
    return Signals(run.sc, loop.exo.names, loop.dt, run.meta["seed"]).rows(0, n)


def due_blocks(ctrl, k: int) -> set[str]:
    return set(ctrl.schedule.due(k))


class Packer:
    """pymavlink messages of one lockstep step, from the controller inputs of the tick."""

    def __init__(self, progs: Programs, mod):
        self.w = progs.wire
        self.mod = mod
        self.mav = mod.MAVLink(None, srcSystem=255, srcComponent=190)
        names = [s.name for s in self.w.ctrl.inputs]
        self.plan = []
        for m in self.w.inputs:
            cls = getattr(mod, f"MAVLink_{m.name.lower()}_message")
            idx = [names.index(s) for s in m.signals]
            self.plan.append((m, frozenset(m.readers), cls, idx, cls.fieldnames))

    def frames(self, k: int, cin: np.ndarray, blocks: set[str], flags: int) -> list[bytes]:
        t_us = k * self.w.tick_us
        out = []
        for m, readers, cls, idx, fieldnames in self.plan:
            if not blocks & readers:
                continue
            vals = {m.stamp: t_us}
            vals.update({k_: fixed_value(v) for k_, v in m.fixed})
            for f, i, sign in zip(m.wire, idx, m.signs):
                v = float(cin[i])
                vals[f] = -v if sign < 0 else v
            out.append(cls(*[vals.get(f, 0) for f in fieldnames]).pack(self.mav))   # fields we do not fill: 0
        out.append(self.mod.MAVLink_mbd_tick_message(t_us, flags).pack(self.mav))
        return out


def fly(progs: Programs, run: FlightRun, workdir: Path, faults: LinkFaults = LinkFaults(), ticks: int | None = None,
        progress=None) -> Flight:
    """Fly ``run``'s scenario (its first ``ticks``) with the firmware in the loop."""
    mod = progs.mavlink_module()
    w = progs.wire
    ctrl = w.ctrl
    loop = run.sim.loop
    n = ticks or run.signals.n_ticks
    exo = flight_exo(run, n)
    plant = Plant(progs.plant, run.sim.backend.desc.plant("truth"), ctrl, loop.layout, run.params, run.x0, exo)
    shadow = Shadow(progs.shadow, len(ctrl.inputs))
    packer = Packer(progs, mod)
    inj = Injector(faults)
    log = np.zeros((-(-n // loop.log_every), plant.n_log))
    out_idx = {s.name: i for i, s in enumerate(ctrl.outputs)}
    log_cols = [out_idx[nm] for nm in plant.ctrl_out_names]
    motor_i = [out_idx[m] for m in w.motors]
    other_i = [out_idx[m] for m in w.others]
    held = np.zeros(len(ctrl.outputs))          # the outputs as the host last heard them, controller order
    cmds = np.full(len(plant.cmds), FAILSAFE_THRUST_N)   # what the motors get before the firmware's first answer
    if plant.cmds != list(w.motors):
        raise RuntimeError(f"plant commands {plant.cmds} are not the controller's motors {w.motors}")
    due = [k for k in range(n) if due_blocks(ctrl, k)]
    f = Flight(log, *(np.zeros(0) for _ in range(6)), faults=faults.to_dict(), n_ticks=n)
    rows: list = []
    with pinned(link_cpu()):   # QEMU's threads and this one on one core: see link_cpu
        t0 = wall()
        link = Link(progs.elf, workdir, mod)
        try:
            for step, k in enumerate(due):
                k2 = due[step + 1] if step + 1 < len(due) else n
                cin = plant.sense(k)
                f.sent[k] = cin
                logs_here = any(j % loop.log_every == 0 for j in range(k, k2))
                frames = packer.frames(k, cin, due_blocks(ctrl, k), TICK_FLAGS["SEND_OUT"] if logs_here else 0)
                data = inj.step(step, frames, k * ctrl.tick_s)
                events = shadow.feed(data)
                link.send(data)
                for tick, kind, inputs in events:
                    if kind == EV_END:
                        raise FirmwareError("an injected fault made an end-of-flight message")
                    f.inputs[tick] = inputs
                    msgs = link.receive(lambda m, t=tick: m.get_type() == "MBD_STATUS"
                                        and m.time_usec == t * w.tick_us)
                    row = _answer(msgs, tick, w, f, len(w.motors))
                    rows.append(row)
                    cmds = np.asarray(row["controls"], dtype=np.float64)
                    held[motor_i] = cmds
                    if tick in f.outputs:
                        held[other_i] = f.outputs[tick]
                plant.advance(k, k2, cmds, held[log_cols].astype(np.float64), log)
                if progress and step % 200 == 0:
                    progress(k * ctrl.tick_s, n * ctrl.tick_s)
            # frames still delayed at the end are not sent (counted as delayed); the end goes out intact
            _send_end(link, shadow, mod.MAVLink_mbd_tick_message(n * w.tick_us, TICK_FLAGS["END"]).pack(packer.mav))
            rep = link.receive(lambda m: m.get_type() == "MBD_REPORT")[-1]
            f.report = {k_: getattr(rep, k_) for k_ in rep.fieldnames}
            f.qemu_exit = link.close()
        except BaseException:
            link.kill()
            raise
    f.wall_s = wall() - t0
    f.steps = len(due)
    f.bytes_out, f.bytes_in = link.bytes_out, link.bytes_in
    f.shadow = shadow.counts()
    f.faults["injected"] = dict(inj.counts, frames=inj.frames)
    f.ticks = np.array([r["tick"] for r in rows], dtype=np.int64)
    f.controls = np.array([r["controls"] for r in rows], dtype=np.float32).reshape(len(rows), len(w.motors))
    f.status = np.array([r["status"] for r in rows], dtype=np.int32)
    f.link = np.array([r["link"] for r in rows], dtype=np.int32)
    f.stale = np.array([r["stale"] for r in rows], dtype=np.int32)
    # MBD_STATUS of answer i carries the instructions of answer i-1; the report those of the last
    ins = [r["instr_prev"] for r in rows[1:]] + [[f.report[k_] for k_ in ("instr_rx", "instr_tick", "instr_tx",
                                                                          "instr_between")]] * bool(rows)
    f.instr = np.array(ins, dtype=np.int64).reshape(len(rows), 4)
    return f


def _send_end(link: Link, shadow: Shadow, end: bytes) -> None:
    """Send the end-of-flight message until the host's copy of the link logic recognises it. A damaged last
    frame (truncated, a flipped length byte, garbage holding a start byte) leaves the framer inside a frame
    that takes the end's bytes as its own; zeros, which start no frame, then finish any such frame."""
    for data in (end, bytes(FRAME_MAX) + end):
        kinds = [kind for _, kind, _ in shadow.feed(data)]
        if EV_TICK in kinds:
            raise FirmwareError("the end-of-flight message would run a tick")
        link.send(data)
        if EV_END in kinds:
            return
    raise FirmwareError("the host's copy of the link logic did not recognise the end-of-flight message")


def _answer(msgs, tick: int, w, f: Flight, n_motors: int) -> dict:
    t_us = tick * w.tick_us
    act = [m for m in msgs if m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec == t_us]
    st = msgs[-1]
    if len(act) != 1:
        raise FirmwareError(f"tick {tick}: {len(act)} HIL_ACTUATOR_CONTROLS in the answer ({msgs})")
    for m in msgs:
        if m.get_type() == "MBD_OUT" and m.time_usec == t_us:
            f.outputs[tick] = np.array([getattr(m, nm) for nm in w.others], dtype=np.float32)
    return {"tick": tick, "controls": np.array(act[0].controls[:n_motors], dtype=np.float32),
            "status": st.tick_status, "link": st.link, "stale": st.stale_ticks,
            "instr_prev": [st.instr_rx, st.instr_tick, st.instr_tx, st.instr_between]}
