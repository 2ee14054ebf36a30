"""Issue 21, items 1, 2, 4, 5, 6 and 11: campaigns that never move a user's files, `--out build` that cannot
replace the build tree, impossible draws that are not controller failures, campaigns that stream, damaged
rows that are flown again, and scheduler addresses checked before anything is written.

Each test reproduces the case of the issue as written (and failed before its fix). Campaigns here are tiny
(a few draws of flights under a second) so that the real LocalClusters stay quick."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from helpers import mbd, one_line_exit_2
from project import copy_project

from mbd.app.campaign import engine, read_rows, run_campaign, store
from mbd.app.cli import main
from mbd.core import fsutil
from mbd.core.errors import ModelError
from mbd.core.paths import build_dir, cache_dir
from mbd.models.controllers import run_order
from mbd.sim.campaign import design, fly_draw, load_campaign

TINY = """
name = "tiny"
scenarios = ["hover_gusts"]
controllers = ["pid", "tde"]
draws = 4
batch = 2
seed = 3
[duration_s]
hover_gusts = 0.5
[vary.truth.m]
dist = "uniform"
low = 0.9
high = 1.1
relative = true
"""


def write(folder: Path, text: str, name: str = "c.toml") -> Path:
    p = folder / name
    p.write_text(textwrap.dedent(text))
    return p


def quiet(*_a, **_k):
    pass


def listing(folder: Path) -> dict[str, bytes | None]:
    """Every entry under ``folder`` (links not followed) with a file's bytes: to prove nothing moved."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for n in dirs:
            out[os.path.relpath(os.path.join(root, n), folder) + "/"] = None
        for n in files:
            p = os.path.join(root, n)
            out[os.path.relpath(p, folder)] = None if os.path.islink(p) else Path(p).read_bytes()
    return out


@pytest.fixture
def tiny(tmp_path) -> Path:
    return write(tmp_path, TINY, "tiny.toml")


# --- item 1: --out of a campaign has the rules of every output folder ------------------------------------------
def _home(tmp_path, monkeypatch) -> Path:
    home = tmp_path / "home"
    home.mkdir()
    (home / ".bashrc").write_text("# mine\n")
    (home / "thesis.tex").write_text("\\documentclass{article}\n")
    monkeypatch.setenv("HOME", str(home))
    return home


