"""The flight in 3D: Rerun recordings of `mbd sil --rerun` (mbd.app.writers.rerun) and `mbd view`.

The recordings of a short `mbd sil --rerun` run are read back with Rerun's own dataframe API (an
open-source catalog server, `rr.server.Server`, queried with DataFusion) and compared with the NPZ of
the same flights at the logged times: the vehicle's pose, the motor commands, the thrust arrows, the
rotors shut down by the scenario, the set-point ghost, the law's own signals and the info panel. The web
viewer (`mbd view --web`) is loaded in headless Chromium (Debian's, driven over the DevTools protocol on
a pipe, WebGL by SwiftShader); the screenshot must show each controller's 3D view with the vehicle (its
thrust arrows and its body in the controller's colour), not a blank page.

Setting MBD_RERUN_SCREENSHOT=PATH keeps a small copy of the screenshot at PATH (the figure of the README and the docs).
"""
from __future__ import annotations

import base64
import fcntl
import json
import math
import os
import select
import shutil
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from helpers import mbd, missing_tool, one_line_exit_2

from mbd.app.view import recordings, rerun_program, web_url
from mbd.app.writers import rerun as rrw
from mbd.models.controllers import CONTROLLERS
from mbd.models.airframe import current, effectiveness_of, positions_flu
from mbd.models.vehicle import actuator_inputs, motor_torques
from mbd.sim.scenario import load_scenario

SCENARIOS = ("hover_gusts", "crash_recovery", "motor_off_sweep")
CHROMIUM = ("chromium", "chromium-browser", "google-chrome")


# --- a short `mbd sil --rerun`, read back ------------------------------------------------------------------
@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rerun") / "sil"
    res = mbd("sil", "--rerun", "--no-plots", "--scenario", ",".join(SCENARIOS), "--out", str(out))
    assert res.returncode == 0, res.stderr
    return out


@pytest.fixture(scope="module")
def dataset(run):
    """Every recording of the run as one dataset of Rerun's catalog server: recording file -> segment."""
    import rerun as rr
    files = sorted((run / "rerun").glob("*.rrd"))
    with rr.server.Server(datasets={"sil": [str(f) for f in files]}) as srv:
        ds = srv.client().get_dataset("sil")
        seg = {f.stem: rr.chunk.RrdReader(f).recordings()[0].recording_id for f in files}
        yield ds, seg


def table(dataset, scenario: str, entity: str, at_s=None):
    """The columns of ``entity`` of one recording, a row per time it was logged at, or with ``at_s`` the latest
    values at those times [s]."""
    ds, seg = dataset
    kw = {} if at_s is None else {"fill_latest_at": True, "using_index_values": {
        seg[scenario]: pa.array(np.round(np.asarray(at_s) * 1e9).astype(np.int64), type=pa.duration("ns"))}}
    return ds.filter_segments(seg[scenario]).filter_contents(entity).reader(index=rrw.TIMELINE, **kw).to_arrow_table()


def static_table(dataset, scenario: str, entity: str):
    """The static columns of ``entity`` of one recording (one row)."""
    ds, seg = dataset
    return ds.filter_segments(seg[scenario]).filter_contents(entity).reader(index=None).to_arrow_table()


def col(tab, entity: str, component: str) -> np.ndarray:
    return np.array(tab.column(f"{entity}:{component}").to_pylist(), dtype=float)


def times_ns(tab) -> np.ndarray:
    return tab.column(rrw.TIMELINE).cast("int64").to_numpy()


def flights(run, scenario):
    """(entity key, NPZ contents and legend label) of each flight of a scenario, as the NPZ files name them."""
    out = []
    for p in sorted(run.glob(f"{scenario}_*.npz")):
        with np.load(p) as z:
            meta = json.loads(str(z["meta"]))
            d = {"t": z["t"], "log": z["log"], "names": [str(n) for n in z["names"]], "meta": meta}
        tail = p.stem[len(scenario) + 1 + len(meta["controller"]):]
        key, d["label"] = meta["controller"], CONTROLLERS[meta["controller"]].label
        if tail.startswith("_off"):                    # a run of a sweep
            off = float(tail[4:])
            key, d["label"] = f"{key}/off{round(off * 1000):d}ms", f"{d['label']}, off {off:g} s"
        out.append((key, d))
    return out


