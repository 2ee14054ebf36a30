"""The cross toolchain and the emulator: what is installed, what is missing (named with its apt package).

The Cortex-M4F build needs Debian's gcc-arm-none-eabi and libnewlib-arm-none-eabi;
the processor-in-the-loop runs need qemu-system-arm, and the host build with the
target's float libm needs newlib-source and a host CPU with FMA.
"""
from __future__ import annotations

import glob
import shutil
import subprocess
from pathlib import Path

TARGET_FLAGS = ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard")
CROSS_TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-ar", "arm-none-eabi-size", "arm-none-eabi-nm",
               "arm-none-eabi-readelf")
CROSS_PACKAGES = ("gcc-arm-none-eabi", "libnewlib-arm-none-eabi")
QEMU = "qemu-system-arm"
QEMU_ARGS = ("-M", "netduinoplus2", "-nographic", "-monitor", "none", "-serial", "none",
             "-semihosting-config", "enable=on,target=native", "-icount", "shift=0")
PIL_PACKAGES = CROSS_PACKAGES + ("qemu-system-arm",)
NEWLIB_TARBALLS = "/usr/src/newlib/newlib-*.tar.*"
NEWLIB_SOURCE_PACKAGE = "newlib-source"


class ToolMissing(RuntimeError):
    """A cross tool is not installed; the message names the packages to install."""


def missing_tools(tools=CROSS_TOOLS) -> list[str]:
    return [t for t in tools if shutil.which(t) is None]


def newlib_libm() -> Path | None:
    """libm.a of the Cortex-M4F hard-float multilib, or None when newlib is not installed."""
    if shutil.which("arm-none-eabi-gcc") is None:
        return None
    res = subprocess.run(["arm-none-eabi-gcc", *TARGET_FLAGS, "-print-file-name=libm.a"],
                         check=False, capture_output=True, text=True)
    p = Path(res.stdout.strip())
    return p if p.is_absolute() and p.exists() else None


def require_cross() -> None:
    miss = missing_tools()
    if miss or newlib_libm() is None:
        what = ", ".join(miss) if miss else "newlib for arm-none-eabi (libm.a)"
        raise ToolMissing(f"cross toolchain not found ({what}): "
                          f"apt-get install {' '.join(CROSS_PACKAGES)}")


def run(cmd, cwd=None, check=True, timeout=None) -> subprocess.CompletedProcess:
    """Run a tool; on failure raise with its command line and the end of its output."""
    res = subprocess.run([str(c) for c in cmd], check=False, cwd=cwd, capture_output=True, text=True,
                         timeout=timeout)
    if check and res.returncode != 0:
        raise RuntimeError(f"command failed ({' '.join(map(str, cmd))}, exit {res.returncode}):\n"
                           f"{res.stdout[-3000:]}{res.stderr[-3000:]}")
    return res


def compiler_version() -> str:
    return run(["arm-none-eabi-gcc", "--version"]).stdout.splitlines()[0]


def missing_packages() -> list[str]:
    """apt packages of the PIL toolchain that are missing (empty: all there)."""
    miss = []
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("arm-none-eabi-nm") is None:
        miss.append("gcc-arm-none-eabi")
    if newlib_libm() is None:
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
        raise ToolMissing(f"PIL needs {', '.join(miss)}: apt-get install {' '.join(PIL_PACKAGES)} "
                          f"(and {NEWLIB_SOURCE_PACKAGE} for the host build with the target's libm)")
