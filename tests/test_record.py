"""What a flight writes: the log's rate and signals as chosen, streamed to disk, metrics untouched,
memory bounded by a chunk for a one-hour flight."""
from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
import tomllib
import zipfile

import numpy as np
import pytest
from helpers import mbd, one_line_exit_2

from mbd.sim.flights import fly
from mbd.sim.metrics import flight_metrics
from mbd.sim.scenario import load_scenario, parse_scenario
from mbd.sim.values import controller_values

SHORT = """name = "short"
duration_s = 3.0
seed = 5
[start]
position_m = [0.0, 0.0, 2.0]
[reference]
kind = "hold"
position_m = [0.3, 0.0, 2.5]
[sensors]
preset = "gps"
"""


def _sil(tmp_path, text, *extra, name="s.toml"):
    sc = tmp_path / name
    sc.write_text(text)
    out = tmp_path / "out"
    res = mbd("sil", "--scenario", str(sc), "--controller", "tde", "--no-plots", "--out", str(out), *extra)
    return res, out


def test_scenario_log_rate_and_signals_thin_the_file_not_the_metrics(tmp_path):
    res, out = _sil(tmp_path, SHORT + '[log]\nrate_hz = 100\nsignals = ["p_x", "p_z", "cmd_F_1"]\n')
    assert res.returncode == 0, res.stderr
    with np.load(out / "short_tde.npz") as f:
        names, t, log, meta = list(f["names"]), f["t"], f["log"], json.loads(str(f["meta"]))
    assert names == ["p_x", "p_z", "cmd_F_1"] and meta["log_rate_hz"] == 100

    sc = parse_scenario(tomllib.loads(SHORT), "short")
    full = fly(sc, "tde", controller_values(("tde",))["tde"])
    assert np.array_equal(t, full.t[::4]) and len(t) == 300
    assert np.array_equal(log, np.column_stack([full[n][::4] for n in names]))
    got = json.loads((out / "summary.json").read_text())["experiments"]["short"]["tde"]
    assert got == json.loads(json.dumps(flight_metrics(full, sc)))     # the metrics use the full-rate log


def test_command_line_log_choices_override_the_scenario(tmp_path):
    res, out = _sil(tmp_path, SHORT + '[log]\nrate_hz = 100\n', "--log-rate", "50", "--log-signals", "v_z,p_y")
    assert res.returncode == 0, res.stderr
    with np.load(out / "short_tde.npz") as f:
        assert list(f["names"]) == ["v_z", "p_y"] and f["log"].shape == (150, 2)
        assert f["t"][1] - f["t"][0] == pytest.approx(0.02)


@pytest.mark.parametrize("log, extra, words", [
    ("rate_hz = 300", (), ["s.toml: log: rate_hz = 300", "allowed: 400 Hz divided by a whole number"]),
    ('signals = ["p_x", "p_q"]', (), ["s.toml: log.signals: unknown key 'p_q'", "nearest"]),
    ('signals = ["p_x", "p_x"]', (), ["'p_x' is listed twice"]),
    ("rate_hz = 0", (), ["log.rate_hz", "allowed: a number in 0.001 .. 400.0"]),
    ("", ("--log-rate", "7"), ["--log-rate/--log-signals: rate_hz = 7"]),
    ("", ("--log-rate", "nan"), ["--log-rate", "allowed: a positive number"]),
    ("", ("--log-signals", "p_x,,p_y"), ["--log-rate/--log-signals.signals: unknown key ''"]),
])
def test_bad_log_choices_give_one_line_and_no_output(tmp_path, log, extra, words):
    res, out = _sil(tmp_path, SHORT + "[log]\n" + log + "\n", *extra)
    one_line_exit_2(res, *words)
    assert not out.exists()


def test_the_log_file_is_the_same_bytes_on_a_rerun(tmp_path):
    a = tmp_path / "a"
    a.mkdir()
    res, out = _sil(a, SHORT)
    assert res.returncode == 0, res.stderr
    first = (out / "short_tde.npz").read_bytes()
    res, out = _sil(a, SHORT)
    assert res.returncode == 0 and (out / "short_tde.npz").read_bytes() == first


# peak RSS from VmHWM: getrusage's ru_maxrss survives execve, so a child of a large pytest would report
# the parent's peak
HOUR = """
import sys
from pathlib import Path
from mbd.app.sil import run_sil
run_sil((sys.argv[1],), ("tde",), out=Path(sys.argv[2]), make_plots=True, ulog=True, echo=lambda *a: None)
print(next(line.split()[1] for line in open("/proc/self/status") if line.startswith("VmHWM:")))
"""


def test_a_one_hour_hover_runs_in_bounded_memory_with_its_whole_log_on_disk(tmp_path):
    hover = load_scenario("hover_gusts")
    text = re.sub(r"(?m)^duration_s = .*$", "duration_s = 3600.0", hover.path.read_text())
    text = re.sub(r'(?m)^name = .*$', 'name = "hover_hour"', text)
    (tmp_path / "hour.toml").write_text(text)
    run = subprocess.run([sys.executable, "-c", HOUR, str(tmp_path / "hour.toml"), str(tmp_path / "out")],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    peak_mb = int(run.stdout.split()[-1]) / 1024        # kB
    assert peak_mb < 500, f"peak RSS {peak_mb:.0f} MB"
    # complete on disk: every 400 Hz sample of every signal, read back without loading the 700 MB
    path = tmp_path / "out" / "hover_hour_tde.npz"
    with zipfile.ZipFile(path) as z, z.open("log.npy") as fh:
        version = np.lib.format.read_magic(fh)
        assert version == (1, 0)
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
        assert shape[0] == 3600 * 400 and not fortran and dtype == np.float64
        data0 = fh.tell()
        head = np.frombuffer(fh.read(400 * 10 * shape[1] * 8), dtype=np.float64).reshape(-1, shape[1])
        fh.seek(data0 + (shape[0] - 1) * shape[1] * 8)
        last = np.frombuffer(fh.read(), dtype=np.float64)
        names = list(np.load(path)["names"])
    assert last.size == shape[1] and np.all(np.isfinite(last))
    # the first 10 s are the 10 s flight's log: the stream neither drops nor reorders rows
    ten = fly(dataclasses.replace(hover, duration_s=10.0), "tde", controller_values(("tde",))["tde"])
    assert names == list(ten.names) and np.array_equal(head, ten.log)
    assert (tmp_path / "out" / "ulog" / "hover_hour_tde.ulg").stat().st_size > 0
    assert 1.0 < last[names.index("p_z")] < 3.0
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["experiments"]["hover_hour"]["tde"]["finite"]