def at(npz, names, t_ns) -> np.ndarray:
    """NPZ columns ``names`` at the recording's times (every one a logged time: no interpolation)."""
    t = np.round(npz["t"] * 1e9).astype(np.int64)
    idx = np.searchsorted(t, t_ns)
    assert np.array_equal(t[idx], t_ns), "a recorded time is not a logged time"
    return npz["log"][idx][:, [npz["names"].index(n) for n in names]]


def test_one_recording_per_scenario_with_a_blueprint(run):
    import rerun as rr
    files = sorted((run / "rerun").glob("*.rrd"))
    assert [f.stem for f in files] == sorted(SCENARIOS)
    for f in files:
        rd = rr.chunk.RrdReader(f)
        assert len(rd.recordings()) == 1 and rd.recordings()[0].application_id == rrw.APP_ID
        assert len(rd.blueprints()) == 1, f"{f.name}: no layout"
    assert not list((run / "rerun").glob("*.part"))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pose_and_motor_commands_are_the_npz_at_the_logged_times(run, dataset, scenario):
    sc = load_scenario(scenario)
    fl = flights(run, scenario)
    assert len(fl) == len(CONTROLLERS) * len(sc.sweep_values or [None])
    for key, npz in fl:
        ent = f"/world/{key}/vehicle"
        tab = table(dataset, scenario, ent)
        t = times_ns(tab)
        assert len(t) == math.ceil(sc.duration_s * rrw.SCENE_HZ), (key, len(t))
        pos, quat = col(tab, ent, "Transform3D:translation")[:, 0], col(tab, ent, "Transform3D:quaternion")[:, 0]
        ref = at(npz, ("p_x", "p_y", "p_z"), t)
        np.testing.assert_allclose(pos, ref, rtol=1e-6, atol=1e-6)          # Rerun stores float32
        q = at(npz, ("q_x", "q_y", "q_z", "q_w"), t)
        np.testing.assert_allclose(quat, q / np.linalg.norm(q, axis=1, keepdims=True), atol=2e-7)
        # the motor commands, at the plot rate, as float64: bit for bit
        ent = f"/plots/motors/{key}"
        tab = table(dataset, scenario, ent)
        t = times_ns(tab)
        assert len(t) == math.ceil(sc.duration_s * rrw.PLOT_HZ), (key, len(t))
        cmd = [s.name for s in actuator_inputs()]
        assert np.array_equal(col(tab, ent, "Scalars:scalars"), at(npz, cmd, t))
        # the position plots: this flight's series of each axis (named by its legend label), the NPZ's values
        for a in "xyz":
            ent = f"/plots/position/{a}"
            names = static_table(dataset, scenario, ent).column(f"{ent}:SeriesLines:names")[0].as_py()
            vals = col(table(dataset, scenario, ent), ent, "Scalars:scalars")
            assert np.array_equal(vals[:, names.index(npz["label"])], at(npz, [f"p_{a}"], t)[:, 0])


def thrust_arrows(tab, ent, npz, t):
    """(commands at t, arrow lengths, whether each arrow is red) of one flight's thrust arrows."""
    cmd = at(npz, [s.name for s in actuator_inputs()], t)
    vec = np.array([np.array(v, dtype=float) for v in tab.column(f"{ent}:Arrows3D:vectors").to_pylist()])
    colors = np.array(tab.column(f"{ent}:Arrows3D:colors").to_pylist(), dtype=np.uint32)
    return cmd, vec[:, :, 2], colors == int.from_bytes(bytes(rrw._rgba(rrw.SATURATED_COLOR)), "big")


def test_thrust_arrows_follow_the_commands(run, dataset):
    for key, npz in flights(run, "crash_recovery"):
        truth = npz["meta"]["model"]["truth"]
        ent = f"/world/{key}/vehicle/thrust"
        tab = table(dataset, "crash_recovery", ent)
        cmd, length, red = thrust_arrows(tab, ent, npz, times_ns(tab))
        np.testing.assert_allclose(length, np.clip(cmd, 0, None) / truth["F_max"] * rrw.THRUST_ARROW_ARMS_AT_FMAX
                                   * truth["l"], rtol=1e-6, atol=1e-7)
        # red exactly where a command is at a limit (0 or F_max), green elsewhere
        assert np.array_equal(red, (cmd <= 0) | (cmd >= truth["F_max"] * (1 - 1e-9))) and (~red).any()


