"""Campaign plots per scenario: CDF of each headline metric per controller, each headline metric
against every drawn quantity (sensitivity), a failure map over the two most influential ones, and the
failures against the feasibility margins (feasible and infeasible draws apart)."""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mbd.app.campaign.frame import Frame  # noqa: E402
from mbd.app.writers.plots import law_color  # noqa: E402
from mbd.models.controllers import CONTROLLERS  # noqa: E402


def _color(ctrl: str, i: int) -> str:
    """The law's colour of every plot (mbd.app.writers.plots)."""
    return law_color(ctrl)


def _label(ctrl: str) -> str:
    return CONTROLLERS[ctrl].label if ctrl in CONTROLLERS else ctrl


def _save(fig, path: Path) -> Path:
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)
    return path


def _clip_top(y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Values with inf put just above the finite range (returned mask: those that were inf)."""
    inf = ~np.isfinite(y)
    fin = y[~inf]
    top = (np.max(fin) * 1.08 if fin.size and np.max(fin) > 0 else 1.0) if fin.size else 1.0
    return np.where(inf, top, y), inf, top


def cdf_figure(c, sc, fr: Frame, summ: dict, path: Path) -> Path:
    head = summ["headline"]
    fig, axes = plt.subplots(1, max(1, len(head)), figsize=(4.2 * max(1, len(head)), 3.4), squeeze=False)
    fig.suptitle(f"{sc.name}: CDF over {fr.n} draws (a curve below 1 at the right: flights without a value)",
                 fontsize=10)
    for j, m in enumerate(head):
        ax = axes[0][j]
        for i, ctrl in enumerate(c.controllers):
            x = fr.metric(ctrl, m)
            fin = np.sort(x[np.isfinite(x)])
            y = np.arange(1, fin.size + 1) / max(1, x.size)
            ax.step(fin, y, where="post", color=_color(ctrl, i), label=_label(ctrl))
        ax.set_xlabel(m); ax.set_ylabel("share of draws"); ax.set_ylim(0, 1.02); ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def sensitivity_figure(c, sc, fr: Frame, summ: dict, path: Path) -> Path | None:
    params = summ["parameters"]
    if not params or not summ["headline"]:
        return None
    m = summ["headline"][0]
    ncol = min(4, len(params))
    nrow = math.ceil(len(params) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 2.9 * nrow), squeeze=False, sharey=True)
    h = 2.9 * nrow
    fig.suptitle(f"{sc.name}: {m} against each drawn quantity (x: failed flight; top edge: no value)",
                 y=1 - 0.12 / h, fontsize=10)
    for j, k in enumerate(params):
        ax = axes[j // ncol][j % ncol]
        rho = []
        for i, ctrl in enumerate(c.controllers):
            x = fr.values(ctrl, k)
            y, inf, _ = _clip_top(fr.metric(ctrl, m))
            fail = fr.flag(ctrl, "failed")
            ax.scatter(x[~fail], y[~fail], s=4, alpha=0.45, color=_color(ctrl, i), linewidths=0)
            ax.scatter(x[fail], y[fail], s=14, marker="x", color=_color(ctrl, i), linewidths=0.8)
            r = summ["sensitivity"][m][ctrl].get(k)
            rho.append(f"{ctrl} {r:+.2f}" if r is not None else f"{ctrl} -")
        ax.set_xlabel(k, fontsize=8, labelpad=1); ax.tick_params(labelsize=7, pad=1)
        ax.locator_params(nbins=4)
        if j % ncol == 0:
            ax.set_ylabel(m, fontsize=8)
        ax.set_title("rho " + ", ".join(rho), fontsize=8)
    for j in range(len(params), nrow * ncol):
        axes[j // ncol][j % ncol].axis("off")
    handles = [plt.Line2D([], [], ls="", marker="o", color=_color(ctrl, i), label=_label(ctrl))
               for i, ctrl in enumerate(c.controllers)]
    fig.legend(handles=handles, loc="upper left", fontsize=8, frameon=False, ncol=len(handles),
               bbox_to_anchor=(0.01, 1 - 0.25 / h))
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.5 / h, top=1 - 0.8 / h, wspace=0.25, hspace=0.55)
    return _save(fig, path)


def failure_map_figure(c, sc, fr: Frame, summ: dict, path: Path) -> Path | None:
    infl = summ["influential"]
    if len(infl) < 2:
        return None
    kx, ky = infl
    fig, axes = plt.subplots(1, len(c.controllers), figsize=(4.6 * len(c.controllers), 4.0), squeeze=False)
    fig.suptitle(f"{sc.name}: failures over the two most influential quantities (by {summ['influence_basis']})",
                 fontsize=10)
    for i, ctrl in enumerate(c.controllers):
        ax = axes[0][i]
        x, y, fail = fr.values(ctrl, kx), fr.values(ctrl, ky), fr.flag(ctrl, "failed")
        ax.scatter(x[~fail], y[~fail], s=6, color="0.7", linewidths=0, label="flew")
        ax.scatter(x[fail], y[fail], s=22, marker="x", color="tab:red", linewidths=1.0, label="failed")
        ax.set_xlabel(kx); ax.set_ylabel(ky); ax.grid(alpha=0.3)
        ax.set_title(f"{_label(ctrl)}: {int(fail.sum())} of {fr.n} failed", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return _save(fig, path)


def feasibility_figure(c, sc, fr: Frame, summ: dict, path: Path) -> Path | None:
    """Failures over the feasibility margins (mbd/sim/feasibility.py): thrust needed / available against
    the shutdown's fall / height (fault scenarios) or the reference's rate x motor lag; infeasible draws grey."""
    from mbd.sim.feasibility import RATE_TAU_MAX, THRUST_MARGIN
    fs = summ.get("feasibility")
    if fs is None:
        return None
    feas, _ = fr.feasible()
    ctrl0 = c.controllers[0]
    x, _, _ = _clip_top(np.nan_to_num(fr.values(ctrl0, "feasibility.thrust_ratio"), nan=np.inf))
    drop = np.nan_to_num(fr.values(ctrl0, "feasibility.drop_ratio"), nan=np.inf)   # None: cannot brake
    ky, ylim = ("feasibility.drop_ratio", 1.0) if np.any(drop > 0) else ("feasibility.rate_tau", RATE_TAU_MAX)
    y, _, _ = _clip_top(np.nan_to_num(fr.values(ctrl0, ky), nan=np.inf))
    fig, axes = plt.subplots(1, len(c.controllers), figsize=(4.6 * len(c.controllers), 4.0), squeeze=False)
    fig.suptitle(f"{sc.name}: failures against what the truth vehicle can do (grey: infeasible draws)", fontsize=10)
    for i, ctrl in enumerate(c.controllers):
        ax = axes[0][i]
        fail = fr.flag(ctrl, "failed")
        for mask, col, lab in ((feas, "0.55", "feasible, flew"), (~feas, "0.85", "infeasible, flew")):
            ax.scatter(x[mask & ~fail], y[mask & ~fail], s=6, color=col, linewidths=0, label=lab)
        ax.scatter(x[feas & fail], y[feas & fail], s=22, marker="x", color="tab:red", linewidths=1.0,
                   label="feasible, failed")
        ax.scatter(x[~feas & fail], y[~feas & fail], s=16, marker="x", color="0.6", linewidths=0.8,
                   label="infeasible, failed")
        ax.axvline(1 - THRUST_MARGIN, color="k", lw=0.8, ls="--")
        ax.axhline(ylim, color="k", lw=0.8, ls="--")
        st = fs["controllers"][ctrl]
        ax.set_title(f"{_label(ctrl)}: failed {st['feasible']['failures']}/{st['feasible']['n']} feasible, "
                     f"{st['infeasible']['failures']}/{st['infeasible']['n']} infeasible", fontsize=8)
        ax.set_xlabel("peak thrust needed / available"); ax.set_ylabel(ky.split(".", 1)[1]); ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    return _save(fig, path)


def scenario_plots(c, sc, table, summ: dict, folder: Path) -> list[Path]:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fr = Frame(table, sc.name, c.controllers)
    out = [cdf_figure(c, sc, fr, summ, folder / f"cdf_{sc.name}.png"),
           sensitivity_figure(c, sc, fr, summ, folder / f"sensitivity_{sc.name}.png"),
           failure_map_figure(c, sc, fr, summ, folder / f"failures_{sc.name}.png"),
           feasibility_figure(c, sc, fr, summ, folder / f"feasibility_{sc.name}.png")]
    return [p for p in out if p is not None]