@pytest.mark.parametrize("what", ["home", "symlink", "dotfiles-only", "foreign"])
def test_campaign_out_on_a_folder_that_is_not_ours_is_refused_and_nothing_is_touched(tmp_path, monkeypatch,
                                                                                    capsys, tiny, what):
    """`mbd campaign ... --out ~` wrote campaign.json, report.md, summary.json and rows/ into the home folder;
    a symlinked folder and a folder holding only dotfiles were taken too; a user's folder was filled."""
    home = _home(tmp_path, monkeypatch)
    target = {"home": home, "symlink": tmp_path / "link", "dotfiles-only": tmp_path / "dots",
              "foreign": tmp_path / "mine"}[what]
    (tmp_path / "dots").mkdir()
    (tmp_path / "dots" / ".git").mkdir()
    (tmp_path / "dots" / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("chapter 1\n")
    (tmp_path / "mine" / "photos").mkdir()
    (tmp_path / "mine" / "photos" / "a.jpg").write_bytes(b"\xff\xd8")
    (tmp_path / "empty").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "empty")
    before = listing(tmp_path)
    assert main(["campaign", str(tiny), "--out", str(target), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith(f"error: --out {str(target)!r}: ") and "refusing" in err, err
    assert listing(tmp_path) == before


def test_a_new_or_empty_folder_becomes_a_marked_campaign_folder(tmp_path, tiny):
    (tmp_path / "empty").mkdir()
    info = run_campaign(tiny, out=tmp_path / "empty", workers=1, echo=quiet, make_plots=False)
    assert info["flown"] == 8 and fsutil.marker_kind(tmp_path / "empty") == "campaign"
    # marked as a campaign: another command's output may not go there, nor a campaign into theirs
    with pytest.raises(ModelError, match="holds mbd campaign output, not sil output"):
        fsutil.check_out(tmp_path / "empty", "sil")
    other = tmp_path / "fmu"
    other.mkdir()
    (other / fsutil.MARKER).write_text(fsutil.marker_text("fmu"))
    with pytest.raises(ModelError, match="holds mbd fmu output, not campaign output"):
        store.check_out(other)


def test_other_content_moves_only_the_tools_own_outputs_aside_and_says_so(tmp_path):
    """A campaign folder where a user put thesis.tex and photos/: a run of other content (or after a code
    change: another key) moved every non-dot entry into stale/<key>/ with no message."""
    out = tmp_path / "camp"
    store.prepare(out, "k1", echo=quiet)
    for name in ("campaign.json", "summary.json", "report.md"):
        (out / name).write_text(f"{name} of k1\n")
    (out / "plots").mkdir()
    (out / "plots" / "cdf_hover.png").write_bytes(b"png")
    (out / "rows" / "batch-0000000-0000002.parquet").write_bytes(b"rows of k1")
    (out / "thesis.tex").write_text("chapter 1\n")
    (out / "photos").mkdir()
    (out / "photos" / "a.jpg").write_bytes(b"\xff\xd8")
    (out / "refly").mkdir()
    mine = {k: v for k, v in listing(out).items() if k.startswith(("thesis", "photos", "refly", ".mbd"))}
    said: list[str] = []
    store.prepare(out, "k2", echo=said.append)
    assert listing(out).items() >= mine.items()                          # the user's files never move
    assert sorted(p.name for p in (out / "stale" / "k1").iterdir()) == ["campaign.json", "plots", "report.md",
                                                                         "rows", "summary.json"]
    assert len(said) == 1 and "stale/k1/" in said[0] and "campaign.json, plots, report.md, rows, summary.json" in said[0]
    assert json.loads((out / "rows" / "_campaign.json").read_text()) == {"key": "k2"}
    # the first content comes back whole, and says so
    said.clear()
    store.prepare(out, "k1", echo=said.append)
    assert (out / "report.md").read_text() == "report.md of k1\n" and not (out / "stale" / "k1").exists()
    assert (out / "stale" / "k2" / "rows").is_dir() and listing(out).items() >= mine.items()
    assert len(said) == 2 and "brought back from stale/k1/" in said[1]


# --- item 2: --out build (or build/cache) never replaces the build tree -----------------------------------------
@pytest.mark.parametrize("kind", ["sil", "hil", "codegen", "campaign"])
def test_the_build_tree_and_the_folders_the_tool_works_in_are_refused(kind):
    BUILD = build_dir()
    for folder, what in ((BUILD, "the build tree"), (BUILD / "cache", "the compile cache"),
                         (cache_dir(), "the compile cache"), (BUILD / "pil", "the PIL's work folder"),
                         (BUILD / "hil", "the HIL's work folder")):
        with pytest.raises(ModelError, match=f"it is or contains {what}"):
            fsutil.check_out(folder, kind)
    # an output folder of its own inside build/ is still fine (new, or from before the markers)
    assert fsutil.check_out(BUILD / f"out-{kind}-{os.getpid()}", kind) == BUILD / f"out-{kind}-{os.getpid()}"


def test_out_build_from_the_command_line_leaves_the_build_tree_alone(tmp_path):
    """In a copy of the project: `--out build` and `--out build/cache` replaced the whole build/ tree (the
    compile cache, the FMUs, the extracted newlib) for sil, hil and codegen."""
    env = copy_project(tmp_path / "p")
    build = tmp_path / "p" / "build"
    for sub, name in (("cache", "stamp"), ("fmu", "x.fmu"), ("pil/newlib", "libm.c")):
        (build / sub).mkdir(parents=True, exist_ok=True)
        (build / sub / name).write_text(sub)
    before = listing(build)
    for cmd in (("sil", "--scenario", "hover_gusts"), ("hil", "--seconds", "0.05"), ("codegen", "--no-build")):
        for out in ("build", "build/cache", str(build)):
            res = mbd(*cmd, "--out", out, cwd=tmp_path / "p", env=env)
            one_line_exit_2(res, "refusing to replace", "it is or contains the")
    assert listing(build) == before


# --- item 4: impossible draws are not controller failures ---------------------------------------------------------
NEGATIVE_PAYLOAD = """
name = "neg"
scenarios = ["hover_gusts"]
draws = 16
batch = 4
[duration_s]
hover_gusts = 3.0
[vary.payload]
mass_kg = { dist = "uniform", low = -1.0, high = 0.0 }
time_s = 1.0
"""


def test_a_campaign_whose_bounds_allow_a_negative_total_mass_is_refused_naming_the_bound(tmp_path, capsys):
    """Payload mass_kg -1..0 exited 0 and counted its 10 refused rows as 'failures 5/16' for both controllers."""
    f = write(tmp_path, NEGATIVE_PAYLOAD)
    out = tmp_path / "out"
    assert main(["campaign", str(f), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith(f"error: {f}: vary.payload.mass_kg: "), err
    assert "-1 .. 0 kg" in err and "total mass of -0.248 kg in 'hover_gusts'" in err and "0.05 .. 50 kg" in err
    assert not out.exists()


@pytest.mark.parametrize("vary,where,ok", [
    ('mass_share = { dist = "uniform", low = -0.95, high = 0.0 }\ntime_s = 1.0', None, False),  # outside the table
    ('mass_share = { dist = "uniform", low = -0.9, high = 0.0 }\ntime_s = 1.0', None, True),      # 0.0752 kg left
    ('mass_share = { dist = "uniform", low = -0.9, high = 0.0 }\ntime_s = 1.0\n[vary.truth.m]\ndist = "uniform"\n'
     'low = 0.6\nhigh = 1.0\nrelative = true', "vary.payload.mass_share", False),             # 0.0451 kg left
    ('mass_kg = { dist = "uniform", low = -0.7, high = 0.0 }\ntime_s = 1.0', None, True),       # 0.052 kg left
    ('mass_kg = { dist = "uniform", low = -0.702, high = 0.0 }\ntime_s = 1.0', None, True),     # 0.05 kg: allowed
    ('mass_kg = { dist = "uniform", low = -0.71, high = 0.0 }\ntime_s = 1.0', "vary.payload.mass_kg", False),
    ('mass_kg = { dist = "uniform", low = 0.0, high = 50.0 }\ntime_s = 1.0', "vary.payload.mass_kg", False),
])
def test_the_total_mass_over_the_bounds(tmp_path, vary, where, ok):
    f = write(tmp_path, f"""
        name = "m"
        scenarios = ["hover_gusts"]
        draws = 4
        [vary.payload]
        {vary}
        """)
    if ok:
        load_campaign(f)
        return
    with pytest.raises(ModelError) as exc:
        load_campaign(f)
    assert "\n" not in str(exc.value) and (where is None or f"{f}: {where}: " in str(exc.value)), str(exc.value)


def test_a_drawn_mass_with_the_scenarios_own_payload_release_is_checked_too(tmp_path):
    """truth.m drawn low and a scenario that drops 0.6 kg: the bound named is truth.m's; the drawn mass, not
    the vehicle file's, is what a draw's scenario is checked against."""
    sc = write(tmp_path, """
        name = "drop"
        duration_s = 2.0
        [start]
        position_m = [0.0, 0.0, 1.0]
        [[payload]]
        time_s = 1.0
        mass_kg = -0.6
        """, "drop.toml")
    text = f"""
        name = "m"
        scenarios = ["{sc}"]
        draws = 8
        [vary.truth.m]
        dist = "uniform"
        low = LOW
        high = 1.3
        relative = true
        """
    with pytest.raises(ModelError, match=r"vary\.truth\.m: truth\.m 0\.5264 \.\. 0\.9776 kg, the scenario's payload "
                                         r"changes \[-0\.6\] kg allow a total mass of -0\.0736 kg in 'drop'"):
        load_campaign(write(tmp_path, text.replace("LOW", "0.7")))
    c = load_campaign(write(tmp_path, text.replace("LOW", "0.9")))     # 0.677 - 0.6 = 0.077 kg: flies
    u = design(c)
    rows = [r for d in range(c.draws) for r in fly_draw(c, d, u[d])]
    assert rows and not any(r["refused"] or r["error"] for r in rows)


def test_a_refused_draw_is_a_row_of_its_own_kind_reported_apart(tmp_path):
    """A drawn set-up the simulator refuses (here sensor errors scaled past the scenario's limits) is not
    flown and is no failure of either controller: rows marked `refused`, left out of the statistics and
    counted apart in summary.json and report.md."""
    sc = write(tmp_path, """
        name = "noisy"
        duration_s = 0.5
        [start]
        position_m = [0.0, 0.0, 1.0]
        [sensors.attitude]
        std = [0.4, 0.4, 0.4]
        offset = [0.0, 0.0, 0.0]
        hold_s = 0.004
        """, "noisy.toml")
    f = write(tmp_path, f"""
        name = "refusing"
        scenarios = ["{sc}"]
        draws = 8
        batch = 4
        sampling = "lhs"
        [vary.sensors]
        scale = {{ dist = "uniform", low = 0.0, high = 5.0 }}
        """)
    out = tmp_path / "out"
    run_campaign(f, out=out, workers=1, echo=quiet, make_plots=False)
    rows = read_rows(out).to_pylist()
    refused = [r for r in rows if r["refused"]]
    flown = [r for r in rows if not r["refused"]]
    assert refused and flown and len(rows) == 8 * len(run_order())      # every registered law flies
    assert all(r["sensors.scale"] > 2.5 and not r["failed"] and "sensors.attitude.std" in r["error"]
               and r["rmse_x"] is None for r in refused)
    assert all(r["sensors.scale"] <= 2.5 and not r["error"] for r in flown)
    doc = json.loads((out / "summary.json").read_text())["scenarios"]["noisy"]
    n_refused = len({r["draw"] for r in refused})
    assert doc["refused"]["draws"] == n_refused and "sensors.attitude.std" in next(iter(doc["refused"]["reasons"]))
    for ctrl in run_order():
        st = doc["controllers"][ctrl]
        assert st["n"] == 8 - n_refused
        assert st["failures"]["count"] == sum(r["failed"] for r in flown if r["controller"] == ctrl)
        assert st["failures"]["errors"] == 0
    assert f"Refused draws: {n_refused} " in (out / "report.md").read_text()


# --- item 5: campaigns stream -------------------------------------------------------------------------------------
HOUR = """
name = "hour"
scenarios = ["hover_gusts"]
controllers = ["pid"]
draws = 1
[duration_s]
hover_gusts = 3600.0
"""
PEAK_RSS = """
import resource, sys
from mbd.sim.campaign import design, fly_draw, load_campaign
short = load_campaign(sys.argv[2])
fly_draw(short, 0, design(short)[0])     # compile and load the same simulator (a one-second flight)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
c = load_campaign(sys.argv[1])
row, = fly_draw(c, 0, design(c)[0])
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"{base:.0f} {peak:.0f} {row['failed']} {row['rmse_x']}")
"""


def test_a_one_hour_hover_in_a_campaign_stays_bounded(tmp_path):
    """3,600 s flights took 4 GB in the client (the central draw) and 4 GB per worker: the whole flight's
    inputs and log were made at once. A draw's flights now stream as `mbd sil` does."""
    f = write(tmp_path, HOUR)
    short = tmp_path / "second.toml"
    short.write_text(HOUR.replace('"hour"', '"second"').replace("3600.0", "1.0"))
    res = subprocess.run([sys.executable, "-c", PEAK_RSS, str(f), str(short)], capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    base, peak, failed, rmse = res.stdout.split()
    assert failed == "False" and float(rmse) > 0
    # the hour adds what a few chunks take, not its 1.4 million ticks of inputs and log (GBs)
    assert float(peak) - float(base) < 150, f"peak RSS {peak} MB flying a one-hour hover (after a one-second one: {base} MB)"


def test_batches_are_submitted_in_a_bounded_window(tmp_path, tiny):
    """`draws = 1000000` submitted all 125,000 tasks before writing a row. The client keeps a few tasks per
    worker in flight; rows are written as the first ones finish."""
    c = load_campaign(tiny, draws=60)
    seen = []
    with engine.dask_client(None, 1, echo=quiet) as client:
        def count(res):
            seen.append(client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks)))
        info = run_campaign(campaign=c, out=tmp_path / "out", scheduler=client.scheduler.address, echo=quiet,
                            on_batch=count, make_report=False)
    assert info["flown"] == 120 and len(seen) == 30
    print(seen)
    assert max(seen) <= engine.WINDOW_PER_WORKER + 1, seen      # never the whole campaign at once


def test_local_workers_run_without_dasks_profiler_unless_asked(monkeypatch):
    """Dask's statistical profiler sampled each worker's stacks 100 times a second: 0.6 ms of worker CPU per
    flight. The campaign's LocalCluster turns it off; the Dask variable that asks for it keeps it on."""
    import dask

    def profiling():
        return dask.config.get("distributed.worker.profile.enabled")

    monkeypatch.delenv(engine.PROFILE_ENV, raising=False)
    with engine.dask_client(None, 1, echo=quiet) as client:
        assert list(client.run(profiling).values()) == [False]
    monkeypatch.setenv(engine.PROFILE_ENV, "True")
    with engine.dask_client(None, 1, echo=quiet) as client:
        assert list(client.run(profiling).values()) == [True]


INTERRUPT = """
name = "long"
scenarios = ["hover_gusts"]
draws = 100000
batch = 2
[duration_s]
hover_gusts = 0.5
"""


def test_ctrl_c_stops_a_large_campaign_with_130_and_no_traceback(tmp_path):
    """Ctrl-C on `draws = 1000000` took 28 s and printed an asyncio CancelledError traceback. A SIGINT to the
    whole process group (what a terminal sends: the workers get it too) stops with exit 130, one message,
    every finished batch kept and complete."""
    f = write(tmp_path, INTERRUPT)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "mbd", "campaign", str(f), "--out", str(out), "--workers", "1",
                             "--no-plots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        t_end = time.monotonic() + 300
        while time.monotonic() < t_end and len(list((out / "rows").glob("batch-*.parquet"))) < 3:
            time.sleep(0.2)
        assert len(list((out / "rows").glob("batch-*.parquet"))) >= 3, "no rows within 300 s"
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)           # a deadlock guard, not a timing
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, (proc.returncode, stderr[-2000:])
    assert "Traceback" not in stderr and "CancelledError" not in stderr, stderr[-3000:]
    assert "interrupted" in stdout + stderr
    files = sorted((out / "rows").glob("batch-*.parquet"))
    assert files and all(store.check_batch(p, json.loads((out / "campaign.json").read_text())["key"],
                                           *map(int, p.stem.split("-")[1:]), len(run_order())) is None
                         for p in files)


# --- item 6: damaged rows and manifests ----------------------------------------------------------------------------
def test_a_batch_damaged_in_the_middle_is_flown_again_with_a_warning_naming_it(tmp_path, tiny, capsys):
    """Only the footer was checked: every rerun then exited 2 with "Couldn't deserialize thrift ...
    Deserializing page header failed", naming no file, and the batch was never flown again."""
    out = tmp_path / "out"
    assert main(["campaign", str(tiny), "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    good = read_rows(out)
    victim = out / "rows" / store.batch_name(2, 4)
    data = bytearray(victim.read_bytes())
    footer = len(data) - 8 - int.from_bytes(data[-8:-4], "little")
    mid = (4 + footer) // 2
    data[mid:mid + 64] = bytes(64)                       # a run of zeros in the middle of the pages: the footer is intact
    victim.write_bytes(bytes(data))
    pq.read_schema(victim)                               # what the old check read: still fine
    capsys.readouterr()
    assert main(["campaign", str(tiny), "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    cap = capsys.readouterr()
    warnings = [ln for ln in cap.err.splitlines() if ln.startswith("warning: ")]
    assert len(warnings) == 1 and str(victim) in warnings[0] and "damaged" in warnings[0], cap.err
    assert "flying its draws 2 .. 3 again" in warnings[0]
    assert "1 batches done before" in cap.out and read_rows(out).equals(good)


def test_check_batch_finds_any_damaged_byte_of_the_rows(tmp_path, tiny):
    """Every seventh byte of a batch file changed in turn: each change is found, or the file still reads as
    the very same rows (a byte of a statistic, the writer's name, the leading magic): a batch is taken as
    done only when its rows are the rows written (their checksum in the file, every page's own)."""
    c = load_campaign(tiny)
    u = design(c)
    rows = fly_draw(c, 0, u[0]) + fly_draw(c, 1, u[1])
    schema = store.schema_of(engine.central_rows(c), c.dists)
    path = store.write_batch(tmp_path, "k", schema, 0, 2, rows)
    good = pq.read_table(path)
    data = path.read_bytes()
    found = harmless = 0
    for i in range(0, len(data), 7):
        bad = bytearray(data)
        bad[i] ^= 0x5A
        path.write_bytes(bytes(bad))
        if store.check_batch(path, "k", 0, 2, 2, schema) is None:
            assert pq.read_table(path).equals(good), i
            harmless += 1
        else:
            found += 1
    assert found > harmless > 0, (found, harmless)


def test_an_empty_manifest_or_a_damaged_campaign_json_is_one_line(tmp_path, tiny, capsys):
    out = tmp_path / "out"
    assert main(["campaign", str(tiny), "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    (out / "rows" / "_campaign.json").write_text("")
    capsys.readouterr()
    assert main(["campaign", str(tiny), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err == f"error: {out / 'rows' / '_campaign.json'}: is empty " \
                                           f"(expected {{\"key\": \"<campaign key>\"}})", err
    (out / "rows" / "_campaign.json").write_text('{"key": "' + "0" * 16 + '"}\n')
    doc = (out / "campaign.json").read_text()
    for damage in (doc[: len(doc) // 2], "", "[1, 2]", '{"key": "x"}'):
        (out / "campaign.json").write_text(damage)
        assert main(["sil", "--campaign", str(out), "--draw", "1", "--scenario", "hover_gusts"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and err.startswith(f"error: {out / 'campaign.json'}: "), err
        assert "damaged" in err or "empty" in err, err


# --- item 11: scheduler addresses -----------------------------------------------------------------------------------
def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("address", ["notaurl", "tcp://", "inproc://x", "tls://127.0.0.1:1", "foo://h:1",
                                     "tcp://h:notaport", "tcp://:8786", "tcp://127.0.0.1:70000", "CLOSED"])
def test_a_bad_or_unreachable_scheduler_is_one_line_before_anything_is_written(tmp_path, tiny, capsys, monkeypatch,
                                                                                address):
    """`--scheduler notaurl` (tcp://, inproc://x, tls://127.0.0.1:1) gave a ValueError / TypeError traceback,
    and the output folder was made before connecting, also for an unreachable scheduler."""
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 2.0)
    if address == "CLOSED":
        address = f"tcp://127.0.0.1:{_closed_port()}"
    out = tmp_path / "out"
    assert main(["campaign", str(tiny), "--out", str(out), "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith(f"error: --scheduler {address}"), err
    assert not out.exists()