def test_thrust_arrows_turn_red_where_the_motor_saturates(tmp_path):
    """Motors weaker than the nominal model believes (truth.F_max = 3 N): the commands reach the limit."""
    import mbd as api
    import rerun as rr
    fl = [api.fly("crash_recovery", c, overrides={"truth.F_max": 3.0}) for c in CONTROLLERS]
    path = fl[0].to_rerun(tmp_path / "weak.rrd", *fl[1:])
    store = rr.chunk.RrdReader(path).stream().collect()
    for f in fl:
        ent = f"/world/{f.controller}/vehicle/thrust"
        tab = store.reader(index=rrw.TIMELINE, contents=ent).to_arrow_table()
        npz = {"t": f.t, "log": f.result.log, "names": list(f.names)}
        cmd, length, red = thrust_arrows(tab, ent, npz, times_ns(tab))
        sat = (cmd <= 0) | (cmd >= 3.0 * (1 - 1e-9))
        assert sat.any() and (~sat).any()
        assert np.array_equal(red, sat)


def test_rotors_shut_down_by_the_scenario_are_marked_while_off(dataset):
    sc = load_scenario("crash_recovery")
    f = sc.faults[0]
    probe = np.array([f["start_s"] - 0.1, f["start_s"] + 0.1, f["start_s"] + f["duration_s"] + 0.1])
    for key in CONTROLLERS:
        ent = f"/world/{key}/vehicle/rotors"
        tab = table(dataset, "crash_recovery", ent, at_s=probe)
        colors = [np.array(c, dtype=np.uint32) for c in tab.column(f"{ent}:Ellipsoids3D:colors").to_pylist()]
        on, off = (int.from_bytes(bytes(rrw._rgba(c)), "big") for c in (rrw.ROTOR_COLOR, rrw.ROTOR_OFF_COLOR))
        n = current().n
        assert [list(c) for c in colors] == [[on] * n, [off if m + 1 in f["motors"] else on for m in range(n)],
                                             [on] * n]
        labels = tab.column(f"{ent}:Ellipsoids3D:labels").to_pylist()[1]
        assert all(("off" in lb) == (m + 1 in f["motors"]) for m, lb in enumerate(labels))


def test_setpoint_ghost_gust_and_events(run, dataset):
    from mbd.app.writers.ulog import quat_zyx
    for key, npz in flights(run, "hover_gusts"):
        ent = f"/world/{key}/setpoint"
        tab = table(dataset, "hover_gusts", ent)
        t = times_ns(tab)
        sp = at(npz, ("sp_phi", "sp_theta", "sp_psi"), t)
        q = quat_zyx(sp[:, 0], sp[:, 1], sp[:, 2])[:, [1, 2, 3, 0]]
        np.testing.assert_allclose(col(tab, ent, "Transform3D:quaternion")[:, 0], q, atol=2e-7)
        gust = table(dataset, "hover_gusts", f"/world/{key}/gust")
        v = np.array([np.array(x, dtype=float) for x in gust.column(f"/world/{key}/gust:Arrows3D:vectors").to_pylist()])
        assert v.shape == (len(t), 1, 3) and np.all(np.linalg.norm(v[:, 0], axis=1) > 0.05)
    # a scenario without gusts has no gust arrow; its motor faults are events
    calm = table(dataset, "crash_recovery", "/world/**")             # (the columns are the dataset's)
    assert calm.num_rows and all(v is None for c in calm.column_names if "/gust:" in c for v in calm.column(c).to_pylist())
    ev = table(dataset, "crash_recovery", "/events/**")
    texts = [y for c in ev.column_names if c.endswith("TextLog:text") for x in ev.column(c).to_pylist() if x
             for y in x]
    assert sum("off for 0.5 s" in x for x in texts) == len(CONTROLLERS)


def test_every_output_of_each_block_of_the_law_is_plotted(run, dataset):
    """The law's own signals (TDE estimates, sliding surfaces ...) come from the registry's blocks: each output
    of each block is in one series of /plots, with the NPZ's values."""
    for key, npz in flights(run, "crash_recovery"):
        ctrl = npz["meta"]["controller"]
        tab = table(dataset, "crash_recovery", "/plots/**")
        t = times_ns(tab)
        static = static_table(dataset, "crash_recovery", "/plots/**")
        named = {}
        for c in static.column_names:
            ent = c.rsplit(":", 2)[0]
            names = static.column(c)[0].as_py() if c.endswith("SeriesLines:names") else None
            if names and (ent.endswith(f"/{key}") or f"/{key}/" in ent):
                named[ent] = [n.split(":")[0].split(" [")[0] for n in names]
        for b in CONTROLLERS[ctrl].blocks():
            for s in b.outputs:
                if s.name in ("sp_phi", "sp_theta", "sp_psi"):
                    continue                                    # plotted against the attitude
                ent = next((e for e, ns in named.items() if s.name in ns), None)
                assert ent is not None, f"{ctrl}: {b.name}.{s.name} is not plotted"
                if ent.startswith("/plots/law/"):
                    assert f"/{b.name}/" in ent + "/"
                vals = np.array(tab.column(f"{ent}:Scalars:scalars").to_pylist(), dtype=object)
                keep = [i for i, v in enumerate(vals) if v is not None]
                got = np.array([vals[i][named[ent].index(s.name)] for i in keep], dtype=float)
                assert np.array_equal(got, at(npz, [s.name], t[keep])[:, 0]), (ctrl, s.name)


