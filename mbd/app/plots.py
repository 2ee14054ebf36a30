"""PNG plots in the manner of the paper's Figs. 9-11 (reference vs both controllers)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mbd.sim.metrics import true_euler  # noqa: E402
from mbd.sim.scenario import Scenario, reference  # noqa: E402

STYLE = {"pid": dict(color="tab:orange", lw=1.0, label="cascaded PID"),
         "tde": dict(color="tab:blue", lw=1.0, label="FPID-TDE + FNTSM-TDE")}


def _save(fig, path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def experiment_figure(sc: Scenario, runs: dict, path: Path, attitude: bool = True) -> None:
    """Position per axis (and attitude) of each controller against the reference."""
    rows = 2 if attitude else 1
    fig, axes = plt.subplots(rows, 3, figsize=(15, 3.6 * rows), squeeze=False)
    fig.suptitle(sc.title)
    any_res = next(iter(runs.values()))
    ref = reference(sc, any_res.t)
    for i, a in enumerate("xyz"):
        ax = axes[0][i]
        ax.plot(any_res.t, ref["pos"][:, i], "k--", lw=1.0, label="reference")
        for ctrl, res in runs.items():
            ax.plot(res.t, res[f"p_{a}"], **STYLE[ctrl])
        ax.set_xlabel("t [s]"); ax.set_ylabel(f"{a} [m]"); ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    if attitude:
        for i, a in enumerate(("roll", "pitch", "yaw")):
            ax = axes[1][i]
            for ctrl, res in runs.items():
                ax.plot(res.t, np.degrees(true_euler(res)[:, i]), **STYLE[ctrl])
            ax.set_xlabel("t [s]"); ax.set_ylabel(f"{a} [deg]"); ax.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, path)


def spiral_path_figure(sc: Scenario, runs: dict, path: Path) -> None:
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    any_res = next(iter(runs.values()))
    ref = reference(sc, any_res.t)
    ax.plot(ref["pos"][:, 0], ref["pos"][:, 1], ref["pos"][:, 2], "k--", lw=0.8, label="reference")
    for ctrl, res in runs.items():
        ax.plot(res["p_x"], res["p_y"], res["p_z"], **STYLE[ctrl])
    ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]"); ax.set_zlabel("z [m]")
    ax.set_title(sc.title + ": 3-D path")
    ax.legend(fontsize=8)
    fig.tight_layout()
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
        ax.set_title(STYLE[ctrl]["label"]); ax.set_xlabel("t [s]"); ax.set_ylabel("z [m]"); ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)
