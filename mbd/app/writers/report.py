"""The comparison table: our figures for both controllers beside the paper's."""
from __future__ import annotations

import math

from mbd.models.paper_results import HIGHER_IS_BETTER, NOT_RANKED, ROWS


def _num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _fmt(v, key: str) -> str:
    if v is None:
        return "none" if key == "track_loss_s" else "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if _num(v):
        return f"{v:.4g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def _rank_value(v, key):
    if key == "track_loss_s" and v is None:
        return math.inf  # never lost the track
    return v if _num(v) else None


def compare(pid, tde, key):
    """'yes' when the proposed law is at or better than PID, 'no' otherwise."""
    if key in NOT_RANKED:
        return "-"
    a, b = _rank_value(pid, key), _rank_value(tde, key)
    if a is None or b is None:
        return "n/a"
    if a == b:
        return "tie"
    better = b > a if key in HIGHER_IS_BETTER else b < a
    return "yes" if better else "no"


def table_rows(summary: dict) -> list[dict]:
    rows = []
    for scen, experiment, key, unit, paper_pid, paper_tde in ROWS:
        exp = summary.get(scen)
        if not exp:
            continue
        ours_pid = exp.get("pid", {}).get(key)
        ours_tde = exp.get("tde", {}).get(key)
        rows.append({"scenario": scen, "experiment": experiment, "metric": key, "unit": unit,
                     "paper_pid": paper_pid, "ours_pid": ours_pid, "paper_tde": paper_tde, "ours_tde": ours_tde,
                     "proposed_better_ours": compare(ours_pid, ours_tde, key),
                     "proposed_better_paper": compare(paper_pid, paper_tde, key)})
    return rows


def markdown_table(rows: list[dict]) -> str:
    head = ("| experiment (paper) | metric | unit | PID paper | PID ours | proposed paper | proposed ours "
            "| proposed better: ours | paper |")
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        lines.append(f"| {r['experiment']} | {r['metric']} | {r['unit']} | {_fmt(r['paper_pid'], r['metric'])} "
                     f"| {_fmt(r['ours_pid'], r['metric'])} | {_fmt(r['paper_tde'], r['metric'])} "
                     f"| {_fmt(r['ours_tde'], r['metric'])} | {r['proposed_better_ours']} "
                     f"| {r['proposed_better_paper']} |")
    return "\n".join(lines)


def sweep_table(summary: dict) -> str:
    exp = summary.get("motor_off_sweep")
    if not exp:
        return ""
    lines = ["| off time [s] | PID: recovered | descent [m] | overshoot [m] | recovery [s] "
             "| proposed: recovered | descent [m] | overshoot [m] | recovery [s] |", "|" + "---|" * 9]
    offs = sorted({float(k) for c in ("pid", "tde") for k in exp.get(c, {}).get("runs", {})})
    for off in offs:
        cells = [f"{off:g}"]
        for c in ("pid", "tde"):
            run = exp.get(c, {}).get("runs", {}).get(f"{off:g}", {})
            cells += [_fmt(run.get("recovered"), ""), _fmt(run.get("descent"), ""), _fmt(run.get("overshoot"), ""),
                      _fmt(run.get("recovery_s"), "")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