def test_info_panel_names_scenario_controllers_seed_and_metrics(run, dataset):
    summary = json.loads((run / "summary.json").read_text())
    text = static_table(dataset, "crash_recovery", "/info").column("/info:TextDocument:text")[0].as_py()[0]
    assert "crash_recovery" in text and "Crash recovery" in text
    for ctrl, m in summary["experiments"]["crash_recovery"].items():
        assert CONTROLLERS[ctrl].label in text
        assert f"{m['rmse_z']:.4g}" in text
    assert f"| seed | {load_scenario('crash_recovery').seed} |" in text


def test_rotor_positions_are_where_the_torque_signs_put_them():
    """A rotor at (x, y) pushing F up gives the torque r x F = (y F, -x F): the plant's tau_x and tau_y."""
    import casadi as ca
    af = current()
    pos = np.array(positions_flu(af))
    assert len(pos) == af.n and np.allclose(np.hypot(pos[:, 0], pos[:, 1]), 0.125)
    for i in range(len(pos)):
        F = np.zeros(len(pos))
        F[i] = 1.0
        tau = np.array(ca.DM(motor_torques(ca.DM(F), effectiveness_of(af)))).ravel()
        assert np.allclose(tau[:2], [pos[i, 1], -pos[i, 0]])


def test_a_bad_recording_is_not_left_behind(tmp_path):
    with pytest.raises(ValueError):
        rrw.write_recording(tmp_path / "x.rrd", [])
    assert not list(tmp_path.iterdir())


