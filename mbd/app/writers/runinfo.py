"""Who made a result, where and when: the date, the machine and the commit of a run, recorded in every
results JSON (summary.json of `mbd sil` and of a campaign, `mbd bench`'s bench.json), so that the pages
rendered from them (mbd.app.docs.results) say what run they show; and the toolchain's version and commit
(also the ULog files' ``ver_sw``)."""
from __future__ import annotations

import datetime
import os
import platform
import subprocess
from functools import lru_cache
from importlib import metadata

from mbd.core import paths


@lru_cache(maxsize=None)
def software_version() -> tuple[str, str, int]:
    """(package version, git commit or the version, PX4-style ver_sw_release 0xMMmmpptt, tt = 255 release)."""
    try:
        ver = metadata.version("mbd-multirotor")
    except metadata.PackageNotFoundError:
        ver = "0.0.0"
    commit = ver
    if (paths.SOURCE_ROOT / ".git").exists():          # the toolchain runs from its checkout
        try:
            out = subprocess.run(["git", "-C", str(paths.SOURCE_ROOT), "rev-parse", "HEAD"], capture_output=True,
                                 text=True, timeout=5)
            if out.returncode == 0 and len(out.stdout.strip()) == 40:
                commit = out.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            pass
    nums = [int(p) if p.isdigit() else 0 for p in (ver.split(".") + ["0", "0"])[:3]]
    release = (min(nums[0], 255) << 24) | (min(nums[1], 255) << 16) | (min(nums[2], 255) << 8) | 255
    return ver, commit, release


def run_info() -> dict:
    """The date (UTC), the machine and the commit of a run, as recorded beside its figures."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
                       f"Python {platform.python_version()}",
            "host": platform.node(), "load_average": list(load) if load else None,
            "version": software_version()[0], "commit": software_version()[1], "dirty": _dirty()}


def _dirty() -> bool | None:
    """Whether the checkout the toolchain runs from had uncommitted changes (None: not a checkout)."""
    if not (paths.SOURCE_ROOT / ".git").exists():
        return None
    try:
        out = subprocess.run(["git", "-C", str(paths.SOURCE_ROOT), "status", "--porcelain", "--untracked-files=no"],
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return bool(out.stdout.strip()) if out.returncode == 0 else None
