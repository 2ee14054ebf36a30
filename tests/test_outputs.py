"""Output folders (issue 9, defects 2, 7, 8): `--out` replaces only what this tool made; old or new
output at every instant, also under SIGKILL; leftovers of killed runs removed by the next run;
multi-file outputs swapped as a whole; permissions after the umask."""
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from mbd.core import fsutil
from mbd.core.errors import ModelError
from mbd.core.fsutil import MARKER, marker_text, output_dir

ROOT = Path(__file__).resolve().parents[1]
SHORT = 'name = "short"\nduration_s = 1.0\n[start]\nposition_m = [0.0, 0.0, 2.0]\n'

# a run that writes version files into an output folder with the one mechanism (fsutil.output_dir)
DRIVER = """
import sys
from pathlib import Path
from mbd.core.fsutil import output_dir
out, version = Path(sys.argv[1]), sys.argv[2]
with output_dir(out, "test") as tmp:
    for i in range(20):
        (tmp / f"f{i}.txt").write_text(version)
print("done")
"""


def mbd(*args, cwd=None, env=None, **kw):
    return subprocess.run([sys.executable, "-m", "mbd", *args], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, **(env or {})}, **kw)


def ours(folder: Path, kind="test") -> Path:
    folder.mkdir(parents=True)
    (folder / MARKER).write_text(marker_text(kind))
    return folder


def version_of(out: Path) -> str:
    """'old' or 'new' when ``out`` is one complete output, else a description of what it is."""
    if not out.is_dir():
        return "missing"
    texts = {p.read_text() for p in out.glob("f*.txt")}
    n = len(list(out.glob("f*.txt")))
    return texts.pop() if len(texts) == 1 and n == 20 and (out / MARKER).exists() else f"partial {n} {texts}"


def write(out: Path, version: str, env=None, wait_for=None, pause_s=60):
    """Run the driver; with ``wait_for``: start it, wait until it pauses there, and return the process."""
    cmd = [sys.executable, "-c", DRIVER, str(out), version]
    if wait_for is None:
        return subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **(env or {})}, check=True)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **(env or {}), "MBD_TEST_SWAP_PAUSE": f"{wait_for}:{pause_s}"})
    line = proc.stderr.readline()
    assert f"paused at {wait_for}" in line, line
    return proc


def leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


# --- defect 2: --out destroys what it points at ------------------------------------------------------
def test_a_folder_of_the_users_is_refused_and_kept(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "notes.txt").write_text("x")
    for cmd in (("sil", "--scenario", "hover_gusts"), ("codegen", "--no-build"), ("fmu",), ("cosim",)):
        res = mbd(*cmd, "--out", str(d))
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
        assert "was not made by mbd" in res.stderr, res.stderr
    assert [p.name for p in d.iterdir()] == ["notes.txt"] and (d / "notes.txt").read_text() == "x"


def test_a_folder_holding_our_outputs_but_not_one_of_them_is_refused(tmp_path):
    """`make sil OUT=results` would have wiped results/cosim and results/sil-literal."""
    results = tmp_path / "results"
    ours(results / "cosim", "cosim")
    ours(results / "sil-literal", "sil")
    with pytest.raises(ModelError, match="was not made by mbd"):
        fsutil.temp_dir_beside(results, "sil")
    assert sorted(p.name for p in results.iterdir()) == ["cosim", "sil-literal"]


@pytest.mark.parametrize("what", ["file", "dot", "dotdot", "root", "home", "repo", "link", "other-kind"])
def test_what_is_not_ours_is_refused(tmp_path, monkeypatch, what):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    (tmp_path / "home").mkdir()
    target = {"file": "f", "dot": ".", "dotdot": "..", "root": "/", "home": str(tmp_path / "home"),
              "repo": str(ROOT), "link": "link", "other-kind": "gen"}[what]
    (tmp_path / "f").write_text("x")
    ours(tmp_path / "gen", "codegen")
    (tmp_path / "link").symlink_to(tmp_path / "gen")
    with pytest.raises(ModelError) as exc:
        fsutil.temp_dir_beside(Path(target), "sil")
    msg = str(exc.value)
    assert msg.startswith(f"--out {target!r}: ") and "refusing" in msg, msg
    assert (tmp_path / "f").read_text() == "x" and (tmp_path / "gen" / MARKER).exists()
    assert leftovers(tmp_path) == []


