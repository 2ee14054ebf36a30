"""The compile cache (issue 9, defect 3): what it loads is verified; a damaged entry is rebuilt with a
one-line warning; the temporary folders of a killed compile are removed by the next compile."""
import ctypes
import fcntl
import os
import subprocess
import sys

import pytest

from mbd.core import cbuild

SOURCE = "int answer(void) { return 42; }\n"


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MBD_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def answer(path) -> int:
    return ctypes.CDLL(str(path)).answer()


def build(capsys):
    info = cbuild.compile_shared(SOURCE, "probe")
    return info, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("damage", ["truncate", "empty", "flip", "no-stamp", "bad-stamp"])
def test_a_damaged_library_is_rebuilt_with_one_warning(cache, capsys, damage):
    info, err = build(capsys)
    assert info.compiled and err == []
    lib = info.path
    data = lib.read_bytes()
    stamp = lib.with_name(lib.name + ".sha256")
    if damage == "truncate":          # `truncate -s 4096`: mapped fine, SIGBUS on first use
        lib.write_bytes(data[:4096])
    elif damage == "empty":           # `OSError: file too short`
        lib.write_bytes(b"")
    elif damage == "flip":            # same size, other bytes
        lib.write_bytes(data[:-1] + bytes([data[-1] ^ 0xFF]))
    elif damage == "no-stamp":        # a compile killed after the rename (the stamp is written last)
        stamp.unlink()
    else:
        stamp.write_text("{not json")
    again, err = build(capsys)
    assert again.compiled and again.path == lib
    assert len(err) == 1 and err[0].startswith("warning: build cache: ") and "rebuilding" in err[0], err
    assert answer(lib) == 42
    third, err = build(capsys)
    assert not third.compiled and err == []       # verified, taken from the cache, silently


def test_a_damaged_cached_source_is_rewritten_with_one_warning(cache, capsys):
    build(capsys)
    (src,) = (cache / "src").glob("probe-*.c")
    src.write_text(SOURCE[:10])       # truncated: its content no longer has the hash in its name
    info, err = build(capsys)
    assert len(err) == 1 and "does not match the hash in its name" in err[0], err
    assert src.read_text() == SOURCE and answer(info.path) == 42


def test_a_killed_compile_leaves_nothing_for_long(cache, capsys):
    build(capsys)
    dead = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True).stdout)
    stale_locked = cache / f".build-{dead}-aaaa"        # its lock file, no longer held by anyone
    stale_locked.mkdir()
    (stale_locked / ".lock").write_text("")
    (stale_locked / "lib.so").write_bytes(b"x" * 1000)
    stale_early = cache / f".build-{dead}-bbbb"         # killed before it made its lock file
    stale_early.mkdir()
    live = cache / f".build-{os.getpid()}-cccc"          # a compile in progress (this process holds its lock)
    live.mkdir()
    fh = open(live / ".lock", "w")
    fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
    try:
        cbuild.compile_shared(SOURCE.replace("42", "43"), "probe")   # any compile cleans up first
        names = sorted(p.name for p in cache.iterdir() if p.name.startswith("."))
        assert names == [live.name]
    finally:
        fh.close()


def test_the_real_rollout_survives_a_truncated_library(cache):
    """`truncate -s 4096 build/cache/rollout_truth_tde-*.so` gave a Bus error on every later run."""
    code = ("from mbd.sim.flights import fly; from mbd.sim.values import controller_values; "
            "from mbd.sim.scenario import load_scenario;"
            "sc = load_scenario('crash_recovery'); print(fly(sc, 'pid', controller_values(('pid',))['pid']).t[-1])")
    first = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    (lib,) = cache.glob("rollout_truth_pid-*.so")
    os.truncate(lib, 4096)
    second = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert second.returncode == 0, second.stderr
    assert second.stdout == first.stdout
    assert second.stderr.count("warning: build cache:") == 1 and "rebuilding" in second.stderr
