"""Build the processor-in-the-loop programs: the bare-metal replay for the STM32F405 and its host twins.

- target: codegen/target/ (startup, semihosting, replay, linker script) linked with the float
  controller library of `make cross`;
- host ``glibc``: the same replay and float controller with the host's libm (as the simulator's
  c-float backend); ``double``: the double controller; ``newlib``: the float controller with
  newlib's float libm (the source of the target's libm.a) compiled for the host with the fused
  multiply-adds the ARM build has.
"""
from __future__ import annotations

import re
import shutil
import tarfile
from pathlib import Path

from mbd.codegen import cross
from mbd.codegen.generate import Tree
from mbd.codegen.target.toolchain import (
    NEWLIB_SOURCE_PACKAGE,
    TARGET_FLAGS,
    ToolMissing,
    host_has_fma,
    newlib_libm,
    newlib_tarball,
    require,
    run,
)

TARGET_SRC = Path(__file__).resolve().parent
STRICT = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Werror")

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


def build_target(tree: Tree, prefix: str, out: Path) -> Path:
    """The bare-metal PIL program for the STM32F405, linked with the library of `make cross`."""
    require()
    cl = cross.build_lib(prefix, out / "cross", tree)
    d = out / tree.desc.controllers[prefix].key
    d.mkdir(parents=True, exist_ok=True)
    elf = d / "pil.elf"
    srcs = [TARGET_SRC / f for f in ("startup.c", "semihost.c", "pil_target.c", "pil_main.c")]
    run(["arm-none-eabi-gcc", *STRICT, "-O2", *TARGET_FLAGS, "-ffunction-sections", "-fdata-sections",
         f"-DFC={prefix}", f"-I{TARGET_SRC}", f"-I{cl.header.parent}", *srcs, "-nostartfiles",
         "-T", TARGET_SRC / "stm32f405.ld", "-Wl,--gc-sections", f"-Wl,-Map={d / 'pil.map'}",
         f"-L{cl.lib.parent}", f"-l{prefix}", "-lm", "-o", elf])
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
        ["arm-none-eabi-gcc", *TARGET_FLAGS, "-E", "-dM", "-include", "newlib.h", "-x", "c", "/dev/null"]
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
    arm_libm = newlib_libm()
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


def build_host(tree: Tree, prefix: str, variant: str, out: Path, newlib: dict | None = None) -> Path:
    """The same replay on the host of the float controller ``prefix``: variant 'newlib' (float, the
    target's libm source), 'glibc' (float, as the simulator) or 'double' (its double twin, glibc)."""
    c = tree.desc.controllers[prefix]
    folder = tree.root / c.key
    if variant == "double":
        prefix = tree.desc.controller(c.key, c.variant, "f64").prefix
    d = out / c.key / f"host-{variant}"
    d.mkdir(parents=True, exist_ok=True)
    objs = []
    for src, defs in ((folder / f"{prefix}.c", ()), (folder / f"{prefix}_math.c", ()),
                      (TARGET_SRC / "pil_main.c", (f"-DFC={prefix}",)), (TARGET_SRC / "pil_host.c", ())):
        o = d / (src.stem + ".o")
        run(["cc", *STRICT, "-O2", *defs, f"-I{folder}", f"-I{TARGET_SRC}", "-c", src, "-o", o])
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
