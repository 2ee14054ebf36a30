"""Issue 21, item 12: every committed generated C file compiles with the strict warning set, the host
closed loops (generated/host/rollout_*.c: their unused copy_* helpers broke -Werror) included; so does
`make -C generated check`, which says it compiles every file."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from mbd.models.controllers import CONTROLLERS
from mbd.models.vehicle import PLANTS

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Werror"]


def committed_c_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "*.c"], cwd=GENERATED, capture_output=True, text=True, check=True)
    return sorted(out.stdout.split())


def test_the_committed_tree_has_the_host_files():
    files = committed_c_files()
    # a closed loop per plant, law and precision
    assert sum(f.startswith("host/rollout_") for f in files) == 2 * len(PLANTS) * len(CONTROLLERS)
    assert len(files) >= 25


@pytest.mark.parametrize("rel", committed_c_files())
def test_each_committed_c_file_compiles_strictly(rel, tmp_path):
    folders = sorted({p.parent for p in GENERATED.rglob("*.h")})     # a host loop includes plant and controller
    cmd = ["cc", *STRICT, "-O2", *[f"-I{d}" for d in folders], "-c", str(GENERATED / rel), "-o", str(tmp_path / "x.o")]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]


def test_make_check_compiles_every_file(tmp_path):
    if shutil.which("make") is None:
        pytest.skip("no make")
    res = subprocess.run(["make", "-s", "-C", str(GENERATED), "check", f"BUILD={tmp_path}", "-j2"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    built = sorted(p.stem for p in (tmp_path / "host").glob("*.o"))
    assert built == sorted(Path(f).stem for f in committed_c_files() if f.startswith("host/"))