def test_out_dot_from_the_command_line(tmp_path):
    res = mbd("sil", "--scenario", "hover_gusts", "--out", ".", cwd=tmp_path)
    assert res.returncode == 2 and "refusing to replace" in res.stderr and "current folder" in res.stderr
    assert list(tmp_path.iterdir()) == []


def test_new_empty_and_own_folders_are_replaced_whole(tmp_path):
    out = tmp_path / "o"
    write(out, "old")
    assert version_of(out) == "old"
    write(out, "new")
    assert version_of(out) == "new" and leftovers(tmp_path) == []
    (tmp_path / "empty").mkdir()
    write(tmp_path / "empty", "new")
    assert version_of(tmp_path / "empty") == "new"


# --- defect 7: interruptions ------------------------------------------------------------------------
def test_sigkill_after_the_exchange_leaves_the_new_output_and_the_next_run_cleans_up(tmp_path):
    out = tmp_path / "o"
    write(out, "old")
    proc = write(out, "new", wait_for="after-exchange")
    assert version_of(out) == "new"                 # already complete at the pause
    proc.kill()
    proc.wait()
    assert version_of(out) == "new"
    assert len(leftovers(tmp_path)) == 1            # the old output under the dead run's temporary name
    write(out, "newer")
    assert version_of(out) == "newer" and leftovers(tmp_path) == []


def test_sigkill_before_the_swap_keeps_the_old_output_and_the_next_run_cleans_up(tmp_path):
    out = tmp_path / "o"
    write(out, "old")
    proc = write(out, "new", wait_for="before-swap")
    proc.kill()
    proc.wait()
    assert version_of(out) == "old" and len(leftovers(tmp_path)) == 1
    write(out, "newer")
    assert version_of(out) == "newer" and leftovers(tmp_path) == []


READER = """
import os, sys, time
out, stop = sys.argv[1], sys.argv[2]
seen = set()
while not os.path.exists(stop):
    try:
        fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)   # one folder, whatever is swapped meanwhile
    except FileNotFoundError:
        seen.add("missing")
        continue
    try:
        names = [n for n in os.listdir(fd) if n.startswith("f")]
        texts = set()
        for n in names:
            f = os.open(n, os.O_RDONLY, dir_fd=fd)
            texts.add(os.read(f, 100).decode())
            os.close(f)
        if os.stat(out).st_ino != os.fstat(fd).st_ino:
            continue      # swapped out while being read: that folder is being removed, not partial
        seen.add(texts.pop() if len(names) == 20 and len(texts) == 1 else f"partial {len(names)} {texts}")
    except FileNotFoundError:
        continue          # the same: a swapped-out folder being removed
    finally:
        os.close(fd)
print(sorted(seen))
"""


def test_every_instant_of_a_swap_is_old_or_new(tmp_path):
    """A reader polling the folder during 20 swaps sees only complete outputs, never a missing one."""
    out = tmp_path / "o"
    write(out, "v0")
    reader = subprocess.Popen([sys.executable, "-c", READER, str(out), str(tmp_path / "stop")],
                              stdout=subprocess.PIPE, text=True)
    for i in range(1, 21):
        write(out, f"v{i}")
    (tmp_path / "stop").write_text("")
    seen = eval(reader.communicate(timeout=60)[0])
    assert seen and all(s.startswith("v") for s in seen), seen


def test_fallback_swap_killed_between_its_renames_is_restored_by_the_next_run(tmp_path):
    """Without RENAME_EXCHANGE the old output is renamed aside first; a kill there leaves it aside,
    and the next run puts it back before it does anything else."""
    out = tmp_path / "o"
    write(out, "old")
    proc = write(out, "new", env={"MBD_TEST_SWAP_FALLBACK": "1"}, wait_for="between-renames")
    proc.kill()
    proc.wait()
    assert version_of(out) == "missing" and len(leftovers(tmp_path)) == 2
    fsutil.discard(fsutil.temp_dir_beside(out, "test"))       # what any next run does first
    assert version_of(out) == "old" and leftovers(tmp_path) == []
    write(out, "newer", env={"MBD_TEST_SWAP_FALLBACK": "1"})
    assert version_of(out) == "newer" and leftovers(tmp_path) == []


