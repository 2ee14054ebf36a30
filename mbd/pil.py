"""`make pil`: the cross-compiled flight controller, processor-in-the-loop on an emulated STM32F405.

The float controllers built by ``make cross`` run in a bare-metal program (codegen/target/) on QEMU's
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

Writes build/pil/REPORT.md and build/pil/report.json and prints the report.
"""
from __future__ import annotations

import glob
import json
import os
import re
import shutil
import struct
import sys
import tarfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mbd import cross
from mbd.cross import run

ROOT = Path(__file__).resolve().parent.parent
TARGET_SRC = ROOT / "codegen" / "target"
GENERATED = ROOT / "generated"
BUILD = ROOT / "build" / "pil"

QEMU = "qemu-system-arm"
QEMU_ARGS = ("-M", "netduinoplus2", "-nographic", "-monitor", "none", "-serial", "none",
             "-semihosting-config", "enable=on,target=native", "-icount", "shift=0")
NEWLIB_TARBALLS = "/usr/src/newlib/newlib-*.tar.*"
APT_PACKAGES = ("gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "qemu-system-arm")
NEWLIB_SOURCE_PACKAGE = "newlib-source"

CPU_HZ = 168_000_000
TICK_S = 0.0005
BUDGET = {"attitude": CPU_HZ // 400, "position": CPU_HZ // 250}   # 420000, 672000 cycles
TICK_BUDGET = int(CPU_HZ * TICK_S)                                # 84000 cycles
SHARE_LIMIT = 0.02                                                # the issue's "well under 2 %"

# scenario, seconds replayed from t = 0 (the controller state must be the one of the flight)
RECORDS = (("crash_recovery", 15.0), ("spiral", 20.0))
CORRUPT_BASE = ("crash_recovery", 8.0)
CONTROLLERS = {"tde": "tde_f32", "pid": "pid_f32"}

TOL_ULP = 4
TOL_REL = 1e-6            # same code, same libm: elementwise relative
TOL_GLIBC_FS = 1e-4       # other libm: of the output's full scale over the record
TOL_DOUBLE_FS = 1e-3      # double controller: of the output's full scale
TOL_DOUBLE_MOTOR = 1e-3   # double controller: motor commands, of F_max (6.45 mN)
TOL_DOUBLE_ANGLE_DEG = 0.1  # double controller: attitude set-points (tests/test_codegen.py FLOAT_TOL, attitude)

STRICT = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Werror")
IN_MAGIC, OUT_MAGIC = 0x31494C50, 0x314F4C50

# newlib float math compiled for the host (libm/math and libm/common, classic fdlibm code)
NEWLIB_MATH = ("sf_sin", "sf_cos", "sf_tan", "wf_sincos", "wf_asin", "ef_asin", "wf_acos", "ef_acos", "wf_atan2",
               "ef_atan2", "sf_atan", "wf_exp", "ef_exp", "wf_log", "ef_log", "wf_pow", "ef_pow", "wf_sqrt",
               "ef_sqrt", "sf_fabs", "ef_rem_pio2", "kf_rem_pio2", "kf_sin", "kf_cos", "kf_tan", "sf_floor",
               "sf_ceil")
NEWLIB_COMMON = ("sf_fmax", "sf_fmin", "sf_fpclassify", "sf_rint", "sf_scalbn", "sf_nan", "sf_finite",
                 "sf_copysign", "s_lib_ver")
# GCC contracts a*b+c into fused multiply-adds in the ARM build of newlib (GNU C default
# -ffp-contract=fast, FPv4 has VFMA); the host build does the same on an FMA-capable CPU. GCC's x86
# cost model hoists a common sum out of atanf's two branches where the ARM one does not, which changes
# one contraction: -fno-code-hoisting makes the two agree. wf_sincos.c must not become a call of
# sincosf itself (-fno-builtin).
NEWLIB_HOST_FLAGS = ("-O2", "-mfma", "-ffp-contract=fast", "-fno-code-hoisting", "-w")


class ToolMissing(cross.ToolMissing):
    pass


def missing_packages() -> list[str]:
    """apt packages of the PIL toolchain that are missing (empty: all there)."""
    miss = []
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("arm-none-eabi-nm") is None:
        miss.append("gcc-arm-none-eabi")
    if cross.newlib_libm() is None:
        miss.append("libnewlib-arm-none-eabi")
    if shutil.which(QEMU) is None:
        miss.append("qemu-system-arm")
    return miss


def newlib_tarball() -> Path | None:
    found = sorted(glob.glob(NEWLIB_TARBALLS))
    return Path(found[-1]) if found else None


def host_has_fma() -> bool:
    try:
        return " fma " in Path("/proc/cpuinfo").read_text().replace("\n", " ") + " "
    except OSError:
        return False


def require() -> None:
    miss = missing_packages()
    if miss:
        raise ToolMissing(f"PIL needs {', '.join(miss)}: apt-get install {' '.join(APT_PACKAGES)} "
                          f"(and {NEWLIB_SOURCE_PACKAGE} for the host build with the target's libm)")


# --- the controller's interface, from its generated header ------------------------
@dataclass
class Controller:
    name: str            # tde, pid
    prefix: str          # tde_f32
    double: str          # tde
    folder: Path         # generated/tde
    inputs: list[str]
    outputs: list[str]
    loops: dict          # loop name -> period in ticks
    attitude: str        # the faster loop
    position: str        # the slower loop
    frame: int
    f_max: float
    input_invalid: int


def _struct_fields(text: str, name: str) -> list[str]:
    m = re.search(r"typedef struct \{([^{}]*)\}\s*" + re.escape(name) + ";", text, re.DOTALL)
    if not m:
        raise RuntimeError(f"{name} not found in the generated header")
    return re.findall(r"\b\w+_real (\w+);", m.group(1))


def controller(name: str) -> Controller:
    prefix = CONTROLLERS[name]
    folder = GENERATED / name
    h = (folder / f"{prefix}.h").read_text()
    up = prefix.upper()
    loops = {m.group(1).lower(): int(m.group(2)) for m in re.finditer(rf"#define {up}_(\w+)_EVERY (\d+)", h)}
    att = min(loops, key=loops.get)
    pos = max(loops, key=loops.get)
    frame = int(re.search(rf"#define {up}_FRAME_TICKS (\d+)", h).group(1))
    invalid = int(re.search(rf"#define {up}_INPUT_INVALID (\d+)", h).group(1))
    fmax = float(re.search(r"F_max = ([0-9.eE+-]+)f;", (folder / f"{prefix}.c").read_text()).group(1))
    return Controller(name, prefix, name, folder, _struct_fields(h, f"{prefix}_inputs_t"),
                      _struct_fields(h, f"{prefix}_outputs_t"), loops, att, pos, frame, fmax, invalid)


# --- records -------------------------------------------------------------------------
@dataclass
class Record:
    name: str
    inputs: np.ndarray       # (n, n_in) float32
    sim_y: np.ndarray        # (n, n_out) float32: the simulator's host float build
    sim_status: np.ndarray   # (n,) int32
    corrupted: list = field(default_factory=list)  # (tick, input name, value) for corrupted records


def record(ctrl: Controller, scenario: str, seconds: float) -> Record:
    """Fly ``scenario`` in the SIL on the generated float controller and record its inputs per tick."""
    from mbd.runner import scenario_vehicle
    from mbd.scenario import load_scenario, signals
    from mbd.simulate import Simulator, load_gains, load_vehicle
    sc = load_scenario(scenario)
    sim = Simulator("truth", ctrl.name, backend="c-float")
    veh = scenario_vehicle(sc, load_vehicle())
    exo = signals(sc, sim.loop.exo.names, sim.loop.dt)
    n = round(seconds / sim.loop.dt)
    if n > exo.shape[0]:
        raise ValueError(f"{scenario} lasts {exo.shape[0] * sim.loop.dt:g} s, less than {seconds:g} s")
    p = sim.param_vector(veh, load_gains(ctrl.name))
    x0 = sim.initial_state(veh, sc.start_position, sc.start_yaw)
    _, rec_in, rec_out = sim.record(np.ascontiguousarray(exo[:n]), p, x0)
    if rec_in.shape[1] != len(ctrl.inputs) or rec_out.shape[1] != len(ctrl.outputs) + 1:
        raise RuntimeError("recorded signals do not match the generated header")
    return Record(scenario, rec_in.astype(np.float32), rec_out[:, :-1].astype(np.float32),
                  rec_out[:, -1].astype(np.int32))


def corrupt(rec: Record, ctrl: Controller) -> Record:
    """The record with NaN, +-Inf, huge, out-of-range and extreme in-range values at chosen ticks:
    one frame where every tick (every phase of the schedule) has one bad input, a burst where every
    input is NaN, bad values inside the motor shutdown, and extreme values that are still valid."""
    u = rec.inputs.copy()
    n_in = len(ctrl.inputs)
    bad = [np.nan, np.inf, -np.inf, 1e30, -1e30, 3.4e38, -3.4e38, 1e6]
    marks = []
    t0 = 2000
    for j in range(ctrl.frame):                       # every phase, each input in turn
        k, i, v = t0 + j, j % n_in, bad[j % len(bad)]
        u[k, i] = v
        marks.append((k, ctrl.inputs[i], float(v)))
    for k in range(4000, 4100):                       # a 50 ms burst of NaN in every input
        u[k, :] = np.nan
    marks.append((4000, "all (ticks 4000-4099)", float("nan")))
    for k in range(10200, 10240, 3):                  # during the motor shutdown
        i = (k * 7) % n_in
        u[k, i] = bad[k % len(bad)]
        marks.append((k, ctrl.inputs[i], float(bad[k % len(bad)])))
    valid_extreme = {"ref_pos_x": 99999.0, "meas_vel_z": -149.0, "meas_gyro_x": 59.0, "meas_acc_z": 399.0,
                     "meas_phi": 6.9, "ref_psi": -6.9}
    for j, (name, v) in enumerate(valid_extreme.items()):  # in range: computed, not refused
        if name in ctrl.inputs:
            k = 12000 + 40 * j
            u[k:k + 40, ctrl.inputs.index(name)] = v
            marks.append((k, f"{name} (valid, 40 ticks)", v))
    return Record(rec.name + "+corrupted", u.astype(np.float32), rec.sim_y, rec.sim_status, marks)


def write_input(path: Path, inputs: np.ndarray) -> None:
    inputs = np.ascontiguousarray(inputs, dtype="<f4")
    with open(path, "wb") as f:
        f.write(struct.pack("<4I", IN_MAGIC, inputs.shape[0], inputs.shape[1], 0))
        f.write(inputs.tobytes())


@dataclass
class Output:
    y: np.ndarray         # (n, n_out) float32
    status: np.ndarray    # (n,) int32
    count: np.ndarray     # (n,) uint32: instructions per tick (0 on the host)
    init_status: int
    overhead: int
    nop100: int
    stack_bytes: int
    wall_s: float = 0.0


def read_output(path: Path, n_out: int) -> Output:
    raw = np.fromfile(path, dtype="<u4")
    if raw.size < 8 or raw[-8] != OUT_MAGIC:
        raise RuntimeError(f"{path}: no PIL trailer (the run did not finish)")
    tr = raw[-8:]
    n, no = int(tr[1]), int(tr[2])
    if no != n_out or raw.size != 8 + n * (no + 2):
        raise RuntimeError(f"{path}: {n} rows of {no} outputs do not match the file size or the header")
    rows = raw[:-8].reshape(n, no + 2)
    return Output(rows[:, :no].copy().view("<f4"), rows[:, no].copy().view("<i4"), rows[:, no + 1].copy(),
                  int(tr[3]), int(tr[4]), int(tr[5]), int(tr[6]))


# --- builds ----------------------------------------------------------------------------
def build_target(ctrl: Controller, out: Path) -> Path:
    """The bare-metal PIL program for the STM32F405, linked with the library of `make cross`."""
    require()
    cl = cross.build_lib(ctrl.prefix, out / "cross")
    d = out / ctrl.name
    d.mkdir(parents=True, exist_ok=True)
    elf = d / "pil.elf"
    srcs = [TARGET_SRC / f for f in ("startup.c", "semihost.c", "pil_target.c", "pil_main.c")]
    run(["arm-none-eabi-gcc", *STRICT, "-O2", *cross.TARGET_FLAGS, "-ffunction-sections", "-fdata-sections",
         f"-DFC={ctrl.prefix}", f"-I{TARGET_SRC}", f"-I{cl.header.parent}", *srcs, "-nostartfiles",
         "-T", TARGET_SRC / "stm32f405.ld", "-Wl,--gc-sections", f"-Wl,-Map={d / 'pil.map'}",
         f"-L{cl.lib.parent}", f"-l{ctrl.prefix}", "-lm", "-o", elf])
    return elf


def elf_symbols(elf: Path) -> dict:
    """Every symbol of the linked program; the double-precision helpers and allocator among them."""
    res = run(["arm-none-eabi-nm", elf])
    syms = sorted({line.split()[-1] for line in res.stdout.splitlines() if line.strip()})
    size = run(["arm-none-eabi-size", "-B", elf]).stdout.splitlines()[1].split()
    return {"symbols": len(syms), "forbidden": cross.forbidden(syms),
            "double_helpers": [s for s in syms if s.startswith("__aeabi_d")],
            "allocator": [s for s in syms if s in ("malloc", "free", "calloc", "realloc", "_sbrk", "_malloc_r")],
            "size": {"text": int(size[0]), "data": int(size[1]), "bss": int(size[2])}}


def _fused_count(objdump: str, path: Path) -> int:
    text = run([objdump, "-d", path]).stdout
    return len(re.findall(r"\b(vfn?m(?:add|sub)\w*|vfm[as]\.f32|vfnm[as]\.f32)\b", text))


def newlib_host(out: Path) -> dict:
    """newlib's float math compiled for the host from Debian's newlib-source (the source of the target's
    libm.a): object files, the version, and the fused multiply-add count of each object against the ARM
    build's."""
    tarball = newlib_tarball()
    if tarball is None:
        raise ToolMissing(f"the host build with the target's libm needs the newlib source: "
                          f"apt-get install {NEWLIB_SOURCE_PACKAGE}")
    if not host_has_fma():
        raise ToolMissing("the host CPU has no FMA instructions: it cannot reproduce the fused "
                          "multiply-adds of the ARM build of newlib's libm")
    version = re.search(r"newlib-([0-9.]+)\.tar", tarball.name).group(1)
    arm_version = re.search(r'_NEWLIB_VERSION "([^"]+)"', run(
        ["arm-none-eabi-gcc", *cross.TARGET_FLAGS, "-E", "-dM", "-include", "newlib.h", "-x", "c", "/dev/null"]
    ).stdout)
    arm_version = arm_version.group(1) if arm_version else "?"
    if arm_version != version:
        raise RuntimeError(f"newlib source {version} is not the version of the target's newlib ({arm_version})")
    d = out / "newlib-host"
    src_root = d / "src"
    stamp = d / f".extracted-{version}"
    if not stamp.exists():
        shutil.rmtree(d, ignore_errors=True)
        src_root.mkdir(parents=True)
        with tarfile.open(tarball) as tf:  # only libm's portable sources
            members = [m for m in tf.getmembers() if m.isfile()
                       and re.search(r"/newlib/libm/(math|common)/[^/]+$", m.name)]
            safe = {"filter": "data"} if hasattr(tarfile, "data_filter") else {}  # Python >= 3.11.4
            tf.extractall(src_root, members=members, **safe)
        stamp.touch()
    libm = next(src_root.glob("*/newlib/libm"))
    shim = TARGET_SRC / "newlib_host"
    objs, fused = [], []
    arm_libm = cross.newlib_libm()
    members = set(run(["arm-none-eabi-ar", "t", arm_libm]).stdout.split())
    tmp = d / "arm"
    tmp.mkdir(exist_ok=True)
    for sub, names in (("math", NEWLIB_MATH), ("common", NEWLIB_COMMON)):
        for name in names:
            o = d / f"{name}.o"
            extra = ("-fno-builtin",) if name == "wf_sincos" else ()
            run(["cc", *NEWLIB_HOST_FLAGS, *extra, f"-I{shim}", f"-I{libm / 'common'}", "-include",
                 shim / "nl_host.h", "-c", libm / sub / f"{name}.c", "-o", o])
            objs.append(o)
            member = f"lib_a-{name}.o"
            if member in members:
                run(["arm-none-eabi-ar", "x", arm_libm, member], cwd=tmp)
                fused.append({"object": name, "host": _fused_count("objdump", o),
                              "arm": _fused_count("arm-none-eabi-objdump", tmp / member)})
    defined = set()
    for o in objs:
        defined |= {line.split()[-1] for line in run(["nm", "--defined-only", o]).stdout.splitlines()
                    if len(line.split()) == 3 and line.split()[1] in "TW"}
    arm_defined = {line.split()[-1] for line in run(["arm-none-eabi-nm", "--defined-only", arm_libm]).stdout
                   .splitlines() if len(line.split()) == 3}
    return {"objects": objs, "version": version, "fused": fused, "defined": defined, "libm_names": arm_defined}


def build_host(ctrl: Controller, variant: str, out: Path, newlib: dict | None = None) -> Path:
    """The same replay on the host: variant 'newlib' (float, the target's libm source), 'glibc' (float,
    as the simulator) or 'double' (the double controller, glibc)."""
    prefix = ctrl.double if variant == "double" else ctrl.prefix
    d = out / ctrl.name / f"host-{variant}"
    d.mkdir(parents=True, exist_ok=True)
    objs = []
    for src, defs in ((ctrl.folder / f"{prefix}.c", ()), (ctrl.folder / f"{prefix}_math.c", ()),
                      (TARGET_SRC / "pil_main.c", (f"-DFC={prefix}",)), (TARGET_SRC / "pil_host.c", ())):
        o = d / (src.stem + ".o")
        run(["cc", *STRICT, "-O2", *defs, f"-I{ctrl.folder}", f"-I{TARGET_SRC}", "-c", src, "-o", o])
        objs.append(o)
    extra = []
    if variant == "newlib":
        needed = set()
        for o in objs[:2]:
            needed |= {line.split()[-1] for line in run(["nm", "-u", o]).stdout.splitlines() if line.strip()}
        math = sorted(needed & newlib["libm_names"])
        missing = [s for s in math if s not in newlib["defined"]]
        if missing:
            raise RuntimeError(f"the host newlib build lacks {', '.join(missing)}: add its source to NEWLIB_MATH")
        extra = [str(o) for o in newlib["objects"]]
    exe = d / "pil_host"
    run(["cc", *[str(o) for o in objs], *extra, "-lm", "-o", exe])
    return exe


# --- runs --------------------------------------------------------------------------------
def run_target(elf: Path, inputs: np.ndarray, workdir: Path, n_out: int, timeout: float = 900) -> Output:
    workdir.mkdir(parents=True, exist_ok=True)
    write_input(workdir / "pil_in.bin", inputs)
    (workdir / "pil_out.bin").unlink(missing_ok=True)
    t0 = time.perf_counter()
    res = run([QEMU, *QEMU_ARGS, "-kernel", elf.resolve()], cwd=workdir, timeout=timeout, check=False)
    wall = time.perf_counter() - t0
    if res.returncode != 0 or "PIL: done" not in res.stdout + res.stderr:
        raise RuntimeError(f"QEMU run failed (exit {res.returncode}):\n{res.stdout[-2000:]}{res.stderr[-2000:]}")
    o = read_output(workdir / "pil_out.bin", n_out)
    o.wall_s = wall
    return o


def run_host(exe: Path, inputs: np.ndarray, workdir: Path, n_out: int) -> Output:
    workdir.mkdir(parents=True, exist_ok=True)
    write_input(workdir / "host_in.bin", inputs)
    t0 = time.perf_counter()
    run([exe, workdir / "host_in.bin", workdir / "host_out.bin"])
    o = read_output(workdir / "host_out.bin", n_out)
    o.wall_s = time.perf_counter() - t0
    return o


# --- comparisons -------------------------------------------------------------------------
def ulp_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in float32 units in the last place (0 where both are NaN)."""
    ia = np.ascontiguousarray(a, dtype="<f4").view("<i4").astype(np.int64)
    ib = np.ascontiguousarray(b, dtype="<f4").view("<i4").astype(np.int64)
    ia = np.where(ia < 0, -(ia & 0x7FFFFFFF), ia)
    ib = np.where(ib < 0, -(ib & 0x7FFFFFFF), ib)
    d = np.abs(ia - ib)
    both_nan = np.isnan(a) & np.isnan(b)
    return np.where(both_nan, 0, d)


def compare(y: np.ndarray, ref: np.ndarray, names: list[str], rel=None, fs=None, motor_fs=None) -> dict:
    """Elementwise: within TOL_ULP ulp, or |d| <= rel |ref| (rel), or |d| <= fs * full scale of the
    output over the record (fs; motor commands: motor_fs, absolute). Per output: max ulp, max |d|,
    max |d| / full scale, elements outside."""
    y = np.asarray(y, np.float32)
    ref = np.asarray(ref, np.float32)
    u = ulp_distance(y, ref)
    d = np.abs(y.astype(np.float64) - ref.astype(np.float64))
    d = np.where(np.isnan(y) & np.isnan(ref), 0.0, d)
    scale = np.max(np.abs(ref.astype(np.float64)), axis=0)
    ok = u <= TOL_ULP
    if rel is not None:
        ok |= d <= rel * np.abs(ref.astype(np.float64))
    if fs is not None:
        lim = np.full(len(names), fs) * scale
        if motor_fs is not None:
            lim = np.where([n.startswith("cmd_F") for n in names], motor_fs, lim)
        ok |= d <= lim[None, :]
    per = {}
    for j, n in enumerate(names):
        per[n] = {"max_ulp": int(u[:, j].max()), "max_abs": float(d[:, j].max()), "full_scale": float(scale[j]),
                  "max_of_full_scale": float(d[:, j].max() / scale[j]) if scale[j] > 0 else 0.0,
                  "outside": int((~ok[:, j]).sum())}
    bad = np.argwhere(~ok)
    return {"elements": int(ok.size), "outside": int((~ok).sum()), "bit_identical": bool((u == 0).all()),
            "max_ulp": int(u.max()), "max_of_full_scale": max(v["max_of_full_scale"] for v in per.values()),
            "first_outside": None if not len(bad) else {"tick": int(bad[0][0]), "output": names[bad[0][1]]},
            "per_output": per}


def tick_kinds(n: int, ctrl: Controller) -> dict:
    k = np.arange(n) % ctrl.frame
    att = k % ctrl.loops[ctrl.attitude] == 0
    pos = k % ctrl.loops[ctrl.position] == 0
    return {"idle": ~att & ~pos, "attitude": att & ~pos, "position": pos & ~att, "both": att & pos}


def count_stats(count: np.ndarray, ctrl: Controller) -> dict:
    kinds = tick_kinds(len(count), ctrl)
    st = {}
    for kind, m in kinds.items():
        c = count[m]
        st[kind] = {"ticks": int(m.sum()), "min": int(c.min()), "median": float(np.median(c)), "max": int(c.max()),
                    "max_at_tick": int(np.flatnonzero(m)[np.argmax(c)])}
    idle = st["idle"]["median"]
    worst = int(count.max())
    return {
        "per_kind": st,
        "attitude_step": {"tick_max": st["attitude"]["max"], "step_only_max": st["attitude"]["max"] - idle,
                          "share_of_400Hz_budget": st["attitude"]["max"] / BUDGET["attitude"]},
        "position_step": {"tick_max": st["position"]["max"], "step_only_max": st["position"]["max"] - idle,
                          "share_of_250Hz_budget": st["position"]["max"] / BUDGET["position"]},
        "worst_tick": {"instructions": worst, "tick": int(np.argmax(count)),
                       "kind": next(k for k, m in kinds.items() if m[int(np.argmax(count))]),
                       "share_of_400Hz_budget": worst / BUDGET["attitude"],
                       "share_of_250Hz_budget": worst / BUDGET["position"],
                       "share_of_tick": worst / TICK_BUDGET},
        "load": {"instructions_per_s": float(count.sum() / (len(count) * TICK_S)),
                 "share_of_cpu": float(count.sum() / (len(count) * TICK_S) / CPU_HZ)},
    }


# --- the whole session --------------------------------------------------------------------
def session(out: Path | str = BUILD, controllers=("tde", "pid"), records=RECORDS, repeat: bool = True,
            log=print) -> dict:
    """Build, run and compare everything; returns {'report': ..., 'data': ...} (data: arrays)."""
    require()
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    try:
        newlib = newlib_host(out)
        newlib_error = None
    except ToolMissing as e:
        newlib, newlib_error = None, str(e)
        log(f"pil: {e}; the comparison with the same libm on the host is skipped")
    rep = {"qemu": run([QEMU, "--version"]).stdout.splitlines()[0], "qemu_args": list(QEMU_ARGS),
           "compiler": cross.compiler_version(), "cpu_hz": CPU_HZ, "budget_cycles": BUDGET,
           "tick_budget_cycles": TICK_BUDGET,
           "newlib_host": None if newlib is None else {"version": newlib["version"], "flags": list(NEWLIB_HOST_FLAGS),
                                                       "fused_ops": newlib["fused"]},
           "newlib_host_missing": newlib_error,
           "tolerances": {"ulp": TOL_ULP, "rel_same_libm": TOL_REL, "glibc_of_full_scale": TOL_GLIBC_FS,
                          "double_of_full_scale": TOL_DOUBLE_FS, "double_motor_of_F_max": TOL_DOUBLE_MOTOR,
                          "double_setpoint_angle_deg": TOL_DOUBLE_ANGLE_DEG},
           "controllers": {}}
    data = {}
    for name in controllers:
        ctrl = controller(name)
        t0 = time.perf_counter()
        elf = build_target(ctrl, out)
        hosts = {"glibc": build_host(ctrl, "glibc", out), "double": build_host(ctrl, "double", out)}
        if newlib is not None:
            hosts["newlib"] = build_host(ctrl, "newlib", out, newlib)
        log(f"pil: {ctrl.prefix}: built target and host programs in {time.perf_counter() - t0:.1f} s")
        crep = {"prefix": ctrl.prefix, "elf": str(elf.relative_to(ROOT)) if elf.is_relative_to(ROOT) else str(elf),
                "symbols": elf_symbols(elf), "attitude_loop": ctrl.attitude, "position_loop": ctrl.position,
                "records": {}}
        recs = [record(ctrl, sc, s) for sc, s in records]
        base = next((r for r in recs if r.name == CORRUPT_BASE[0]), None)
        if base is None or len(base.inputs) < CORRUPT_BASE[1] / TICK_S:
            base = record(ctrl, *CORRUPT_BASE)
        recs.append(corrupt(Record(base.name, base.inputs[:int(CORRUPT_BASE[1] / TICK_S)],
                                   base.sim_y[:int(CORRUPT_BASE[1] / TICK_S)],
                                   base.sim_status[:int(CORRUPT_BASE[1] / TICK_S)]), ctrl))
        for rec in recs:
            wd = out / name / rec.name
            tgt = run_target(elf, rec.inputs, wd, len(ctrl.outputs))
            again = run_target(elf, rec.inputs, wd / "again", len(ctrl.outputs)) if repeat else None
            host = {v: run_host(exe, rec.inputs, wd / f"host-{v}", len(ctrl.outputs)) for v, exe in hosts.items()}
            n = len(rec.inputs)
            r = {"ticks": n, "seconds": n * TICK_S, "qemu_wall_s": round(tgt.wall_s, 3),
                 "emulated_mips": float(tgt.count.astype(np.float64).sum() / tgt.wall_s / 1e6),
                 "init_status": tgt.init_status, "counter_overhead": tgt.overhead, "nop100": tgt.nop100,
                 "stack_bytes": tgt.stack_bytes, "status_counts": {str(k): int(v) for k, v in
                                                                   zip(*np.unique(tgt.status, return_counts=True))},
                 "counts": count_stats(tgt.count, ctrl)}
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
            sp = [ctrl.outputs.index(s) for s in ("sp_phi", "sp_theta", "sp_psi")]
            r["vs_double"]["max_setpoint_angle_deg"] = float(np.degrees(np.max(np.abs(
                tgt.y[:, sp].astype(np.float64) - host["double"].y[:, sp].astype(np.float64)))))
            if not rec.corrupted:
                # the simulator's own per-tick record, replayed on the host: must be reproduced exactly
                r["host_replays_sim_record"] = bool(np.array_equal(host["glibc"].y.view("<u4"),
                                                                   rec.sim_y.view("<u4"))
                                                    and np.array_equal(host["glibc"].status, rec.sim_status))
            else:
                r["corrupted"] = [{"tick": k, "input": i, "value": str(v)} for k, i, v in rec.corrupted]
                r["safe"] = safety(tgt, rec, ctrl)
            crep["records"][rec.name] = r
            data[(name, rec.name)] = {"record": rec, "target": tgt, "again": again, "host": host, "ctrl": ctrl}
            log(f"pil: {ctrl.prefix} {rec.name}: {n} ticks in {tgt.wall_s:.2f} s of QEMU")
        rep["controllers"][name] = crep
    return {"report": rep, "data": data}


def safety(o: Output, rec: Record, ctrl: Controller) -> dict:
    """Refused where an input is not valid, outputs held there; everything finite, motors in range."""
    u = rec.inputs
    lo_hi = _input_ranges(ctrl)
    valid = np.all([(u[:, j] >= lo) & (u[:, j] <= hi) for j, (lo, hi) in enumerate(lo_hi)], axis=0)
    refused = (o.status & ctrl.input_invalid) != 0
    held = np.all(o.y[1:][~valid[1:]].view("<u4") == o.y[:-1][~valid[1:]].view("<u4"))
    motors = o.y[:, [ctrl.outputs.index(f"cmd_F_{i}") for i in range(1, 5)]]
    return {"invalid_ticks": int((~valid).sum()), "refused_exactly_there": bool(np.array_equal(refused, ~valid)),
            "outputs_held": bool(held), "all_finite": bool(np.isfinite(o.y).all()),
            "motors_in_range": bool(((motors >= 0) & (motors <= ctrl.f_max)).all()),
            "status_counts": {str(k): int(v) for k, v in zip(*np.unique(o.status, return_counts=True))}}


def _input_ranges(ctrl: Controller) -> list[tuple[float, float]]:
    h = (ctrl.folder / f"{ctrl.prefix}.h").read_text()
    m = re.search(r"typedef struct \{([^{}]*)\}\s*" + ctrl.prefix + "_inputs_t;", h, re.DOTALL).group(1)
    rng = re.findall(r"valid ([-0-9.eE+]+) \.\. ([-0-9.eE+]+)", m)
    if len(rng) != len(ctrl.inputs):
        raise RuntimeError("input ranges not found in the generated header")
    return [(np.float32(a), np.float32(b)) for a, b in rng]


# --- report ----------------------------------------------------------------------------------
def _pct(x):
    return f"{100 * x:.2f} %"


def render(rep: dict) -> str:
    L = ["# Processor-in-the-loop on an emulated STM32F405 (`make pil`)", "",
         f"Target: QEMU `netduinoplus2` (STM32F405, Cortex-M4F), {rep['qemu']}  ",
         f"Run: `{QEMU} {' '.join(rep['qemu_args'])} -kernel pil.elf`  ",
         f"Compiler: {rep['compiler']}; controller library as built by `make cross`  ",
         ("Instructions per tick: TIM2 under `-icount shift=0` (1 count = 1 instruction, checked with 100 NOPs "
         "every run). Budgets at 168 MHz: attitude loop (400 Hz) "
         f"{rep['budget_cycles']['attitude']} cycles, position loop (250 Hz) {rep['budget_cycles']['position']} "
         f"cycles, one 0.5 ms tick {rep['tick_budget_cycles']} cycles. QEMU counts instructions, not cycles "
         "(on the Cortex-M4F most take one cycle; loads, branches, VDIV/VSQRT more)."), ""]
    nh = rep["newlib_host"]
    if nh:
        same = [f for f in nh["fused_ops"] if f["host"] == f["arm"]]
        other = [f"{f['object']} {f['host']}/{f['arm']}" for f in nh["fused_ops"] if f["host"] != f["arm"]]
        L += [f"Host build with the target's libm: newlib {nh['version']} float math compiled from its source "
              f"with `{' '.join(nh['flags'])}`; fused multiply-adds (host/ARM) agree in {len(same)} of "
              f"{len(nh['fused_ops'])} objects" + (f", not in {', '.join(other)}" if other else "")
              + (" (ef_sqrt: the ARM libm takes the VSQRT instruction from newlib's machine/arm, the host "
                 "the portable bit-by-bit square root; both are correctly rounded)"
                 if any(o.startswith("ef_sqrt") for o in other) else "") + ".", ""]
    else:
        L += [f"Host build with the target's libm: not run ({rep['newlib_host_missing']})", ""]
    tol = rep["tolerances"]
    for c in rep["controllers"].values():
        s = c["symbols"]
        L += [f"## {c['prefix']} ({c['attitude_loop']} = attitude, {c['position_loop']} = position)", "",
              (f"Program `{c['elf']}`: text {s['size']['text']} B, data {s['size']['data']} B, "
               f"bss {s['size']['bss']} B; "
              f"{s['symbols']} symbols, double-precision helpers (`__aeabi_d*`): "
              f"{', '.join(s['double_helpers']) or 'none'}; allocator: {', '.join(s['allocator']) or 'none'}."), "",
              ("| record | ticks | QEMU s | attitude tick (max) | position tick (max) | both (max) | worst tick "
              "| attitude / 400 Hz | position / 250 Hz | worst / 400 Hz | CPU load | repeat identical | stack B |"),
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|"]
        for rn, r in c["records"].items():
            k = r["counts"]
            rep_id = r.get("repeat_identical")
            L.append(f"| {rn} | {r['ticks']} | {r['qemu_wall_s']:.2f} | {k['attitude_step']['tick_max']} | "
                     f"{k['position_step']['tick_max']} | {k['per_kind']['both']['max']} | "
                     f"{k['worst_tick']['instructions']} (tick {k['worst_tick']['tick']}) | "
                     f"{_pct(k['attitude_step']['share_of_400Hz_budget'])} | "
                     f"{_pct(k['position_step']['share_of_250Hz_budget'])} | "
                     f"{_pct(k['worst_tick']['share_of_400Hz_budget'])} | {_pct(k['load']['share_of_cpu'])} | "
                     f"{'yes' if rep_id and all(rep_id.values()) else 'NO' if rep_id else '-'} | {r['stack_bytes']} |")
        r0 = next(iter(c["records"].values()))
        k = r0["counts"]["per_kind"]
        L += ["", ("Stack B: high-water mark of the whole program on the target (startup, replay loop, controller, "
              "libm, semihosting), from the paint pattern of startup.c."), "",
              f"Per tick kind ({next(iter(c['records']))}): " + "; ".join(
            f"{kind} {v['ticks']} ticks, {v['min']}..{v['max']} instructions (median {v['median']:g})"
            for kind, v in k.items()), ""]
        L += [("| record | vs host, same libm (4 ulp or 1e-6 rel) | vs host, glibc (4 ulp or "
              f"{tol['glibc_of_full_scale']:g} of full scale) | vs double controller (4 ulp or "
              f"{tol['double_of_full_scale']:g} FS; motors {tol['double_motor_of_F_max']:g} F_max) | status |"),
              "|---|---|---|---|---|"]
        for rn, r in c["records"].items():
            a = r.get("vs_host_same_libm")
            sa = ("not run" if a is None else
                  ("bit-identical" if a["bit_identical"] else f"max {a['max_ulp']} ulp") + f", {a['outside']} outside")
            g, d = r["vs_host_glibc"], r["vs_double"]
            sg = f"max {g['max_ulp']} ulp, {g['max_of_full_scale']:.1e} FS, {g['outside']} outside"
            sd = (f"max {d['max_of_full_scale']:.1e} FS, set-point angles {d['max_setpoint_angle_deg']:.1e} deg, "
                  f"{d['outside']} outside")
            st = "same" if (a is None or a["status_equal"]) and g["status_equal"] else "DIFFER"
            L.append(f"| {rn} | {sa} | {sg} | {sd} | {st} (host same libm, glibc) |")
        for rn, r in c["records"].items():
            if "safe" in r:
                sf = r["safe"]
                L += ["", (f"Corrupted record `{rn}`: {sf['invalid_ticks']} ticks with an invalid input "
                      f"({len(r['corrupted'])} corruptions: NaN, +-Inf, +-1e30, +-3.4e38, 1e6, and extreme valid "
                      f"values); refused exactly there: {sf['refused_exactly_there']}; outputs held: "
                      f"{sf['outputs_held']}; all finite: {sf['all_finite']}; motors in [0, F_max]: "
                      f"{sf['motors_in_range']}; status counts {sf['status_counts']}.")]
        L += ["", "The simulator's record replays on the host bit for bit: " + ", ".join(
            f"{rn} {r['host_replays_sim_record']}" for rn, r in c["records"].items() if "host_replays_sim_record" in r),
            ""]
    return "\n".join(L) + "\n"


def run_pil(out: Path | str = BUILD, controllers=("tde", "pid"), quiet: bool = False) -> dict:
    """Everything of `make pil`; writes and prints the report. Raises when a check fails."""
    res = session(out, controllers, log=(lambda *a: None) if quiet else print)
    rep = res["report"]
    out = Path(out)
    (out / "report.json").write_text(json.dumps(rep, indent=1) + "\n")
    text = render(rep)
    (out / "REPORT.md").write_text(text)
    if not quiet:
        print(text)
        print(f"wrote {out / 'REPORT.md'} and {out / 'report.json'}")
    problems = failures(rep)
    if problems:
        raise RuntimeError("PIL checks failed:\n  " + "\n  ".join(problems))
    return rep


def failures(rep: dict) -> list[str]:
    """Every check of the report that did not pass."""
    bad = []
    for name, c in rep["controllers"].items():
        if c["symbols"]["forbidden"]:
            bad.append(f"{name}: program links {', '.join(c['symbols']['forbidden'])}")
        for rn, r in c["records"].items():
            tag = f"{name} {rn}"
            if r["nop100"] != 100:
                bad.append(f"{tag}: the counter counted {r['nop100']} for 100 NOPs")
            if r.get("repeat_identical") and not all(r["repeat_identical"].values()):
                bad.append(f"{tag}: second run differs {r['repeat_identical']}")
            for key in ("vs_host_same_libm", "vs_host_glibc", "vs_double"):
                v = r.get(key)
                if v is not None and v["outside"]:
                    bad.append(f"{tag}: {v['outside']} outputs outside the tolerance {key} "
                               f"(first {v['first_outside']})")
                if v is not None and key != "vs_double" and not v["status_equal"]:
                    bad.append(f"{tag}: status differs {key}")
            if r["vs_double"]["max_setpoint_angle_deg"] > TOL_DOUBLE_ANGLE_DEG:
                bad.append(f"{tag}: set-point angles {r['vs_double']['max_setpoint_angle_deg']:.3g} deg "
                           "from the double controller")
            if r.get("host_replays_sim_record") is False:
                bad.append(f"{tag}: the host replay does not reproduce the simulator's record")
            if "safe" in r and not all(v for k, v in r["safe"].items() if isinstance(v, bool)):
                bad.append(f"{tag}: unsafe handling of corrupted inputs {r['safe']}")
            k = r["counts"]
            if k["attitude_step"]["share_of_400Hz_budget"] >= SHARE_LIMIT:
                bad.append(f"{tag}: attitude step {_pct(k['attitude_step']['share_of_400Hz_budget'])} of its budget")
            if k["position_step"]["share_of_250Hz_budget"] >= SHARE_LIMIT:
                bad.append(f"{tag}: position step {_pct(k['position_step']['share_of_250Hz_budget'])} of its budget")
    return bad


def main(argv=None) -> int:
    try:
        run_pil()
    except cross.ToolMissing as e:
        print(f"make pil: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    os.chdir(ROOT)
    sys.exit(main())
