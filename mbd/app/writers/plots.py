"""PNG plots in the manner of the paper's Figs. 9-11 (reference vs every law flown).

Every figure names what was flown in its caption (scenario, controllers, variant, seed, plant, backend).
``experiment_figures`` draws all figures of one experiment: position per axis against the reference and
attitude per axis against each law's set-point (its ZYX angles, mbd.sim.views); a TDE law's estimates,
sliding surfaces and mixer saturation; for the spiral also its 3-D path and the tracking error over time.
Each law's line style comes from the registry (its colour, or one of a palette in registration order)."""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

if "IPython" not in sys.modules:    # files only; in a notebook (mbd.api) keep the notebook's backend
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mbd.core import libm  # noqa: E402
from mbd.models.controllers import CONTROLLERS  # noqa: E402
from mbd.sim.scenario import Scenario, reference  # noqa: E402
from mbd.sim.views import setpoint_euler, true_euler  # noqa: E402

# colours of the laws that state none, in registration order (matplotlib's tab10 after its first two)
PALETTE = ("tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def law_color(ctrl: str) -> str:
    """The law's line colour: its own, else the next of the palette (a name no law has: grey)."""
    if ctrl not in CONTROLLERS:
        return "0.4"
    law = CONTROLLERS[ctrl]
    if law.color:
        return law.color
    free = [c for c in PALETTE if c not in {CONTROLLERS[k].color for k in CONTROLLERS}]
    unstyled = [k for k in CONTROLLERS if not CONTROLLERS[k].color]
    return free[unstyled.index(ctrl) % len(free)]


def style(ctrl: str) -> dict:
    """How a law's flight is drawn."""
    label = CONTROLLERS[ctrl].label if ctrl in CONTROLLERS else ctrl
    return dict(color=law_color(ctrl), lw=1.0, label=label)


def setpoint_style(ctrl: str) -> dict:
    """How a law's attitude set-point is drawn."""
    law = CONTROLLERS.get(ctrl)
    return dict(color=(law.setpoint_color if law else None) or law_color(ctrl), lw=0.8, ls="--",
                label=f"{law.legend if law else ctrl} set-point")


def caption(sc: Scenario, runs: dict) -> str:
    """What was flown: scenario, controllers, variant, seed, plant and backend (from the flights' meta)."""
    metas = [r.meta for r in runs.values()]
    m = metas[0] if metas else {}

    def one(key, default="?"):
        vals = sorted({str(x.get(key, default)) for x in metas})
        return "/".join(vals) if vals else default
    ctrls = ", ".join(style(c)["label"] for c in runs)
    return (f"scenario {sc.name} | controller(s): {ctrls} | variant {one('variant', 'refined')} | "
            f"seed {one('seed')} | {m.get('plant', 'truth')} plant | {m.get('backend', 'casadi')} backend")


def _faults(ax, sc: Scenario) -> None:
    """Shade the scenario's motor shutdowns."""
    for f in sc.faults:
        ax.axvspan(f["start_s"], f["start_s"] + f["duration_s"], color="0.5", alpha=0.15, lw=0)


def _captioned(fig, sc: Scenario, runs: dict) -> None:
    fig.tight_layout(rect=(0, 0.035, 1, 1))
    fig.text(0.5, 0.008, caption(sc, runs), ha="center", va="bottom", fontsize=8, color="0.25")


def _save(fig, path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def experiment_figure(sc: Scenario, runs: dict, path: Path, attitude: bool = True) -> None:
    """Position per axis (and attitude) of each controller against the reference, as a PNG."""
    _save(draw_experiment(sc, runs, attitude), path)


def draw_experiment(sc: Scenario, runs: dict, attitude: bool = True):
    """The figure of ``experiment_figure`` (``runs``: controller -> SimResult), returned, not saved."""
    rows = 2 if attitude else 1
    fig, axes = plt.subplots(rows, 3, figsize=(15, 3.6 * rows), squeeze=False)
    fig.suptitle(sc.title)
    any_res = next(iter(runs.values()))
    ref = reference(sc, any_res.t)
    for i, a in enumerate("xyz"):
        ax = axes[0][i]
        ax.plot(any_res.t, ref["pos"][:, i], "k--", lw=1.0, label="reference")
        for ctrl, res in runs.items():
            ax.plot(res.t, res[f"p_{a}"], **style(ctrl))
        _faults(ax, sc)
        ax.set_xlabel("t [s]"); ax.set_ylabel(f"{a} [m]"); ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    if attitude:
        sp = {ctrl: setpoint_euler(res) for ctrl, res in runs.items()}
        for i, a in enumerate(("roll", "pitch", "yaw")):
            ax = axes[1][i]
            for ctrl, res in runs.items():
                ax.plot(res.t, np.degrees(true_euler(res)[:, i]), **style(ctrl))
                s = sp[ctrl][:, i]
                ref = s if i < 2 else libm.wrap(s)
                ax.plot(res.t, np.degrees(ref), **setpoint_style(ctrl))
            _faults(ax, sc)
            ax.set_xlabel("t [s]"); ax.set_ylabel(f"{a} [deg]"); ax.grid(alpha=0.3)
        axes[1][0].legend(fontsize=8)
    _captioned(fig, sc, runs)
    return fig


def spiral_path_figure(sc: Scenario, runs: dict, path: Path) -> None:
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    any_res = next(iter(runs.values()))
    ref = reference(sc, any_res.t)
    ax.plot(ref["pos"][:, 0], ref["pos"][:, 1], ref["pos"][:, 2], "k--", lw=0.8, label="reference")
    for ctrl, res in runs.items():
        ax.plot(res["p_x"], res["p_y"], res["p_z"], **style(ctrl))
    ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]"); ax.set_zlabel("z [m]")
    ax.set_title(sc.title + ": 3-D path")
    ax.legend(fontsize=8)
    _captioned(fig, sc, runs)
    _save(fig, path)


def sweep_figure(sc: Scenario, sweep_runs: dict, path: Path) -> None:
    """z(t) for every off time, one panel per controller."""
    ctrls = list(sweep_runs)
    fig, axes = plt.subplots(1, len(ctrls), figsize=(7 * len(ctrls), 4), squeeze=False)
    fig.suptitle(sc.title)
    for j, ctrl in enumerate(ctrls):
        ax = axes[0][j]
        offs = sorted(sweep_runs[ctrl])
        cmap = plt.get_cmap("viridis")
        for k, off in enumerate(offs):
            res = sweep_runs[ctrl][off]
            ax.plot(res.t, res["p_z"], color=cmap(k / max(1, len(offs) - 1)), lw=1.0, label=f"off {off:g} s")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_title(style(ctrl)["label"]); ax.set_xlabel("t [s]"); ax.set_ylabel("z [m]"); ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    _captioned(fig, sc, {c: next(iter(r.values())) for c, r in sweep_runs.items()})
    _save(fig, path)


def tracking_error_figure(sc: Scenario, runs: dict, path: Path) -> None:
    """Horizontal and vertical tracking error over time, every law, with the track-loss threshold."""
    fig, axes = plt.subplots(2, 1, figsize=(15, 6.4), sharex=True)
    fig.suptitle(sc.title + ": tracking error")
    loss = float(sc.get("metrics", "track_loss_m", 1.0))
    for ctrl, res in runs.items():
        ref = reference(sc, res.t)["pos"]
        e = np.column_stack([res[f"p_{a}"] for a in "xyz"]) - ref
        horiz = np.hypot(e[:, 0], e[:, 1])
        axes[0].plot(res.t, horiz, **style(ctrl))
        axes[1].plot(res.t, e[:, 2], **style(ctrl))
        lost = np.nonzero(horiz > loss)[0]
        if lost.size:
            axes[0].axvline(res.t[lost[0]], color=style(ctrl)["color"], ls=":", lw=1.0,
                            label=f"{style(ctrl)['label']}: track lost at {res.t[lost[0]]:.1f} s")
    axes[0].axhline(loss, color="k", ls="--", lw=0.8, label=f"track loss threshold {loss:g} m")
    axes[0].set_ylabel("horizontal error [m]"); axes[1].set_ylabel("vertical error z - z_ref [m]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    _captioned(fig, sc, runs)
    _save(fig, path)


def law_figure(sc: Scenario, res, path: Path) -> None:
    """A TDE law's inside: TDE estimates, sliding surfaces and mixer saturation over time."""
    fig, axes = plt.subplots(2, 2, figsize=(15, 7.2), sharex=True)
    ctrl = res.meta.get("controller")
    fig.suptitle(sc.title + ": " + (CONTROLLERS[ctrl].label if ctrl in CONTROLLERS else "law")
                 + ", TDE estimates, surfaces, mixer")
    colors = dict(zip("xyz", ("tab:red", "tab:green", "tab:blue")))
    for a in "xyz":
        axes[0][0].plot(res.t, res[f"Phat_out_{a}"], color=colors[a], lw=0.9, label=f"P_hat {a}")
        axes[0][1].plot(res.t, res[f"s_pos_{a}"], color=colors[a], lw=0.9, label=f"s_pos {a}")
    for a, c in zip(("phi", "theta", "psi"), colors.values()):
        axes[1][0].plot(res.t, res[f"s_{a}"], color=c, lw=0.9, label=f"s_{a}")
    axes[0][0].set_ylabel("TDE estimate (position loop) [N]")
    axes[0][1].set_ylabel("position surface [m/s]")
    axes[1][0].set_ylabel("attitude surface [rad]")
    sat = res["mix_sat"]
    dt = float(res.t[1] - res.t[0]) if res.t.size > 1 else 1.0
    k = max(1, min(len(sat), int(round(0.25 / dt))))   # a flight shorter than the window: its length
    share = np.convolve(sat, np.ones(k) / k, mode="same")
    ax = axes[1][1]
    ax.plot(res.t, sat, color="tab:red", alpha=0.3, lw=0.5, drawstyle="steps-mid", label="saturated step")
    ax.plot(res.t, share, color="tab:red", lw=1.0, label="share over 0.25 s")
    ax.set_ylim(-0.02, 1.05)
    ax.set_ylabel("mixer saturation"); ax.set_title(f"{100 * float(np.mean(sat)):.1f} % of attitude steps saturated",
                                                    fontsize=9)
    for row in axes:
        for a in row:
            _faults(a, sc)
            a.grid(alpha=0.3); a.legend(fontsize=7, loc="upper right")
    for a in axes[1]:
        a.set_xlabel("t [s]")
    _captioned(fig, sc, {ctrl or "law": res})
    _save(fig, path)


def experiment_figures(sc: Scenario, runs: dict, folder: Path, attitude: bool = True) -> list[Path]:
    """Every figure of one (non-sweep) experiment into ``folder``: ``<name>.png``, ``<name>_<law>_law.png``
    for a law with TDE estimates and surfaces, and for a spiral ``<name>_path.png`` and ``<name>_error.png``."""
    folder = Path(folder)
    out = [folder / f"{sc.name}.png"]
    experiment_figure(sc, runs, out[0], attitude=attitude)
    for ctrl, res in runs.items():
        if res.has("Phat_out_x") and res.has("mix_sat"):
            out.append(folder / f"{sc.name}_{ctrl}_law.png")
            law_figure(sc, res, out[-1])
    if sc.data.get("reference", {}).get("kind") == "spiral":
        out += [folder / f"{sc.name}_path.png", folder / f"{sc.name}_error.png"]
        spiral_path_figure(sc, runs, out[-2])
        tracking_error_figure(sc, runs, out[-1])
    return out