def test_the_loser_of_a_race_on_the_swap_succeeds_too(tmp_path):
    """Two runs into one new folder: the one that swaps second finds the folder made meanwhile (it died
    with `OSError: Directory not empty`)."""
    out = tmp_path / "o"
    slow = write(out, "slow", wait_for="before-create", pause_s=4)     # it has seen no folder there
    write(out, "fast")
    assert version_of(out) == "fast"
    slow.wait(timeout=60)
    assert slow.returncode == 0, slow.stderr.read()
    assert version_of(out) == "slow" and leftovers(tmp_path) == []


def _sil(out, env=None, wait_for=None, scenario=None):
    args = [sys.executable, "-m", "mbd", "sil", "--scenario", str(scenario), "--controller", "pid", "--no-plots",
            "--out", str(out)]
    if wait_for is None:
        return subprocess.run(args, capture_output=True, text=True, check=True)
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **(env or {}), "MBD_TEST_SWAP_PAUSE": f"{wait_for}:60"})
    for line in proc.stderr:
        if f"paused at {wait_for}" in line:
            return proc
    raise AssertionError(f"no pause: {proc.wait()}")


def test_sil_killed_or_terminated_mid_run(tmp_path):
    """SIGKILL: the old results stay, the hidden folder is removed by the next run; SIGTERM: removed at once."""
    sc = tmp_path / "s.toml"
    sc.write_text(SHORT)
    out = tmp_path / "results" / "sil"
    _sil(out, scenario=sc)
    before = sorted(p.name for p in out.iterdir())
    proc = _sil(out, wait_for="before-swap", scenario=sc)
    proc.kill()
    proc.wait()
    assert sorted(p.name for p in out.iterdir()) == before
    assert len(leftovers(out.parent)) == 1
    proc = _sil(out, wait_for="before-swap", scenario=sc)
    assert [f"-{proc.pid}-" in n for n in leftovers(out.parent)] == [True]     # the killed run's is gone
    proc.terminate()
    assert proc.wait() == 128 + signal.SIGTERM
    assert leftovers(out.parent) == [] and sorted(p.name for p in out.iterdir()) == before