# --- the Python API and the campaign's re-fly ----------------------------------------------------------------
def test_flight_to_rerun(tmp_path):
    import mbd as api
    import rerun as rr
    fl = list(api.compare("crash_recovery").values())
    path = fl[0].to_rerun(tmp_path / "f.rrd", *fl[1:])
    store = rr.chunk.RrdReader(path).stream().collect()
    tab = store.reader(index=rrw.TIMELINE, contents=f"/world/{fl[0].controller}/vehicle").to_arrow_table()
    pos = col(tab, f"/world/{fl[0].controller}/vehicle", "Transform3D:translation")[:, 0]
    np.testing.assert_allclose(pos[:, 2], fl[0]["p_z"][:: 400 // int(rrw.SCENE_HZ)], rtol=1e-6)
    with pytest.raises(api.ModelError):
        fl[0].to_rerun(tmp_path / "g.rrd", fl[0])


def test_a_failed_campaign_draw_reflown_writes_its_recording(tmp_path):
    from mbd.app.campaign import run_campaign
    from mbd.app.cli import main
    from mbd.sim.campaign import load_campaign
    camp = tmp_path / "fall.toml"
    camp.write_text(textwrap.dedent(f"""
        name = "fall"
        scenarios = ["crash_recovery"]
        controllers = {json.dumps(list(CONTROLLERS))}
        draws = 2
        seed = 3
        batch = 2
        [duration_s]
        crash_recovery = 8.0
        [vary.motor_fault]
        scenarios = ["crash_recovery"]
        duration_s = {{ dist = "uniform", low = 2.5, high = 2.9 }}
        """))
    out = tmp_path / "results"
    run_campaign(campaign=load_campaign(camp), out=out, workers=1, echo=lambda *a: None, make_report=False)
    assert main(["sil", "--campaign", str(out), "--draw", "1", "--scenario", "crash_recovery", "--no-plots",
                 "--rerun"]) == 0
    folder = out / "refly" / "draw1_crash_recovery"
    rows = json.loads((folder / "rows.json").read_text())["rows"]
    assert all(r["failed"] for r in rows)                # 2.5 s without motors from 15 m: on the ground
    import rerun as rr
    (path,) = (folder / "rerun").glob("*.rrd")
    store = rr.chunk.RrdReader(path).stream().collect()
    text = store.reader(index=None, contents="/info").to_arrow_table().column("/info:TextDocument:text")[0].as_py()[0]
    assert "campaign draw" in text and "fall #1" in text and "| failed | yes" in text
    tab = store.reader(index=rrw.TIMELINE, contents=f"/world/{rows[0]['controller']}/vehicle").to_arrow_table()
    z = col(tab, f"/world/{rows[0]['controller']}/vehicle", "Transform3D:translation")[:, 0, 2]
    assert z.min() < 0.05                                  # the recording shows the fall to the ground
    assert recordings(folder) == [path]                    # what `mbd view FOLDER` opens
    assert recordings(out) == [path]                       # and `mbd view` of the campaign's results


def test_hil_flights_write_their_recording(tmp_path_factory):
    """`mbd hil --rerun`: the firmware's flights (short) as one recording, the pose the HIL's NPZ."""
    from mbd.app.hil import run as hil
    from mbd.codegen.firmware import toolchain as tools
    miss = tools.missing_packages()
    if miss or tools.newlib_tarball() is None:
        missing_tool(f"HIL needs {', '.join(miss) or tools.NEWLIB_SOURCE_PACKAGE}")
    import rerun as rr
    out = tmp_path_factory.mktemp("hil") / "hil"
    hil.run_hil(("hover_gusts",), tuple(CONTROLLERS), out=out, seconds=0.2, make_plots=False, rerun=True,
                build_dir=tmp_path_factory.getbasetemp() / "hil-build", echo=lambda *a: None)   # test_hil's build
    store = rr.chunk.RrdReader(out / "rerun" / "hover_gusts.rrd").stream().collect()
    for key, npz in flights(out, "hover_gusts"):
        ent = f"/world/{key}/vehicle"
        tab = store.reader(index=rrw.TIMELINE, contents=ent).to_arrow_table()
        assert "hil" in npz["meta"]["backend"] and tab.num_rows == 10
        np.testing.assert_allclose(col(tab, ent, "Transform3D:translation")[:, 0],
                                   at(npz, ("p_x", "p_y", "p_z"), times_ns(tab)), rtol=1e-6, atol=1e-6)


# --- `mbd view` --------------------------------------------------------------------------------------------
def test_view_bad_input_is_one_line_exit_2(tmp_path, run):
    one_line_exit_2(mbd("view", str(tmp_path / "none")), "no such file")
    one_line_exit_2(mbd("view", str(tmp_path)), "no Rerun recording")
    (tmp_path / "x.txt").write_text("")
    one_line_exit_2(mbd("view", str(tmp_path / "x.txt")), "not a Rerun recording")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    res = subprocess.run([sys.executable, "-m", "mbd", "view", str(run)], capture_output=True, text=True, env=env)
    one_line_exit_2(res, "no display", "--web")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        one_line_exit_2(mbd("view", str(run), "--web", "--port", str(s.getsockname()[1])), "--port", "in use")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Chromium:
    """Headless Chromium driven over the DevTools protocol on a pipe (--remote-debugging-pipe: fd 3 in, 4 out)."""

    FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             # WebGL by SwiftShader (software): Rerun's viewer draws with WebGPU or WebGL 2
             "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader")

    def __init__(self, exe: str, url: str, profile: Path, log: Path, size=(1400, 900)):
        cmd_r, cmd_w = os.pipe()
        res_r, res_w = os.pipe()
        keep = [fcntl.fcntl(cmd_r, fcntl.F_DUPFD, 10), fcntl.fcntl(res_w, fcntl.F_DUPFD, 10)]

        def child():
            os.dup2(keep[0], 3)
            os.dup2(keep[1], 4)
        self.log = open(log, "w")
        self.proc = subprocess.Popen([exe, *self.FLAGS, f"--user-data-dir={profile}",
                                      f"--window-size={size[0]},{size[1]}", "--remote-debugging-pipe", url],
                                     pass_fds=(3, 4), preexec_fn=child, stdout=subprocess.DEVNULL, stderr=self.log,
                                     start_new_session=True)
        for fd in (cmd_r, res_w, *keep):
            os.close(fd)
        self.w, self.r, self.buf, self.n = cmd_w, res_r, b"", 0

    def call(self, method: str, params=None, session=None, timeout=60.0) -> dict:
        self.n += 1
        msg = {"id": self.n, "method": method, "params": params or {}, **({"sessionId": session} if session else {})}
        os.write(self.w, json.dumps(msg).encode() + b"\0")
        end = time.monotonic() + timeout
        while True:
            while b"\0" in self.buf:
                raw, self.buf = self.buf.split(b"\0", 1)
                m = json.loads(raw)
                if m.get("id") == self.n:
                    if "error" in m:
                        raise RuntimeError(f"{method}: {m['error']}")
                    return m["result"]
            left = end - time.monotonic()
            if left <= 0 or not select.select([self.r], [], [], left)[0]:
                raise TimeoutError(f"chromium: no answer to {method}")
            chunk = os.read(self.r, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the pipe")
            self.buf += chunk

    def page(self) -> str:
        targets = self.call("Target.getTargets")["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        return self.call("Target.attachToTarget", {"targetId": page["targetId"], "flatten": True})["sessionId"]

    def screenshot(self, session) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", {"format": "png"}, session=session)["data"])

    def close(self):
        try:
            self.call("Browser.close", timeout=5)
            self.proc.wait(timeout=10)
        except Exception:     # noqa: BLE001 - a browser that does not close is killed
            self.proc.kill()
            self.proc.wait()
        os.close(self.w)
        os.close(self.r)
        self.log.close()


def vehicle_in_view(png: Path, colors) -> dict:
    """Pixels of the thrust arrows' green and of each controller's colour in the 3D views (the left three
    fifths and top three quarters of the layout), and the number of distinct colours there."""
    from PIL import Image
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = img.shape
    area = img[int(0.05 * h):int(0.72 * h), : int(0.6 * w)]

    def near(c, tol):
        return int(np.sum(np.all(np.abs(area - np.array(c[:3])) <= tol, axis=2)))
    return {"thrust": near(rrw.THRUST_COLOR, 40), **{k: near(c, 25) for k, c in colors.items()},
            "distinct": len(np.unique(area.reshape(-1, 3) // 8, axis=0))}


def test_view_web_shows_the_vehicle_in_headless_chromium(run, tmp_path):
    exe = next((shutil.which(c) for c in CHROMIUM if shutil.which(c)), None)
    if exe is None:
        missing_tool("the web viewer test needs Chromium: apt-get install chromium")
    env = {**os.environ, "XDG_CONFIG_HOME": str(tmp_path / "config"), "XDG_DATA_HOME": str(tmp_path / "data")}
    # the viewer's usage statistics off, in this test's own config (the machine's is left alone)
    subprocess.run([*rerun_program(), "analytics", "disable"], env=env, capture_output=True, check=True)
    web, grpc = _free_port(), _free_port()
    server = subprocess.Popen([sys.executable, "-m", "mbd", "view", "--web", "--port", str(web), "--grpc-port",
                               str(grpc), str(run / "rerun" / "crash_recovery.rrd")], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    browser = None
    shot = tmp_path / "view.png"
    try:
        assert web_url(web, grpc) in "".join(server.stdout.readline() for _ in range(2))
        (tmp_path / "profile").mkdir()
        browser = Chromium(exe, web_url(web, grpc), tmp_path / "profile", tmp_path / "chromium.log")
        session = browser.page()
        colors = {c: rrw.PALETTE[i % len(rrw.PALETTE)] for i, c in enumerate(CONTROLLERS)}
        seen, last = {}, b""
        end = time.monotonic() + 150
        while time.monotonic() < end:
            time.sleep(4)
            png = browser.screenshot(session)
            shot.write_bytes(png)
            seen = vehicle_in_view(shot, colors)
            if seen["thrust"] > 150 and all(seen[c] > 150 for c in colors) and seen["distinct"] > 60:
                if png == last:             # and the plots loaded: two screenshots alike
                    break
                last = png
        assert seen["thrust"] > 150, f"no thrust arrows in the 3D views: {seen} ({shot})"
        assert all(seen[c] > 150 for c in colors), f"a vehicle is missing: {seen} ({shot})"
        assert seen["distinct"] > 60, f"a blank page: {seen} ({shot})"
    finally:
        if browser:
            browser.close()
        os.killpg(server.pid, 15)
        server.wait(timeout=20)
    keep = os.environ.get("MBD_RERUN_SCREENSHOT")
    if keep:
        from PIL import Image
        img = Image.open(shot).convert("RGB")
        img = img.resize((img.width * 3 // 4, img.height * 3 // 4), Image.LANCZOS)
        img.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(keep, optimize=True)
