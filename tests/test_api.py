"""The Python API (mbd.api): the example of its guide (docs/guides/api.md) runs as it stands, and a flight of the API is the flight
of `mbd sil`."""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import assert_same_bits
from helpers import mbd as mbd_cli

import mbd

ROOT = Path(__file__).resolve().parent.parent


def readme_example() -> str:
    text = (ROOT / "docs" / "guides" / "api.md").read_text()
    section = text.split("## Python API (notebooks)", 1)[1].split("\n## ", 1)[0]
    (code,) = re.findall(r"```python\n(.*?)```", section, re.S)
    return code


def test_the_readme_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(readme_example(), "docs/guides/api.md (Python API)", "exec"), ns)
    f = ns["f"]
    assert isinstance(f, mbd.Flight) and ns["unit"] == "m" and np.array_equal(ns["z"], f["p_z"])
    assert set(ns["both"]) == set(mbd.controllers()) and ns["both"]["tde"].meta["seed"] == 3
    assert f.meta["seed"] == 3 and f.values["fpid_tde.m_bar"] == 0.5
    for name in ("crash.png", "crash_tde.ulg", "crash_tde.npz"):
        assert (tmp_path / name).stat().st_size > 10_000, name
    df = ns["df"]
    assert list(df.columns) == list(f.names) and df.attrs["units"]["p_z"] == "m"
    assert np.array_equal(df["cmd_F_1"].to_numpy(), f["cmd_F_1"]) and np.array_equal(df.index.to_numpy(), f.t)
    out = capsys.readouterr().out
    assert "Flight('crash_recovery', 'tde', 15 s, seed 3" in out and "crash_recovery" in out


def test_a_flight_of_the_api_is_the_flight_of_mbd_sil(tmp_path):
    """Against an actual `mbd sil` run (a child process): its NPZ holds the same log bits, names and units,
    and its summary the same metrics."""
    res = mbd_cli("sil", "--scenario", "hover_gusts", "--controller", "pid", "--set", "truth.m=0.8", "--seed", "5",
                  "--no-plots", "--out", str(tmp_path / "sil"))
    assert res.returncode == 0, res.stderr
    f = mbd.fly("hover_gusts", "pid", overrides={"truth.m": 0.8}, seed=5)
    with np.load(tmp_path / "sil" / "hover_gusts_pid.npz") as z:
        assert_same_bits(f.result.log, z["log"], f.names, "API vs mbd sil NPZ")
        assert_same_bits(f.t, z["t"], None, "time")
        assert list(z["names"]) == list(f.names) and list(z["units"]) == [f.unit(n) for n in f.names]
        meta = json.loads(str(z["meta"]))
    assert meta["seed"] == f.meta["seed"] == 5 and meta["model"] == f.meta["model"]
    # the metrics: the same definitions; `mbd sil` accumulates their sums chunk by chunk as the flight streams,
    # the API sums the whole log at once, so sums may differ in their last bits (1e-12 relative allowed)
    ours = json.loads(json.dumps(f.metrics))
    theirs = json.loads((tmp_path / "sil" / "summary.json").read_text())["experiments"]["hover_gusts"]["pid"]
    assert sorted(ours) == sorted(theirs)
    for k, v in theirs.items():
        assert ours[k] == (pytest.approx(v, rel=1e-12, abs=1e-15) if isinstance(v, float) else v), k
    assert f.meta["model"]["truth"]["m"] == 0.8 and f.meta["model"]["nominal"]["m"] == pytest.approx(0.752)
    m = f.metrics
    assert m["finite"] and m["rmse_x"] == pytest.approx(math.sqrt(np.mean((f["p_x"] - f.reference["pos"][:, 0]) ** 2)))
    assert f.unit("w_x") == "rad/s" and f.unit("t") == "s" and set(f.signals("p_x", "p_y")) == {"p_x", "p_y"}
    assert f.euler.shape == (f.t.size, 3)


def test_a_saved_flight_loads_back(tmp_path):
    f = mbd.fly("motor_off_sweep", "tde")
    path = f.save(tmp_path / "motor_off_sweep_tde_off0.9.npz")
    g = mbd.load(path)
    assert np.array_equal(g.result.log, f.result.log) and g.names == f.names and g.units == f.units
    assert g.meta["scenario"] == "motor_off_sweep" and g.scenario.faults[0]["duration_s"] == 0.9
    h = mbd.load(f.save(tmp_path / "plain.npz"))
    assert h.metrics["recovered"] == f.metrics["recovered"]


def test_errors_name_what_is_wrong():
    with pytest.raises(mbd.ModelError, match="nearest: fpid_tde.m_bar"):
        mbd.fly("hover_gusts", "tde", overrides={"m_bar": 0.5})
    with pytest.raises(mbd.ModelError, match="not found"):
        mbd.fly("no_such_scenario")
    f = mbd.fly("crash_recovery", "pid")
    with pytest.raises(KeyError, match="no signal 'Phat_out_x'"):
        f["Phat_out_x"]
    with pytest.raises(mbd.ModelError, match="two flights"):
        f.plot(f)
    assert {"tde", "pid"} <= set(mbd.controllers()) and "spiral" in mbd.scenarios()     # the paper's laws, at least


def test_to_dataframe_without_pandas_says_what_to_install(monkeypatch):
    f = mbd.fly("crash_recovery", "pid")
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match="pip install pandas"):
        f.to_dataframe()


def test_import_mbd_is_light():
    """`import mbd` loads no simulator, CasADi or matplotlib until the API is used."""
    code = "import sys, mbd; print(sorted(m for m in ('casadi', 'matplotlib', 'mbd.api') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
