"""Closed-loop HIL (`make hil`): the float controller's firmware on QEMU netduinoplus2 flies the truth plant on
the host over MAVLink 2, in lockstep.

Needs what the PIL needs (gcc-arm-none-eabi, libnewlib-arm-none-eabi, qemu-system-arm, newlib-source): skipped
without them, except in CI (CI=true), where a missing tool is a failure.

Flights are shortened (the emulated UART runs the loop at about a third of real time): hover in gusts 2 s,
crash recovery 6 s (the 0.5 s shutdown of every motor at 5 s and the restart), every registered law, compared
bit for bit with the simulator's closed loop built with the target's libm; link faults on short flights.
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from helpers import assert_same_bits, missing_tool

from mbd.app.hil import run as hil
from mbd.app.hil.faults import KINDS, LinkFaults
from mbd.codegen.firmware import toolchain as tools
from mbd.codegen.firmware.hil.build import FAILSAFE_AFTER_S, FAILSAFE_THRUST_N
from mbd.codegen.firmware.hil.wire import wire
from mbd.codegen.generate import committed
from mbd.core.errors import ModelError
from mbd.models.controllers import CONTROLLERS

LAWS = tuple(CONTROLLERS)          # every registered law flies the HIL


@pytest.fixture(scope="module")
def toolchain():
    miss = tools.missing_packages()
    if miss or tools.newlib_tarball() is None:
        missing_tool(f"HIL tests need {', '.join(miss) or tools.NEWLIB_SOURCE_PACKAGE}: "
                 f"apt-get install {' '.join(tools.PIL_PACKAGES)} {tools.NEWLIB_SOURCE_PACKAGE}")


def _fly(tmp_path_factory, name, scenarios, controllers, seconds, faults=LinkFaults()):
    out = tmp_path_factory.mktemp(name) / "hil"
    doc = hil.run_hil(scenarios, controllers, out=out, faults=faults, seconds=seconds,
                      build_dir=tmp_path_factory.getbasetemp() / "hil-build", echo=lambda *a: None)
    return out, doc


@pytest.fixture(scope="module")
def clean(toolchain, tmp_path_factory):
    """hover_gusts 2 s and crash_recovery 6 s (through the shutdown), every registered law, no faults."""
    a = _fly(tmp_path_factory, "hover", ("hover_gusts",), LAWS, 2.0)
    b = _fly(tmp_path_factory, "crash", ("crash_recovery",), LAWS, 6.0)
    return {"hover_gusts": a, "crash_recovery": b}


@pytest.fixture(scope="module")
def faulty(toolchain, tmp_path_factory):
    """1 % of every fault kind on every frame to the firmware, 1.5 s of hover in gusts."""
    return _fly(tmp_path_factory, "faults", ("hover_gusts",), ("tde",), 1.5, LinkFaults.parse("all=0.01", 3))


# --- the wire format (no QEMU) --------------------------------------------------------------------------
@pytest.mark.parametrize("key", LAWS)
def test_wire_format_carries_every_input_once_from_the_description(key):
    c = committed().desc.controller(key, "refined", "f32")
    w = wire(c)
    carried = [s for m in w.inputs for s in m.signals]
    assert sorted(carried) == sorted(s.name for s in c.inputs)          # each input exactly once
    std = {s for m in w.inputs if m.standard for s in m.signals}
    assert not {s for s in std if s.startswith("meas_q") or s.endswith("psi")}   # would round in NED: dialect
    for m in w.inputs:        # each message read by exactly the loops that read its signals
        assert set(m.readers) == {st.block for st in c.steps for s in m.signals if (s, "in") in st.inputs}
    assert set(w.motors) | set(w.others) == {s.name for s in c.outputs} and w.motors == c.motor_outputs


# --- equal to the SIL with the target's libm ----------------------------------------------------------------
@pytest.mark.parametrize("scenario", ["hover_gusts", "crash_recovery"])
@pytest.mark.parametrize("ctrl", LAWS)
def test_hil_flight_is_the_sil_flight_with_the_targets_libm_bit_for_bit(clean, scenario, ctrl):
    out, doc = clean[scenario]
    d = doc["flights"][scenario][ctrl]
    assert doc["meta"]["complete"], doc["meta"]["failures"]
    assert d["vs_reference"]["bit_identical"], d["vs_reference"]
    assert d["vs_reference"]["samples"] == d["ticks"] // 5
    assert d["vs_replay"]["commands_identical"] and d["vs_replay"]["status_identical"]
    assert d["inputs"]["intact"] and d["inputs"]["values_missing"] > 0   # fields of loops not due are not sent
    assert d["firmware"]["exit"] == 0 and d["firmware"]["nop100"] == 100
    assert d["firmware"]["counts"]["refused"] == 0 and d["firmware"]["counts"]["crc_errors"] == 0
    assert d["link_counts_agree"]
    assert d["safety"]["commands_finite"] and d["safety"]["commands_in_range"]
    if scenario == "crash_recovery":
        assert d["metrics"]["finite"]


def test_hil_writes_summary_npz_and_plots_like_sil(clean):
    for scenario, (out, doc) in clean.items():
        assert json.loads((out / "summary.json").read_text())["flights"][scenario]["tde"]["scenario"] == scenario
        for ctrl in LAWS:
            with np.load(out / f"{scenario}_{ctrl}.npz") as z:
                assert z["log"].shape[0] == len(z["t"]) and np.isfinite(z["log"]).all()
                meta = json.loads(str(z["meta"]))
                assert meta["backend"].startswith("hil")
        assert (out / "plots" / f"{scenario}.png").exists()
        assert (out / "mbd_tde_f32.xml").read_text().count("<message ") >= 5


def test_instruction_counts_include_mavlink_and_fit_the_budgets(clean):
    for scenario, (out, doc) in clean.items():
        for ctrl, d in doc["flights"][scenario].items():
            w = d["instructions"]["worst_tick"]
            kinds = d["instructions"]["per_kind"]
            assert w["instructions"] == max(k["max_total"] for k in kinds.values())
            assert w["rx"] > w["controller"] > 0 and w["tx"] > 0        # MAVLink handling is counted
            assert 0 < w["share_of_400Hz_budget"] < 0.25
            assert kinds["position"]["max_rx"] > kinds["attitude"]["max_rx"]   # more bytes on a position tick
            assert kinds["both"]["max_tick"] > max(kinds["attitude"]["max_tick"], kinds["position"]["max_tick"])


def test_the_firmwares_controller_counts_are_the_pils_on_the_same_inputs(toolchain, tmp_path_factory):
    """An independent measure of the HIL's instruction counts: the inputs the firmware ran each tick on,
    replayed by the PIL program (pil_main.c, another program on the same emulated core) on the same
    controller. Per answered tick the firmware's count of its controller tick is the PIL's count of that
    tick plus its copy of the received slots into the inputs (one constant per kind of tick); the
    commands are the same bits. A count taken from the wrong answer (MBD_STATUS carries the previous
    one's) would not be."""
    from mbd.app.hil import checks
    from mbd.app.hil.lockstep import fly
    from mbd.app.hil.run import HilRun, shortened
    from mbd.app.pil.compare import kinds_of
    from mbd.codegen.firmware.hil.build import build
    from mbd.codegen.firmware.program import build_target
    from mbd.codegen.firmware.replay import run_target
    from mbd.sim.values import controller_values
    from mbd.sim.scenario import load_scenario

    tree = committed()
    work = tmp_path_factory.mktemp("hil-vs-pil")
    c = tree.desc.controller("tde", "refined", "f32")
    progs = build(tree, c.prefix, tmp_path_factory.getbasetemp() / "hil-build")
    sc = shortened(load_scenario("crash_recovery"), 0.4)
    run = HilRun(sc, "tde", controller_values(("tde",))["tde"], None, progs, work / "hil", None, None)
    f = fly(progs, run, work / "hil")
    pil = run_target(build_target(tree, c.prefix, work / "pil").elf, checks.replay_inputs(f, len(c.inputs)),
                     work / "pil" / "run", len(c.outputs))
    motors = [[s.name for s in c.outputs].index(m) for m in progs.wire.motors]
    assert_same_bits(f.controls, pil.y[f.ticks][:, motors], progs.wire.motors, "HIL vs PIL commands")
    extra = f.instr[:, 1] - pil.count[f.ticks].astype(np.int64)
    for kind, m in kinds_of(f.ticks, c.schedule).items():
        if m.any():
            assert len(np.unique(extra[m])) == 1, (kind, np.unique(extra[m]))
            assert 0 <= extra[m][0] < 1000, (kind, extra[m][0])


# --- link faults -----------------------------------------------------------------------------------------
def test_link_faults_no_crash_no_hang_every_damaged_frame_rejected(faulty):
    out, doc = faulty
    d = doc["flights"]["hover_gusts"]["tde"]
    inj, fw = d["faults"]["injected"], d["firmware"]["counts"]
    assert all(inj[k] > 0 for k in KINDS), inj                   # every kind happened
    assert d["firmware"]["exit"] == 0                              # no crash, no hang: it ran to the end
    assert d["link_counts_agree"]                                  # the firmware saw exactly the bytes sent
    assert fw["crc_errors"] >= inj["corrupt"] > 0                  # bit flips (and truncations) rejected
    assert fw["late"] > 0 and fw["duplicates"] > 0 and fw["refused"] > 0
    assert d["inputs"]["intact"] and d["inputs"]["values_used"] > 0   # no damaged value ever used
    assert d["vs_replay"]["commands_identical"] and d["vs_replay"]["status_identical"]
    assert d["safety"]["commands_finite"] and d["safety"]["commands_in_range"] and d["safety"]["log_finite"]
    assert not d["vs_reference"]["bit_identical"]                  # the faults did change the flight


def test_link_faults_are_seeded(toolchain, tmp_path_factory):
    """The same fault seed twice: the same flight; another seed: another pattern of faults and another flight."""
    runs = [_fly(tmp_path_factory, f"seeded{i}", ("hover_gusts",), ("pid",), 0.5, LinkFaults.parse("all=0.02", seed))
            for i, seed in enumerate((11, 11, 12))]
    docs = [doc["flights"]["hover_gusts"]["pid"] for _, doc in runs]
    logs = []
    for (out, _), d in zip(runs, docs):
        d.pop("speed")
        with np.load(out / "hover_gusts_pid.npz") as z:
            logs.append(z["log"])
    assert docs[0] == docs[1] and np.array_equal(logs[0].view("<u8"), logs[1].view("<u8"))
    assert docs[2]["faults"]["injected"] != docs[0]["faults"]["injected"]
    assert docs[2]["firmware"]["counts"] != docs[0]["firmware"]["counts"]
    assert not np.array_equal(logs[2].view("<u8"), logs[0].view("<u8"))


def test_sensor_outage_holds_then_failsafe_then_recovers(toolchain, tmp_path_factory):
    out, doc = _fly(tmp_path_factory, "outage", ("hover_gusts",), ("pid",), 0.6, LinkFaults.parse("outage=0.2:0.4"))
    d = doc["flights"]["hover_gusts"]["pid"]
    fw = d["firmware"]["counts"]
    assert fw["refused"] > 0 and fw["failsafe_ticks"] > 0 and fw["missed"] == 0
    assert d["vs_replay"]["failsafe_ticks"] > 0 and d["vs_replay"]["commands_identical"]
    with np.load(out / "hover_gusts_pid.npz") as z:
        t, log, names = z["t"], z["log"], list(z["names"])
    f = log[:, names.index("cmd_F_1")]
    fs = (t >= 0.2 + FAILSAFE_AFTER_S + 0.01) & (t < 0.4)
    hold = (t > 0.21) & (t < 0.2 + FAILSAFE_AFTER_S - 0.01)
    assert np.all(f[fs] == FAILSAFE_THRUST_N)                      # declared failsafe past the timeout
    assert np.all(f[hold] == f[hold][0]) and f[hold][0] > 0        # held last valid command before it
    assert np.all(f[t > 0.42] > 0)                                 # data back: control back


# --- bad input -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("args, needle", [
    (["--scenario", "nope"], "--scenario"), (["--controller", "xyz"], "--controller"),
    (["--faults", "corrupt=1.5"], "corrupt = 1.5"), (["--faults", "bogus=0.1"], "'bogus'"),
    (["--faults", "outage=3:1"], "outage"), (["--seconds", "0"], "--seconds")])
def test_bad_input_one_line_exit_2_no_output(tmp_path, args, needle):
    out = tmp_path / "hil"
    res = subprocess.run([sys.executable, "-m", "mbd", "hil", *args, "--out", str(out)], capture_output=True,
                         text=True)
    assert res.returncode == 2, res.stderr
    assert needle in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_fault_rates_outside_0_1_refused():
    with pytest.raises(ModelError, match="allowed: a rate in"):
        LinkFaults.parse("drop=-0.1")
