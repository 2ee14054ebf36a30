"""Cross build for a Cortex-M4F and processor-in-the-loop on an emulated STM32F405 (`make cross`, `make pil`).

Needs gcc-arm-none-eabi, libnewlib-arm-none-eabi and qemu-system-arm (and newlib-source for the host
build with the target's math library). Without them these tests are skipped with the apt-get line to
run, except in CI (CI=true), where a missing tool is a failure.

One PIL session (every registered law, the crash recovery and the spiral, a corrupted record, each run twice
on the target) is shared by the tests; they check the arrays it returns, not only its report.
"""
from __future__ import annotations

import subprocess

import numpy as np
import pytest
from helpers import assert_same_bits, missing_tool

from mbd.app.pil import compare as cmp
from mbd.app.pil import report as pilrep
from mbd.app.pil import run as pil
from mbd.codegen.firmware import cross
from mbd.codegen.firmware import toolchain as tools
from mbd.codegen.generate import committed
from mbd.models.controllers import CONTROLLERS as REGISTERED

CONTROLLERS = tuple(REGISTERED)          # every registered law runs on the target


@pytest.fixture(scope="module")
def toolchain():
    miss = tools.missing_packages()
    if miss:
        missing_tool(f"cross/PIL tests need {', '.join(miss)}: "
                 f"apt-get install {' '.join(tools.PIL_PACKAGES)} {tools.NEWLIB_SOURCE_PACKAGE}")


@pytest.fixture(scope="module")
def cross_report(toolchain, tmp_path_factory):
    out = tmp_path_factory.mktemp("cross")
    return out, cross.run_cross(out, quiet=True)


@pytest.fixture(scope="module")
def session(toolchain, tmp_path_factory):
    out = tmp_path_factory.mktemp("pil")
    res = pil.session(out, CONTROLLERS, log=lambda *a: None)
    res["out"] = out
    return res


def _runs(session, corrupted=None):
    for (name, rec), d in session["data"].items():
        if corrupted is None or corrupted == bool(d["record"].corrupted):
            yield name, rec, d


# --- make cross ------------------------------------------------------------------------
def test_cross_builds_library_header_size_and_stack_report(cross_report):
    out, rep = cross_report
    assert (out / "REPORT.md").exists() and (out / "report.json").exists()
    text = (out / "REPORT.md").read_text()
    for lib in rep["libraries"]:
        p = lib["prefix"]
        assert (out / f"lib{p}.a").exists() and (out / f"{p}.h").exists()
        t = lib["size"]["total"]
        assert t["text"] > 1000 and t["data"] == 0 and t["bss"] == 0   # no global state: the caller owns it
        assert {o["object"] for o in lib["size"]["objects"]} == {f"{p}.o", f"{p}_math.o"}
        funcs = {r["function"]: r for r in lib["stack"]}
        for f in (f"{p}_tick", f"{p}_init", f"{p}_step_{committed().desc.controllers[p].schedule.fastest}"):
            assert f in funcs and funcs[f]["kind"] == "static", f
        assert lib["tick_stack"]["bytes"] >= funcs[f"{p}_tick"]["bytes"] > 0
        assert lib["forbidden"] == [], lib["forbidden"]
        assert f"text {t['text']} B, data {t['data']} B, bss {t['bss']} B" in text
        assert f"| {p}_tick |" in text


def test_cross_objects_are_cortex_m4f_hard_float(cross_report):
    out, _ = cross_report
    attrs = subprocess.run(["arm-none-eabi-readelf", "-A", out / "libtde_f32.a"], capture_output=True,
                           text=True, check=True).stdout
    assert "Tag_CPU_arch: v7E-M" in attrs and "Tag_CPU_arch_profile: Microcontroller" in attrs, attrs[:400]
    assert "Tag_FP_arch: VFPv4-D16" in attrs        # fpv4-sp-d16
    assert "Tag_ABI_HardFP_use: SP only" in attrs   # single precision only
    assert "Tag_ABI_FP_number_model: IEEE 754" in attrs
    assert "Tag_ABI_VFP_args: VFP registers" in attrs   # -mfloat-abi=hard


# --- the linked PIL program ------------------------------------------------------------
@pytest.mark.parametrize("name", CONTROLLERS)
def test_linked_program_has_no_double_helpers_and_no_malloc(session, name):
    elf = session["out"] / name / "pil.elf"
    nm = subprocess.run(["arm-none-eabi-nm", elf], capture_output=True, text=True, check=True).stdout
    syms = {line.split()[-1] for line in nm.splitlines() if line.strip()}
    assert f"{name}_f32_tick" in syms and "sinf" in syms     # the controller and float libm are in
    assert not [s for s in syms if s.startswith("__aeabi_d")], "double-precision helpers linked"
    assert not syms & {"malloc", "free", "calloc", "realloc", "_malloc_r", "_free_r", "_sbrk", "_sbrk_r"}
    assert session["report"]["controllers"][name]["symbols"]["forbidden"] == []


