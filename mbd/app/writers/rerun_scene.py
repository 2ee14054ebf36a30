"""What a Rerun recording of flights holds and how it is laid out: the rates, colours and sizes, and
``SceneWriter``, which logs the world, each flight's scene and time series, the info panel and the
blueprint (mbd.app.writers.rerun writes the file; its docstring says what the recording shows)."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Mapping

import numpy as np

from mbd.app.writers.ulog import quat_zyx
from mbd.core import libm
from mbd.models.airframe import positions_of
from mbd.models.controllers import CONTROLLERS, TICK_S
from mbd.models.parameters import load_vehicle
from mbd.models.vehicle import GUST_INPUTS, actuator_inputs, motor_on_inputs
from mbd.sim.metrics import true_euler
from mbd.sim.result import SimResult
from mbd.sim.scenario import Scenario, reference
from mbd.sim.signals import Signals

SCENE_HZ = 50.0           # the 3D scene: poses, thrust arrows, gust (a display shows 60 frames a second)
PLOT_HZ = 200.0           # the time series (a multiple of SCENE_HZ: the scene's times are the plots' too)
TIMELINE = "time"         # the simulation's clock [s]
APP_ID = "mbd-multirotor"
# the logged signals the recording reads by name (besides the motor commands and each block's outputs)
POSITION = ("p_x", "p_y", "p_z")
QUATERNION = ("q_x", "q_y", "q_z", "q_w")           # the truth plant's; the Euler plant's angles otherwise
EULER = ("phi", "theta", "psi")
SETPOINT = ("sp_phi", "sp_theta", "sp_psi")          # the attitude set-point every position block gives

# what the scene shows, and how large
THRUST_ARROW_ARMS_AT_FMAX = 3.0      # a thrust arrow at F_max is this many arm lengths long
GUST_ARROW_M_PER_N = 0.1           # [m/N]
GROUND_EFFECT_SHOWN = 0.01         # the zone drawn: where ground effect adds more than 1 % thrust
GROUND_MARGIN_M = 2.0
EYE_OFFSET_ARMS = np.array((-5.0, -7.0, 3.5))   # the camera, behind and above the vehicle [arm lengths]
PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75), (227, 119, 194))
THRUST_COLOR, SATURATED_COLOR = (40, 200, 60), (230, 30, 30)
ROTOR_COLOR, ROTOR_OFF_COLOR = (170, 170, 170), (40, 40, 40)
GHOST_COLOR = (255, 255, 255, 110)
REFERENCE_COLOR = (40, 40, 40)
GUST_COLOR = (0, 190, 230)
GROUND_COLOR, GROUND_EFFECT_COLOR = (120, 125, 115), (250, 210, 60, 50)


@dataclass
class Flown:
    """One flight as the recording names it: ``key`` its entity path below /world and /plots (the controller,
    and for a sweep the run), ``group`` the 3D tab it is shown in, ``label`` its name in legends."""

    key: str
    controller: str
    scenario: Scenario
    result: SimResult
    metrics: dict = field(default_factory=dict)
    group: str = ""
    label: str = ""


def flights_of(sc: Scenario, runs: Mapping, metrics: Mapping | None = None) -> list[Flown]:
    """The flights of one scenario as `mbd sil`, the HIL and the campaign's re-fly hold them: ``runs``
    controller -> SimResult, or for a sweep controller -> {off time: SimResult}; ``metrics`` as in
    summary.json (controller -> metrics, or the sweep's summary with its ``runs``)."""
    metrics = metrics or {}
    out = []
    for ctrl, run in runs.items():
        label = CONTROLLERS[ctrl].label if ctrl in CONTROLLERS else ctrl
        if isinstance(run, SimResult):
            out.append(Flown(ctrl, ctrl, sc, run, dict(metrics.get(ctrl, {})), "", label))
            continue
        for off, res in run.items():
            tag = f"off{round(off * 1000):d}ms"
            m = metrics.get(ctrl, {}).get("runs", {}).get(f"{off:g}", {})
            out.append(Flown(f"{ctrl}/{tag}", ctrl, sc.with_fault_duration(off), res, dict(m),
                             f"motor off {off:g} s", f"{label}, off {off:g} s"))
    return out


# --- sampling -----------------------------------------------------------------------
def _step(t: np.ndarray, hz: float) -> int:
    """Every how many log samples one is written at ``hz`` (at most the log's rate)."""
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0 / hz
    return max(1, int(round(1.0 / (hz * dt))))


def _cols(res: SimResult, names, rows=slice(None)) -> np.ndarray:
    """Signals ``names`` of the log at ``rows`` (rows taken first: only what is written is copied)."""
    return res.log[rows][..., [res.names.index(n) for n in names]]


def _truth(res: SimResult) -> dict:
    """The flight's truth-plant values (recorded in its meta), else the vehicle file's."""
    return res.meta.get("model", {}).get("truth") or load_vehicle()


def _quat_xyzw(res: SimResult, idx) -> np.ndarray:
    """The true attitude as Rerun's quaternions (x, y, z, w), body -> earth."""
    if res.has("q_w"):
        q = _cols(res, QUATERNION, idx)
    else:
        e = true_euler(res)[idx]
        q = quat_zyx(e[:, 0], e[:, 1], e[:, 2])[:, [1, 2, 3, 0]]
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _setpoint_xyzw(res: SimResult, idx) -> np.ndarray:
    sp = _cols(res, SETPOINT, idx)
    return quat_zyx(sp[:, 0], sp[:, 1], sp[:, 2])[:, [1, 2, 3, 0]]


def _slim(res: SimResult) -> SimResult:
    """What of a flight the recording reads: its samples at ``PLOT_HZ`` and the signals it shows (the copy a
    worker is handed, a third of the log)."""
    used = set(POSITION + QUATERNION + EULER + SETPOINT) | {s.name for s in actuator_inputs()}
    if res.meta.get("controller") in CONTROLLERS:
        used |= {s.name for _, outs in _block_outputs(res.meta["controller"]) for s in outs}
    cols = [i for i, n in enumerate(res.names) if n in used]
    rows = slice(None, None, _step(res.t, PLOT_HZ))
    out = SimResult(res.t[rows].copy(), res.log[rows][:, cols], tuple(res.names[i] for i in cols),
                    tuple(res.units[i] for i in cols), np.zeros(0), res.run_s)
    out.meta.update(res.meta)
    return out


def _inputs(sc: Scenario, seed, t: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """The flight's exogenous inputs ``names`` (gust, motors on ...) at times t, made again by mbd.sim.signals
    from the scenario and seed, as the flight had them (a pure function of both)."""
    gen = Signals(sc, names, TICK_S, sc.seed if seed is None else seed)
    ticks = np.minimum(np.round(t / TICK_S).astype(np.int64), max(gen.n_ticks - 1, 0))
    out = np.zeros((t.size, len(names)))
    for k0, rows in gen.chunks(1 << 16):
        sel = (ticks >= k0) & (ticks < k0 + len(rows))
        out[sel] = rows[ticks[sel] - k0]
        if ticks.size and k0 + len(rows) > ticks[-1]:
            break
    return out


@lru_cache(maxsize=None)
def _block_outputs(controller: str) -> tuple:
    """(block name, its outputs) of each block of a registered controller, in run order."""
    return tuple((b.name, b.outputs) for b in CONTROLLERS[controller].blocks())


def _rgba(c, alpha: int = 255) -> tuple[int, ...]:
    return tuple(c) if len(c) == 4 else (*c, alpha)


def _tint(c, share: float = 0.55) -> tuple[int, ...]:
    """``c`` mixed with white (the flown path, lighter than the vehicle drawn on it)."""
    return tuple(int(round(v + share * (255 - v))) for v in c)


def _shade(c, share: float = 0.55) -> tuple[int, ...]:
    """``c`` darker (a set-point beside the flown value)."""
    return tuple(int(share * v) for v in c)


def _slug(unit: str) -> str:
    """A unit as one entity-path part: m/s^2 -> m_per_s2, N*m -> N_m, 1 -> 1."""
    return unit.replace("/", "_per_").replace("*", "_").replace("^", "") or "1"


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return "-" if v is None else ("yes" if v else "no")
    if isinstance(v, float):
        return "n/a" if math.isnan(v) else f"{v:.4g}"
    if isinstance(v, (dict, list)):
        return ""
    return str(v)


# --- the recording --------------------------------------------------------------------
class SceneWriter:
    def __init__(self, rr, rec, flights: list[Flown]):
        self.rr, self.rec, self.flights = rr, rec, flights
        self.made: dict = {}
        self.colors = {f.controller: PALETTE[(list(CONTROLLERS).index(f.controller) if f.controller in CONTROLLERS
                                              else 0) % len(PALETTE)] for f in flights}

    def inputs(self, sc: Scenario, seed, t: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
        """``_inputs``, made once for the flights that share scenario, seed and times (every controller)."""
        key = (json.dumps(sc.data, sort_keys=True, default=str), sc.duration_s, seed, t.size, names)
        if key not in self.made:
            self.made[key] = _inputs(sc, seed, t, names)
        return self.made[key]

    def columns(self, entity: str, t: np.ndarray, *cols) -> None:
        rr = self.rr
        self.rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t)], columns=[c for c in cols])

    def static(self, entity: str, *archetypes) -> None:
        self.rec.log(entity, *archetypes, static=True)

    def at(self, t: float, entity: str, archetype) -> None:
        """One row at time t [s] (sent as a column too: the recording keeps the simulation's clock only)."""
        cols = [b.partition([len(b.as_arrow_array())]) for b in archetype.as_component_batches()]
        self.columns(entity, np.array([float(t)]), *cols)

    # --- the scene ---
    def world(self) -> None:
        rr, f0 = self.rr, self.flights[0]
        self.static("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
        pts = []
        for f in self.flights:
            res = f.result
            pts.append(_cols(res, POSITION[:2], slice(None, None, _step(res.t, SCENE_HZ))))
            pts.append(reference(f.scenario, res.t[:: _step(res.t, SCENE_HZ)])["pos"][:, :2])
        xy = np.vstack(pts)
        xy = xy[np.all(np.isfinite(xy), axis=1)] if np.isfinite(xy).any() else np.zeros((1, 2))
        lo, hi = xy.min(axis=0) - GROUND_MARGIN_M, xy.max(axis=0) + GROUND_MARGIN_M
        centre, half = (lo + hi) / 2, (hi - lo) / 2
        self.static("/world/ground", rr.Boxes3D(centers=[(centre[0], centre[1], -0.01)],
                                                half_sizes=[(half[0], half[1], 0.01)], colors=[GROUND_COLOR],
                                                fill_mode="solid"))
        truth = _truth(f0.result)
        R, share = float(truth["R_rotor"]), float(truth["ground_effect"])
        if share > 0:
            z = R / 4 * math.sqrt(1 + share / GROUND_EFFECT_SHOWN)
            self.static("/world/ground_effect", rr.Boxes3D(
                centers=[(centre[0], centre[1], z / 2)], half_sizes=[(half[0], half[1], z / 2)],
                colors=[GROUND_EFFECT_COLOR], fill_mode="transparentfillmajorwireframe", radii=[0.004],
                labels=[f"ground effect > {100 * GROUND_EFFECT_SHOWN:g} % thrust (z < {z:.2f} m)"],
                show_labels=False))
        done = set()
        for f in self.flights:              # one reference per scenario variant (a sweep's runs share it)
            t = f.result.t[:: _step(f.result.t, SCENE_HZ)]
            ref = reference(f.scenario, t)["pos"]
            key = ref.tobytes()
            if key in done:
                continue
            done.add(key)
            self.static("/world/reference", rr.LineStrips3D([ref], colors=[REFERENCE_COLOR], radii=[0.003],
                                                            labels=["reference"], show_labels=False))

    def frame(self, truth: dict, R: float):
        """Arms (centre to each rotor) and rotor discs of the frame, body axes (the truth geometry)."""
        rotors = np.array(positions_of(truth))
        arms = [np.array([(0.0, 0.0, 0.0), r]) for r in rotors]
        return rotors, arms, [(R, R, 0.004)] * len(rotors)

    def scene(self, f: Flown) -> None:
        rr, res, sc = self.rr, f.result, f.scenario
        base = f"/world/{f.key}"
        idx = slice(None, None, _step(res.t, SCENE_HZ))
        t = res.t[idx]
        pos = _cols(res, POSITION, idx)
        color = self.colors[f.controller]
        truth = _truth(res)
        l, R, f_max = float(truth["l"]), float(truth["R_rotor"]), float(truth["F_max"])
        rotors, arms, discs = self.frame(truth, R)
        n_mot = len(rotors)
        cmd_names = [s.name for s in actuator_inputs()][:n_mot]

        self.static(f"{base}/path", rr.LineStrips3D([pos], colors=[_tint(color)], radii=[0.003], labels=[f.label],
                                                    show_labels=False))
        self.columns(f"{base}/vehicle", t, *rr.Transform3D.columns(translation=pos, quaternion=_quat_xyzw(res, idx)))
        self.static(f"{base}/vehicle/arms", rr.LineStrips3D(arms, colors=[color], radii=[0.1 * l]))
        self.static(f"{base}/vehicle/hub", rr.Boxes3D(half_sizes=[(0.3 * l, 0.2 * l, 0.05 * l)], colors=[color],
                                                      fill_mode="solid", labels=[f.label], show_labels=False))
        self.static(f"{base}/vehicle/rotors", rr.Ellipsoids3D(centers=rotors, half_sizes=discs, fill_mode="solid"))
        # the scenario's inputs at the scene's times: which motors run, the gust
        gusty = bool(sc.data.get("gust", {}).get("enabled", False))
        names = (tuple(s.name for s in motor_on_inputs()[:n_mot]) if sc.faults else ()) + \
            (tuple(s.name for s in GUST_INPUTS) if gusty else ())
        exo = self.inputs(sc, res.meta.get("seed"), t, names) if names else np.zeros((t.size, 0))
        on_log = exo[:, :n_mot] if sc.faults else np.ones((t.size, n_mot))
        # rotors shut down by the scenario: dark and labelled, from each switch on (colours and labels on the
        # timeline only: a static value would hide them)
        changes = np.concatenate([[0], 1 + np.flatnonzero(np.any(on_log[1:] != on_log[:-1], axis=1))])
        for i in changes:
            on = on_log[i]
            self.at(t[i], f"{base}/vehicle/rotors", rr.Ellipsoids3D.from_fields(
                colors=[ROTOR_COLOR if o else ROTOR_OFF_COLOR for o in on],
                labels=["" if o else f"motor {k + 1} off" for k, o in enumerate(on)],
                show_labels=not bool(np.all(on))))
        # thrust arrows, per rotor, scaled by its command; red at 0 or F_max
        cmd = _cols(res, cmd_names, idx)
        vec = np.zeros((t.size * n_mot, 3))
        vec[:, 2] = (np.clip(cmd, 0, None) / f_max * THRUST_ARROW_ARMS_AT_FMAX * l).ravel()
        sat = ((cmd <= 0.0) | (cmd >= f_max * (1 - 1e-9))).ravel()
        colors = np.where(sat[:, None], _rgba(SATURATED_COLOR), _rgba(THRUST_COLOR)).astype(np.uint8)
        self.static(f"{base}/vehicle/thrust", rr.Arrows3D.from_fields(origins=rotors, radii=[0.05 * l]))
        lengths = np.full(t.size, n_mot)
        self.columns(f"{base}/vehicle/thrust", t, *[c.partition(lengths) for c in
                                                     rr.Arrows3D.columns(vectors=vec, colors=colors)])
        # the attitude set-point: a ghost of the frame at the vehicle, in the set-point's attitude
        self.columns(f"{base}/setpoint", t, *rr.Transform3D.columns(translation=pos,
                                                                   quaternion=_setpoint_xyzw(res, idx)))
        self.static(f"{base}/setpoint/ghost", rr.LineStrips3D(arms, colors=[GHOST_COLOR], radii=[0.05 * l]))
        # the gust force, at the vehicle, earth frame
        if gusty:
            self.static(f"{base}/gust", rr.Arrows3D.from_fields(colors=[GUST_COLOR], radii=[0.01]))
            self.columns(f"{base}/gust", t, *rr.Arrows3D.columns(origins=pos, vectors=exo[:, -3:] * GUST_ARROW_M_PER_N))
        # events: where the vehicle was when they happened, and the event log
        payload_kg = 0.0
        for ev in sorted(sc.data.get("payload", []), key=lambda e: e["time_s"]):
            payload_kg += ev["mass_kg"]
            self.event(f, ev["time_s"], f"payload {ev['mass_kg']:+g} kg", "INFO")
            if payload_kg > 0:
                side = 0.25 * l * (payload_kg / float(truth["m"])) ** (1 / 3)
                self.at(ev["time_s"], f"{base}/vehicle/payload", rr.Boxes3D(
                    centers=[(0, 0, -0.1 * l - side)], half_sizes=[(side, side, side)], colors=[(200, 160, 60)],
                    fill_mode="solid", labels=[f"payload {payload_kg:g} kg"]))
            else:
                self.at(ev["time_s"], f"{base}/vehicle/payload", rr.Clear(recursive=False))
        for flt in sc.faults:
            mot = ", ".join(str(m) for m in flt["motors"])
            self.event(f, flt["start_s"], f"motor(s) {mot} off for {flt['duration_s']:g} s", "WARN")
            self.event(f, flt["start_s"] + flt["duration_s"], f"motor(s) {mot} back on", "INFO")

    def event(self, f: Flown, t_s: float, text: str, level: str) -> None:
        rr, res = self.rr, f.result
        if not res.t[0] <= t_s <= res.t[-1]:
            return
        i = int(np.searchsorted(res.t, t_s))
        i = min(i, res.t.size - 1)
        p = [float(v) for v in _cols(res, POSITION, i)]
        self.at(t_s, f"/world/{f.key}/events", rr.Points3D([p], colors=[self.colors[f.controller]], radii=[0.03],
                                                          labels=[text]))
        self.at(t_s, f"/events/{f.key}", rr.TextLog(f"{f.label}: {text}", level=level))

    # --- the time series ---
    def series(self, entity: str, t: np.ndarray, values: np.ndarray, names, colors=None) -> None:
        """Scalars: one series per column of ``values`` (one entity: one chunk per call)."""
        rr = self.rr
        values = np.asarray(values, dtype=np.float64)
        kw = {"names": list(names)}
        if colors is not None:
            kw["colors"] = list(colors)
        self.static(entity, rr.SeriesLines(**kw))
        self.columns(entity, t, *rr.Scalars.columns(scalars=values))

    def plots(self) -> dict:
        """Every series of every flight; returns what the blueprint lays out."""
        lay: dict = {"motors": [], "law": {}}
        # position and attitude: one entity per axis holding every flight (and the reference) as its series,
        # so that a plot compares them at the same instant; flights are grouped by their time grid
        grids: dict = {}
        for f in self.flights:
            t = f.result.t[:: _step(f.result.t, PLOT_HZ)]
            grids.setdefault((t.size, float(t[0]), float(t[-1])), []).append(f)
        for gi, group in enumerate(grids.values()):
            tail = "" if len(grids) == 1 else f"/{gi}"
            res0 = group[0].result
            idx = slice(None, None, _step(res0.t, PLOT_HZ))
            t = res0.t[idx]
            refs, seen = [], set()
            for f in group:
                ref = reference(f.scenario, t)["pos"]
                if ref.tobytes() not in seen:
                    seen.add(ref.tobytes())
                    refs.append(ref)
            pos = [_cols(f.result, POSITION, idx) for f in group]
            for i, a in enumerate("xyz"):
                self.series(f"/plots/position/{a}{tail}", t, np.column_stack([r[:, i] for r in refs + pos]),
                            ["reference"] * len(refs) + [f.label for f in group],
                            [REFERENCE_COLOR] * len(refs) + [self.colors[f.controller] for f in group])
            att = []
            for f in group:
                sp = _cols(f.result, SETPOINT, idx)
                sp[:, 2] = libm.wrap(sp[:, 2])
                att.append((np.degrees(true_euler(f.result)[idx]), np.degrees(sp)))
            for i, a in enumerate(("roll", "pitch", "yaw")):
                self.series(f"/plots/attitude/{a}{tail}", t, np.column_stack([c[:, i] for e, sp in att for c in (e, sp)]),
                            [n for f in group for n in (f.label, f"{f.label} set-point")],
                            [c for f in group for c in (self.colors[f.controller], _shade(self.colors[f.controller]))])
        for f in self.flights:
            res = f.result
            idx = slice(None, None, _step(res.t, PLOT_HZ))
            t = res.t[idx]
            cmd_sig = [s for s in actuator_inputs() if res.has(s.name)]
            self.series(f"/plots/motors/{f.key}", t, _cols(res, [s.name for s in cmd_sig], idx),
                        [f"{s.name} [{s.unit}]" for s in cmd_sig])
            lay["motors"].append(f)
            # the law's own signals: every other output of each of its blocks, by block and unit
            shown = {s.name for s in actuator_inputs()} | set(SETPOINT)
            groups: dict = {}
            for block, outputs in (_block_outputs(f.controller) if f.controller in CONTROLLERS else ()):
                for s in outputs:
                    if s.name not in shown and res.has(s.name):
                        groups.setdefault((block, s.unit), []).append(s)
            for (block, unit), sigs in groups.items():
                ent = f"/plots/law/{f.key}/{block}/{_slug(unit)}"
                self.series(ent, t, _cols(res, [s.name for s in sigs], idx), [f"{s.name}: {s.doc}" for s in sigs])
                lay["law"].setdefault(f.controller, []).append((f, block, unit, ent))
        return lay

    # --- the info panel ---
    def info(self) -> None:
        rr, f0 = self.rr, self.flights[0]
        sc, meta = f0.scenario, f0.result.meta
        name = meta.get("scenario", sc.name)
        lines = [f"# {sc.title}", "", f"scenario **{name.split('@')[0]}**"
                 + (f" ({sc.path.name})" if sc.path else "") + "", ""]
        desc = sc.data.get("description")
        if desc:
            lines += [desc, ""]
        rows = [("controller", lambda f: f"{f.label} (`{f.controller}`)"),
                ("variant", lambda f: f.result.meta.get("variant", "")), ("seed", lambda f: f.result.meta.get("seed")),
                ("plant", lambda f: f.result.meta.get("plant", "")),
                ("backend", lambda f: f.result.meta.get("backend", ""))]
        if any("draw" in f.result.meta for f in self.flights):
            rows.append(("campaign draw", lambda f: f"{f.result.meta.get('campaign')} #{f.result.meta.get('draw')}"))
        keys = []
        for f in self.flights:
            keys += [k for k, v in f.metrics.items() if k not in keys and not isinstance(v, (dict, list))]
        lines += ["| | " + " | ".join(f.label for f in self.flights) + " |",
                  "|---|" + "---|" * len(self.flights)]
        for what, get in rows:
            lines.append(f"| {what} | " + " | ".join(_fmt(get(f)) for f in self.flights) + " |")
        for k in keys:
            lines.append(f"| {k} | " + " | ".join(_fmt(f.metrics.get(k)) for f in self.flights) + " |")
        drawn = meta.get("drawn")
        if drawn:
            lines += ["", "drawn: " + ", ".join(f"`{k}` = {_fmt(v)}" for k, v in drawn.items())]
        self.static("/info", rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN))

    # --- the layout ---
    def blueprint(self, lay: dict):
        import rerun.blueprint as rrb
        flights = self.flights

        def view3d(f: Flown):
            start = _cols(f.result, POSITION, 0)
            l = float(_truth(f.result)["l"])
            return rrb.Spatial3DView(
                name=f.label, origin="/world",
                contents=["+ /world", "+ /world/ground/**", "+ /world/ground_effect/**", "+ /world/reference/**",
                          f"+ /world/{f.key}/**"],
                eye_controls=rrb.EyeControls3D(kind="Orbital", position=start + EYE_OFFSET_ARMS * l,
                                               look_target=start, eye_up=(0, 0, 1),
                                               tracking_entity=f"/world/{f.key}/vehicle/hub"),
                line_grid=rrb.LineGrid3D(visible=False))

        groups: dict = {}
        for f in flights:
            groups.setdefault(f.group, []).append(f)
        if len(groups) == 1:
            scene = rrb.Horizontal(*[view3d(f) for f in flights])
        else:
            scene = rrb.Tabs(*[rrb.Horizontal(*[view3d(f) for f in fs], name=g) for g, fs in groups.items()])
        left = rrb.Vertical(scene, rrb.Horizontal(rrb.TextDocumentView(origin="/info", name="flight"),
                                                  rrb.TextLogView(origin="/events", name="events")),
                            row_shares=[3, 1])
        tabs = [
            rrb.Vertical(*[rrb.TimeSeriesView(origin=f"/plots/position/{a}", name=f"{a} [m]") for a in "xyz"],
                         name="position"),
            rrb.Vertical(*[rrb.TimeSeriesView(origin=f"/plots/attitude/{a}", name=f"{a} [deg]")
                           for a in ("roll", "pitch", "yaw")], name="attitude"),
            rrb.Grid(*[rrb.TimeSeriesView(origin=f"/plots/motors/{f.key}", name=f"{f.label}: motor commands [N]")
                       for f in lay["motors"]], name="motors"),
        ]
        for ctrl, items in lay["law"].items():
            by: dict = {}
            for f, block, unit, ent in items:
                by.setdefault((block, unit), []).append(ent)
            label = CONTROLLERS[ctrl].label if ctrl in CONTROLLERS else ctrl
            tabs.append(rrb.Grid(*[rrb.TimeSeriesView(origin="/plots/law", contents=[f"+ {e}" for e in ents],
                                                      name=f"{block} [{unit}]") for (block, unit), ents in by.items()],
                                 name=f"law: {label}"))
        return rrb.Blueprint(rrb.Horizontal(left, rrb.Tabs(*tabs), column_shares=[3, 2]),
                             rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                             rrb.TimePanel(state="collapsed", timeline=TIMELINE))
