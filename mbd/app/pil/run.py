"""`make pil`: the cross-compiled flight controller, processor-in-the-loop on an emulated STM32F405.

The driver: builds (mbd.codegen.firmware.program), records (records.py), replays (mbd.codegen.firmware.replay),
compares (compare.py) and reports (report.py).

The float controllers built by ``make cross`` run in a bare-metal program (codegen/firmware/) on QEMU's
``netduinoplus2`` (STM32F405, Cortex-M4F), fed with the controller inputs recorded tick by tick in the
simulator (``Simulator.record``, the c-float backend the SIL flies): the crash recovery and the
clothoid (spiral), every attitude and position step. The program reads the record and writes every
output, the tick status and the instructions the tick executed back to the host through semihosting
files. The host then compares:

1. with the host float build of the same code and the same float math library source: the generated C,
   the same replay (pil_main.c) and newlib's float libm (the source of the target's libm.a, Debian's
   ``newlib-source``) compiled for the host with the fused multiply-adds the ARM build has. Criterion:
   every output within 4 ulp or 1e-6 relative at every tick (measured: bit-identical);
2. with the simulator's own host float build (glibc libm; the SIL's c-float backend), whose
   ``sinf``/``powf``/... round differently in the last bit: every output within 4 ulp or 1e-4 of its
   full scale over the record (ulp alone cannot hold: the mixer torques are differences of motor
   commands and the differenced set-point rates cancel, so a 1-ulp change of a libm result is
   thousands of ulp of a near-zero torque);
3. with the double controller (generated/tde/tde.c, host) replayed on the same inputs: every output
   within 4 ulp or 1e-3 of its full scale, the motor commands within 1e-3 of F_max and the attitude
   set-points within 0.1 deg (the attitude tolerance of the float build, tests/test_codegen.py).

Instruction counts: TIM2 counts instructions exactly under ``-icount shift=0`` (see pil_target.c); every
run checks that 100 NOPs count 100 and every record is run twice and must count the same. Budgets at
168 MHz: the attitude loop (400 Hz) 420 000 cycles, the position loop (250 Hz) 672 000 cycles.

A corrupted record (NaN, +-Inf, +-1e30, out-of-range and extreme in-range values at chosen ticks) is
run on target and host: same outputs and status, inputs refused and outputs held.

Every registered law is run (``--controller`` chooses). Writes build/pil/REPORT.md and build/pil/report.json
of the project and prints the report.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from mbd.app.pil.compare import CPU_HZ, TOL_ULP, budgets, categories, compare, count_stats, safety
from mbd.app.pil.records import Controller, Record, corrupt, record
from mbd.app.pil.report import failures, render
from mbd.codegen.firmware.program import NEWLIB_HOST_FLAGS, build_host, build_target, elf_symbols, newlib_host
from mbd.codegen.firmware.replay import run_host, run_target
from mbd.codegen.firmware.toolchain import QEMU, QEMU_ARGS, ToolMissing, compiler_version, require, run
from mbd.codegen.generate import committed
from mbd.core import paths
from mbd.core.fsutil import atomic_write_text
from mbd.models import airframe
from mbd.models.controllers import CONTROLLERS
from mbd.sim.views import Columns, setpoint_euler

# scenario, seconds replayed from t = 0 (the controller state must be the one of the flight)
RECORDS = (("crash_recovery", 15.0), ("spiral", 20.0))
CORRUPT_BASE = ("crash_recovery", 8.0)

TOL_REL = 1e-6            # same code, same libm: elementwise relative
TOL_GLIBC_FS = 1e-4       # other libm: of the output's full scale over the record
TOL_DOUBLE_FS = 1e-3      # double controller: of the output's full scale
TOL_DOUBLE_MOTOR = 1e-3   # double controller: motor commands, of F_max (6.45 mN)
TOL_DOUBLE_ANGLE_DEG = 0.1  # double controller: attitude set-points (tests/test_codegen.py FLOAT_TOL, attitude)


def session(out: Path | str | None = None, controllers=None, records=RECORDS, repeat: bool = True,
            log=print) -> dict:
    """Build, run and compare everything for ``controllers`` (default: every registered law, in registration
    order) into ``out`` (default the project's ``build/pil``); returns {'report': ..., 'data': ...}."""
    require()
    controllers = tuple(CONTROLLERS) if controllers is None else tuple(controllers)
    out = Path(out if out is not None else paths.build_dir("pil")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    try:
        newlib = newlib_host(out)
        newlib_error = None
    except ToolMissing as e:
        newlib, newlib_error = None, str(e)
        log(f"pil: {e}; the comparison with the same libm on the host is skipped")
    tree = committed()
    ctrls = {name: Controller.of(tree, name) for name in controllers}
    rep = _header(budgets(next(iter(ctrls.values())).desc.schedule), newlib, newlib_error)
    data = {}
    for name in controllers:
        ctrl = ctrls[name]
        t0 = time.perf_counter()
        elf = build_target(tree, ctrl.prefix, out).elf
        prof = build_target(tree, ctrl.prefix, out, profile=True)
        hosts = {"glibc": build_host(tree, ctrl.prefix, "glibc", out),
                 "double": build_host(tree, ctrl.prefix, "double", out)}
        if newlib is not None:
            hosts["newlib"] = build_host(tree, ctrl.prefix, "newlib", out, newlib)
        log(f"pil: {ctrl.prefix}: built target and host programs in {time.perf_counter() - t0:.1f} s")
        crep = {"prefix": ctrl.prefix, "elf": paths.shown(elf),
                "symbols": elf_symbols(elf), "attitude_loop": ctrl.attitude, "position_loop": ctrl.position,
                "airframe": airframe.current().name, "tick_budget": tick_budget(name), "records": {}}
        for rec in _records(ctrl, records):
            wd = out / name / rec.name
            tgt = run_target(elf, rec.inputs, wd, len(ctrl.outputs))
            again = run_target(elf, rec.inputs, wd / "again", len(ctrl.outputs)) if repeat else None
            profiled = run_target(prof.elf, rec.inputs, wd / "profile", len(ctrl.outputs),
                                  prof_names=list(prof.profiled))
            host = {v: run_host(exe, rec.inputs, wd / f"host-{v}", len(ctrl.outputs)) for v, exe in hosts.items()}
            crep["records"][rec.name] = _record_report(ctrl, rec, tgt, again, profiled, host)
            data[(name, rec.name)] = {"record": rec, "target": tgt, "again": again, "host": host, "ctrl": ctrl}
            log(f"pil: {ctrl.prefix} {rec.name}: {len(rec.inputs)} ticks in {tgt.wall_s:.2f} s of QEMU")
        rep["controllers"][name] = crep
    return {"report": rep, "data": data}


def tick_budget(name: str) -> dict[str, int]:
    """The law's most instructions per tick kind on the current airframe (its registration's tick_budget)."""
    af = airframe.current().name
    return {kind: n for a, kind, n in CONTROLLERS[name].tick_budget if a == af}


def _header(b: dict, newlib, newlib_error) -> dict:
    """The report's tools, budgets, tolerances (its controllers follow)."""
    return {"qemu": run([QEMU, "--version"]).stdout.splitlines()[0], "qemu_args": list(QEMU_ARGS),
            "compiler": compiler_version(), "cpu_hz": CPU_HZ,
            "budget_cycles": {"attitude": b["attitude"], "position": b["position"]},
            "tick_budget_cycles": b["tick"],
            "newlib_host": None if newlib is None else {"version": newlib["version"], "flags": list(NEWLIB_HOST_FLAGS),
                                                        "fused_ops": newlib["fused"]},
            "newlib_host_missing": newlib_error,
            "tolerances": {"ulp": TOL_ULP, "rel_same_libm": TOL_REL, "glibc_of_full_scale": TOL_GLIBC_FS,
                           "double_of_full_scale": TOL_DOUBLE_FS, "double_motor_of_F_max": TOL_DOUBLE_MOTOR,
                           "double_setpoint_angle_deg": TOL_DOUBLE_ANGLE_DEG},
            "controllers": {}}


def _records(ctrl: Controller, records) -> list[Record]:
    """The records flown in the simulator, and the corrupted copy of the first seconds of one of them."""
    recs = [record(ctrl, sc, s) for sc, s in records]
    base = next((r for r in recs if r.name == CORRUPT_BASE[0]), None)
    n_base = int(CORRUPT_BASE[1] / ctrl.desc.tick_s)
    if base is None or len(base.inputs) < n_base:
        base = record(ctrl, *CORRUPT_BASE)
    recs.append(corrupt(Record(base.name, base.inputs[:n_base], base.sim_y[:n_base], base.sim_status[:n_base]),
                        ctrl))
    return recs


def _record_report(ctrl: Controller, rec: Record, tgt, again, profiled, host: dict) -> dict:
    """One record on the target: counts, repeat, and the comparisons with the host builds."""
    n = len(rec.inputs)
    r = {"ticks": n, "seconds": n * ctrl.desc.tick_s, "qemu_wall_s": round(tgt.wall_s, 3),
         "emulated_mips": float(tgt.count.astype(np.float64).sum() / tgt.wall_s / 1e6),
         "init_status": tgt.init_status, "counter_overhead": tgt.overhead, "nop100": tgt.nop100,
         "stack_bytes": tgt.stack_bytes, "status_counts": {str(k): int(v) for k, v in
                                                           zip(*np.unique(tgt.status, return_counts=True))},
         "counts": count_stats(tgt.count, ctrl), "categories": categories(tgt, profiled, ctrl),
         "profile_outputs_identical": bool(np.array_equal(tgt.y.view("<u4"), profiled.y.view("<u4"))
                                           and np.array_equal(tgt.status, profiled.status))}
    if again is not None:
        r["repeat_identical"] = {"counts": bool(np.array_equal(tgt.count, again.count)),
                                 "outputs": bool(np.array_equal(tgt.y.view("<u4"), again.y.view("<u4"))),
                                 "status": bool(np.array_equal(tgt.status, again.status))}
    if "newlib" in host:
        r["vs_host_same_libm"] = compare(tgt.y, host["newlib"].y, ctrl.outputs, rel=TOL_REL)
        r["vs_host_same_libm"]["status_equal"] = bool(np.array_equal(tgt.status, host["newlib"].status))
    r["vs_host_glibc"] = compare(tgt.y, host["glibc"].y, ctrl.outputs, fs=TOL_GLIBC_FS)
    r["vs_host_glibc"]["status_equal"] = bool(np.array_equal(tgt.status, host["glibc"].status))
    r["vs_double"] = compare(tgt.y, host["double"].y, ctrl.outputs, fs=TOL_DOUBLE_FS,
                             motor_fs=TOL_DOUBLE_MOTOR * ctrl.f_max)
    r["vs_double"]["status_equal"] = bool(np.array_equal(tgt.status, host["double"].status))
    r["vs_double"]["max_setpoint_angle_deg"] = setpoint_angle_deg(ctrl, tgt.y, host["double"].y)
    if not rec.corrupted:
        # the simulator's own per-tick record, replayed on the host: must be reproduced exactly
        r["host_replays_sim_record"] = bool(np.array_equal(host["glibc"].y.view("<u4"), rec.sim_y.view("<u4"))
                                            and np.array_equal(host["glibc"].status, rec.sim_status))
    else:
        r["corrupted"] = [{"tick": k, "input": i, "value": str(v)} for k, i, v in rec.corrupted]
        r["safe"] = safety(tgt, rec, ctrl)
    return r


def setpoint_angle_deg(ctrl: Controller, y: np.ndarray, ref: np.ndarray) -> float:
    """The largest difference of the attitude set-point's ZYX angles [deg] between two replays (the law's own
    angles where it outputs them, else of its quaternion: mbd.sim.views)."""
    a = setpoint_euler(Columns(ctrl.outputs, y.astype(np.float64)))
    b = setpoint_euler(Columns(ctrl.outputs, ref.astype(np.float64)))
    d = np.abs(a - b)
    if "sp_phi" not in ctrl.outputs:          # angles of a quaternion: the yaw's difference the short way
        d = np.minimum(d, 2 * np.pi - d)
    return float(np.degrees(np.max(d)))


def run_pil(out: Path | str | None = None, controllers=None, quiet: bool = False) -> dict:
    """Everything of `make pil`; writes and prints the report (default into the project's ``build/pil``).
    Raises when a check fails."""
    out = Path(out if out is not None else paths.build_dir("pil"))
    res = session(out, controllers, log=(lambda *a: None) if quiet else print)
    rep = res["report"]
    # the build folder keeps the extracted newlib sources between runs (not swapped whole); the reports
    # are replaced atomically one by one
    atomic_write_text(out / "report.json", json.dumps(rep, indent=1) + "\n")
    text = render(rep)
    atomic_write_text(out / "REPORT.md", text)
    if not quiet:
        print(text)
        print(f"wrote {out / 'REPORT.md'} and {out / 'report.json'}")
    problems = failures(rep)
    if problems:
        raise RuntimeError("PIL checks failed:\n  " + "\n  ".join(problems))
    return rep

