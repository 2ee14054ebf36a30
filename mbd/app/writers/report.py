"""The comparison table: every law flown against the project's baseline, beside the paper's figures.

Rows: for the paper's experiments the metrics the paper reports (models/paper_results.py), for any other
scenario the tracking and command metrics of every flight (``GENERIC``). Columns: the baseline, then every
other law in registration order with its verdict against the baseline ("better: ours"); a law the paper
reports (its two laws) also gets the paper's figure and the paper's verdict. For the paper's laws this is
the paper's table.
"""
from __future__ import annotations

import math

from mbd.models.controllers import CONTROLLERS
from mbd.models.paper_results import HIGHER_IS_BETTER, NOT_RANKED, PAPER_LAWS, ROWS

# the rows of a scenario the paper does not report: (metric, unit), fault metrics where the flight has them
GENERIC = (("rmse_x", "m"), ("rmse_y", "m"), ("rmse_z", "m"), ("rmse_roll", "deg"), ("rmse_pitch", "deg"),
           ("rmse_yaw", "deg"), ("rmse_thrust_axis", "deg"), ("max_error", "m"), ("cmd_increment_N", "N"),
           ("mixer_saturated_share", "1"), ("descent", "m"), ("recovery_s", "s"))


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


def compare(base, other, key):
    """'yes' when the other law is at or better than the baseline, 'no' otherwise."""
    if key in NOT_RANKED:
        return "-"
    a, b = _rank_value(base, key), _rank_value(other, key)
    if a is None or b is None:
        return "n/a"
    if a == b:
        return "tie"
    better = b > a if key in HIGHER_IS_BETTER else b < a
    return "yes" if better else "no"


def column(law: str) -> str:
    """How the table names a law: the paper's name for its laws, else the law's legend."""
    if law in PAPER_LAWS:
        return PAPER_LAWS[law]
    return CONTROLLERS[law].legend if law in CONTROLLERS else law


def _row_keys(summary: dict):
    """(scenario, experiment, metric, unit, paper figures by law) of every row, in table order."""
    for scen, experiment, key, unit, *figures in ROWS:
        if summary.get(scen):
            yield scen, experiment, key, unit, dict(zip(PAPER_LAWS, figures))
    for scen, exp in summary.items():
        if any(r[0] == scen for r in ROWS) or not exp:
            continue
        flights = [m for m in exp.values() if "runs" not in m]      # a sweep has its own table
        for key, unit in GENERIC:
            if any(key in m for m in flights):
                yield scen, scen, key, unit, {}


def table_rows(summary: dict, laws=None, baseline: str | None = None) -> list[dict]:
    """The rows of the table: ``ours_<law>`` of every law (default: those of the summary, in its order),
    ``paper_<law>`` of a law the paper reports, ``better_ours_<law>`` / ``better_paper_<law>`` of every law
    but the ``baseline`` (default: the first)."""
    laws = list(laws or next(iter(summary.values()), {}))
    base = baseline if baseline in laws else laws[0]
    rows = []
    for scen, experiment, key, unit, paper in _row_keys(summary):
        exp = summary[scen]
        r = {"scenario": scen, "experiment": experiment, "metric": key, "unit": unit}
        for law in laws:
            if law in PAPER_LAWS:
                r[f"paper_{law}"] = paper.get(law)
            r[f"ours_{law}"] = exp.get(law, {}).get(key)
        for law in laws:
            if law != base:
                r[f"better_ours_{law}"] = compare(r[f"ours_{base}"], r[f"ours_{law}"], key)
                if law in PAPER_LAWS and base in PAPER_LAWS:
                    r[f"better_paper_{law}"] = compare(r[f"paper_{base}"], r[f"paper_{law}"], key)
        rows.append(r)
    return rows


def _columns(laws, base, paper: bool) -> list[tuple[str, str]]:
    """(heading, row key) of every column after experiment, metric and unit (``paper``: with the paper's)."""
    cols = []
    for law in [base] + [x for x in laws if x != base]:
        name = column(law)
        if paper and law in PAPER_LAWS:
            cols.append((f"{name} paper", f"paper_{law}"))
        cols.append((f"{name} ours", f"ours_{law}"))
        if law != base:
            cols.append((f"{name} better: ours", f"better_ours_{law}"))
            if paper and law in PAPER_LAWS and base in PAPER_LAWS:
                cols.append(("paper", f"better_paper_{law}"))
    return cols


def markdown_table(rows: list[dict], laws=None, baseline: str | None = None) -> str:
    if not rows:
        return "(no metric to compare)"
    laws = list(laws or [k[5:] for k in rows[0] if k.startswith("ours_")])
    base = baseline if baseline in laws else laws[0]
    paper = any(r["scenario"] == row[0] for r in rows for row in ROWS)     # a row of the paper's experiments
    cols = _columns(laws, base, paper)
    lines = ["| experiment (paper) | metric | unit | " + " | ".join(h for h, _ in cols) + " |",
             "|" + "---|" * (3 + len(cols))]
    for r in rows:
        cells = [r["experiment"], r["metric"], r["unit"]]
        cells += [r[k] if k.startswith("better_") else _fmt(r[k], r["metric"]) for _, k in cols]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def sweep_table(summary: dict, laws=None) -> str:
    exp = summary.get("motor_off_sweep")
    if not exp:
        return ""
    laws = list(laws or exp)
    head = ["off time [s]"]
    for law in laws:
        head += [f"{column(law)}: recovered", "descent [m]", "overshoot [m]", "recovery [s]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    offs = sorted({float(k) for c in laws for k in exp.get(c, {}).get("runs", {})})
    for off in offs:
        cells = [f"{off:g}"]
        for c in laws:
            run = exp.get(c, {}).get("runs", {}).get(f"{off:g}", {})
            cells += [_fmt(run.get("recovered"), ""), _fmt(run.get("descent"), ""), _fmt(run.get("overshoot"), ""),
                      _fmt(run.get("recovery_s"), "")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