@pytest.mark.parametrize("name", CONTROLLERS)
def test_the_linked_programs_record_rows_are_the_controllers_width(session, name):
    """Read from the built ELF itself: pil_main.c's transfer buffers hold CHUNK rows of N_IN input floats and
    of N_OUT outputs plus status and count, so their sizes give the input and output counts the program was
    compiled with; they are the widths of the records the host writes and reads (the Controller)."""
    elf = session["out"] / name / "pil.elf"
    nm = subprocess.run(["arm-none-eabi-nm", "-S", elf], capture_output=True, text=True, check=True).stdout
    size = {parts[-1]: int(parts[1], 16) for parts in (line.split() for line in nm.splitlines()) if len(parts) == 4}
    chunk = 128                                      # CHUNK of pil_main.c: ticks per transfer
    ctrl = session["data"][(name, "crash_recovery")]["ctrl"]
    assert size["in_raw"] == chunk * 4 * len(ctrl.inputs)
    assert size["out_raw"] == chunk * 4 * (len(ctrl.outputs) + 2)
    assert session["data"][(name, "crash_recovery")]["record"].inputs.shape[1] == len(ctrl.inputs)


# --- outputs -----------------------------------------------------------------------------
def test_records_cover_crash_recovery_and_spiral_with_every_step(session):
    for name, rec, d in _runs(session, corrupted=False):
        n = len(d["record"].inputs)
        assert n * d["ctrl"].desc.tick_s >= 2.0
        kinds = cmp.tick_kinds(n, d["ctrl"])
        assert kinds["attitude"].sum() + kinds["both"].sum() == -(-n // d["ctrl"].loops[d["ctrl"].attitude])
        assert kinds["position"].sum() + kinds["both"].sum() == -(-n // d["ctrl"].loops[d["ctrl"].position])
        if rec == "crash_recovery":
            assert n >= 11000 + 2 * 2000           # the 0.5 s shutdown at 5 s and the recovery after it
    assert {rec for _, rec, _ in _runs(session, corrupted=False)} == {"crash_recovery", "spiral"}


def test_host_replay_reproduces_the_simulators_record(session):
    for name, rec, d in _runs(session, corrupted=False):
        h = d["host"]["glibc"]
        assert np.array_equal(h.y.view("<u4"), d["record"].sim_y.view("<u4")), (name, rec)
        assert np.array_equal(h.status, d["record"].sim_status), (name, rec)


def _within(y, ref, fs):
    """Within cmp.TOL_ULP ulp or ``fs`` of each output's full scale over the record (where the builds differ
    by design: another libm, another precision)."""
    u = cmp.ulp_distance(y, ref)
    diff = np.abs(y.astype(np.float64) - ref.astype(np.float64))
    return (u <= cmp.TOL_ULP) | (diff <= fs * np.max(np.abs(ref.astype(np.float64)), axis=0)), u


def test_pil_equals_host_float_build_with_the_same_libm_bit_for_bit(session):
    """The target and the host build of the same code with the target's newlib float math: every output of
    every tick the same float32 bits, and the same status."""
    if session["report"]["newlib_host"] is None:
        missing_tool(session["report"]["newlib_host_missing"])
    for name, rec, d in _runs(session):
        t, h = d["target"], d["host"]["newlib"]
        assert_same_bits(t.y, h.y, d["ctrl"].outputs, f"{name}/{rec}")
        assert np.array_equal(t.status, h.status), (name, rec)


def test_pil_within_1e_4_of_full_scale_of_the_glibc_build_whose_libm_rounds_differently(session):
    """Not equal by design: the SIL's host float build links glibc's libm, whose sinf/powf/... round other last
    bits than newlib's; one ulp of a libm result is thousands of ulp of a near-zero mixer torque, so the
    tolerance is 1e-4 of each output's full scale (pil.TOL_GLIBC_FS; measured at most 4.6e-6)."""
    for name, rec, d in _runs(session):
        t, h = d["target"], d["host"]["glibc"]
        ok, _u = _within(t.y, h.y, pil.TOL_GLIBC_FS)
        assert ok.all(), (name, rec, np.argwhere(~ok)[:3])
        assert np.array_equal(t.status, h.status), (name, rec)


def test_pil_within_float_tolerances_of_the_double_controller(session):
    """Not equal by design (float against double): 1e-3 of full scale, motors 1e-3 F_max, set-points 0.1 deg."""
    for name, rec, d in _runs(session):
        t, h, ctrl = d["target"], d["host"]["double"], d["ctrl"]
        ok, _ = _within(t.y, h.y, pil.TOL_DOUBLE_FS)
        assert ok.all(), (name, rec, [ctrl.outputs[j] for j in np.argwhere(~ok)[:3, 1]])
        motors = [ctrl.outputs.index(m) for m in ctrl.desc.motor_outputs]
        assert np.abs(t.y[:, motors] - h.y[:, motors]).max() <= pil.TOL_DOUBLE_MOTOR * ctrl.f_max
        assert pil.setpoint_angle_deg(ctrl, t.y, h.y) <= pil.TOL_DOUBLE_ANGLE_DEG
        assert np.array_equal(t.status, h.status), (name, rec)


# --- instruction counts ----------------------------------------------------------------------
def test_instruction_counts_are_exact_and_identical_run_to_run(session):
    for name, rec, d in _runs(session):
        t, again = d["target"], d["again"]
        assert t.nop100 == 100, "TIM2 under -icount shift=0 must count one per instruction"
        assert np.array_equal(t.count, again.count), (name, rec)
        assert np.array_equal(t.y.view("<u4"), again.y.view("<u4")) and np.array_equal(t.status, again.status)
        assert t.count.min() > 0


def test_budget_report_gives_attitude_position_and_worst_tick(session):
    rep = session["report"]
    assert rep["budget_cycles"] == {"attitude": 420000, "position": 672000}
    for name, rec, d in _runs(session):
        r = rep["controllers"][name]["records"][rec]["counts"]
        count, ctrl = d["target"].count, d["ctrl"]
        kinds = cmp.tick_kinds(len(count), ctrl)
        assert r["attitude_step"]["tick_max"] == count[kinds["attitude"]].max()
        assert r["position_step"]["tick_max"] == count[kinds["position"]].max()
        assert r["worst_tick"]["instructions"] == count.max()
        assert r["attitude_step"]["share_of_400Hz_budget"] == pytest.approx(count[kinds["attitude"]].max() / 420000)
        assert r["position_step"]["share_of_250Hz_budget"] == pytest.approx(count[kinds["position"]].max() / 672000)
        # the controller's work per loop: well under 2 % of that loop's budget
        assert r["attitude_step"]["share_of_400Hz_budget"] < pilrep.SHARE_LIMIT, (name, rec, r["attitude_step"])
        assert r["position_step"]["share_of_250Hz_budget"] < pilrep.SHARE_LIMIT, (name, rec, r["position_step"])
        # even a tick that runs both loops stays under 2 % of the 400 Hz period
        assert r["worst_tick"]["share_of_400Hz_budget"] < pilrep.SHARE_LIMIT, (name, rec, r["worst_tick"])
    text = pilrep.render(rep)
    for key in ("attitude / 400 Hz", "position / 250 Hz", "worst / 400 Hz", "worst tick"):
        assert key in text
    assert pilrep.failures(rep) == []


# --- corrupted inputs ------------------------------------------------------------------------
def test_corrupted_record_gives_same_safe_outputs_and_status_on_target_and_host(session):
    runs = list(_runs(session, corrupted=True))
    assert {name for name, _, _ in runs} == set(CONTROLLERS)
    for name, rec, d in runs:
        t, ctrl, u = d["target"], d["ctrl"], d["record"].inputs
        assert np.isnan(u).any() and np.isinf(u).any() and (np.abs(u) >= 1e30).any()
        safe = session["report"]["controllers"][name]["records"][rec]["safe"]
        assert safe["refused_exactly_there"] and safe["outputs_held"], safe
        assert safe["all_finite"] and safe["motors_in_range"], safe
        refused = (t.status & ctrl.input_invalid) != 0
        assert refused.sum() == safe["invalid_ticks"] > 30   # only ticks that run a loop read inputs
        for variant in ("newlib", "glibc"):
            if variant in d["host"]:
                assert np.array_equal(t.status, d["host"][variant].status), variant
        if "newlib" in d["host"]:
            assert_same_bits(t.y, d["host"]["newlib"].y, ctrl.outputs, f"{name}/{rec}")
        ok, _ = _within(t.y, d["host"]["glibc"].y, pil.TOL_GLIBC_FS)
        assert ok.all()


# --- without the tools -------------------------------------------------------------------------
def test_missing_tools_are_named_with_their_apt_packages(monkeypatch):
    monkeypatch.setattr(tools.shutil, "which", lambda name: None)
    assert set(tools.missing_packages()) == {"gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "qemu-system-arm"}
    with pytest.raises(tools.ToolMissing, match="apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi "
                                                    "qemu-system-arm"):
        tools.require()
    with pytest.raises(tools.ToolMissing, match="apt-get install gcc-arm-none-eabi"):
        tools.require_cross()