def test_killed_codegen_leaves_nothing_in_git_status(tmp_path):
    """The temporary tree of `make codegen` is hidden beside generated/; if a run is killed, the next
    run removes it, and git ignores it meanwhile."""
    res = subprocess.run(["git", "check-ignore", "-q", ".generated.tmp-123-abcd1234"], cwd=ROOT)
    assert res.returncode == 0
    out = tmp_path / "generated"
    mbd("codegen", "--no-build", "--out", str(out), check=True)
    proc = subprocess.Popen([sys.executable, "-m", "mbd", "codegen", "--no-build", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MBD_TEST_SWAP_PAUSE": "before-swap:60"})
    assert "paused at before-swap" in proc.stderr.readline()
    proc.kill()
    proc.wait()
    assert len(leftovers(tmp_path)) == 1
    mbd("codegen", "--no-build", "--out", str(out), check=True)
    assert leftovers(tmp_path) == []


def test_cosim_swaps_summary_npz_ssp_and_ssp_json_as_a_whole(tmp_path, monkeypatch):
    """An interruption in the SSP stage (after the flights) leaves the previous results/cosim whole."""
    from mbd.app import cosim
    out = ours(tmp_path / "cosim", "cosim")
    (out / "summary.json").write_text("old")

    def flights(scenarios, controllers, out, backend, echo, into):   # the flights part (tested elsewhere), fast
        (into / "summary.json").write_text("new")
        return {"experiments": {"hover_gusts": {c: {"rmse_x": 0, "rmse_y": 0, "rmse_z": 0, "rmse_roll": 0}
                                                for c in controllers}}, "meta": {}}
    calls = []

    def interrupted(ssp, *a):
        calls.append(ssp)
        assert ssp.parent != out and ssp.exists()   # written into the temporary folder, not into out
        raise KeyboardInterrupt
    monkeypatch.setattr(cosim, "run_sil", flights)
    monkeypatch.setattr(cosim, "run_ssp", interrupted)
    with pytest.raises(KeyboardInterrupt):
        cosim.run_cosim(out, echo=lambda *a: None)
    assert calls and sorted(p.name for p in out.iterdir()) == [MARKER, "summary.json"]
    assert (out / "summary.json").read_text() == "old" and leftovers(tmp_path) == []


def test_fmus_are_swapped_as_a_whole(tmp_path, monkeypatch):
    from mbd.codegen.fmu import build
    out = tmp_path / "fmu"
    build.build_fmus(out, versions=(2,), prefixes=("pid",), echo=lambda *a: None)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real = build.zip_dir
    n = {"calls": 0}

    def flaky(*a, **k):
        n["calls"] += 1
        if n["calls"] == 2:
            raise KeyboardInterrupt
        return real(*a, **k)
    monkeypatch.setattr(build, "zip_dir", flaky)
    with pytest.raises(KeyboardInterrupt):
        build.build_fmus(out, versions=(2, 3), prefixes=("pid",), echo=lambda *a: None)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before and leftovers(tmp_path) == []


# --- defect 8: permissions -----------------------------------------------------------------------------
@pytest.mark.parametrize("mask", [0o022, 0o027])
def test_outputs_follow_the_umask(tmp_path, mask):
    from mbd.codegen.fmu.build import build_fmus
    from mbd.core.fsutil import atomic_write_text
    old = os.umask(mask)
    try:
        fmu = tmp_path / "fmu"
        build_fmus(fmu, versions=(2,), prefixes=("pid",), echo=lambda *a: None)
        with output_dir(tmp_path / "o", "test") as tmp:
            (tmp / "sub").mkdir()
            (tmp / "a.txt").write_text("x")
        atomic_write_text(tmp_path / "p.toml", "x = 1\n")
    finally:
        os.umask(old)
    mode = lambda p: stat.S_IMODE(p.stat().st_mode)  # noqa: E731
    assert mode(fmu) == mode(tmp_path / "o") == mode(tmp_path / "o" / "sub") == 0o777 & ~mask
    assert mode(fmu / "mbd_pid_fmi2.fmu") == mode(tmp_path / "o" / "a.txt") == mode(tmp_path / "p.toml") \
        == 0o666 & ~mask


def test_sil_outputs_are_readable_by_others(tmp_path):
    """Under umask 022 every folder is 0755 and every file 0644 (the SSP files of `mbd cosim`:
    tests/test_cosim.py)."""
    sc = tmp_path / "s.toml"
    sc.write_text(SHORT)
    old = os.umask(0o022)
    try:
        _sil(tmp_path / "o", scenario=sc)
    finally:
        os.umask(old)
    files = [tmp_path / "o", *(tmp_path / "o").rglob("*")]
    assert any(p.suffix == ".npz" for p in files) and any(p.suffix == ".json" for p in files)
    for p in files:
        assert stat.S_IMODE(p.stat().st_mode) == (0o755 if p.is_dir() else 0o644), p


def test_a_stale_temporary_file_of_a_param_write_is_removed(tmp_path):
    from mbd.core.fsutil import atomic_write_text
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale = tmp_path / f".gains.toml.{dead}.abcd.tmp"
    stale.write_text("half")
    atomic_write_text(tmp_path / "gains.toml", "x = 1\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gains.toml"]


def test_folders_in_the_repository_build_folder_are_the_tools_own(tmp_path):
    """build/ is ignored by git and removed by `make clean`: its folders of an mbd older than the markers
    (build/fmu, build/cross) are replaced; the same folder elsewhere is refused."""
    legacy = ROOT / "build" / f"legacy-test-{os.getpid()}"
    legacy.mkdir(parents=True)
    (legacy / "old.fmu").write_text("x")
    try:
        write(legacy, "new")
        assert version_of(legacy) == "new"
    finally:
        import shutil
        shutil.rmtree(legacy, ignore_errors=True)
    elsewhere = tmp_path / "fmu"
    elsewhere.mkdir()
    (elsewhere / "old.fmu").write_text("x")
    with pytest.raises(ModelError, match="was not made by mbd"):
        fsutil.temp_dir_beside(elsewhere, "fmu")
