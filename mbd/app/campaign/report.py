"""`summary.json` and `report.md` of a campaign: failure rates with Wilson intervals, quantiles,
paired comparisons (sign test), sensitivities; plots in mbd.app.campaign.plots.

Conventions (also in docs/guides/campaigns.md):

- a flight *fails* when it goes non-finite, touches the ground from the air, loses the track
  (horizontal error above the scenario's ``track_loss_m``) or, in a fault scenario, does not recover;
  the rate's 95 % interval is Wilson's score interval;
- median / p90 / worst of a metric are empirical quantiles over *all* draws (no interpolation); a flight
  without a value (non-finite, an error, not recovered) counts as the worst possible value (shown as
  inf), so a p90 of inf means more than 10 % of the flights have none; "p90" of a metric where higher is
  better (``min_z``) is its 10th percentile;
- paired comparison of controller B against the first controller A, draw by draw (same vehicle, same
  noise): B better / worse / tied, share of draws where B is better, two-sided sign-test p-value over
  the untied draws (binomial, p = 0.5); failures: draws where only A, only B or both failed, with the
  exact McNemar p-value;
- sensitivity: Spearman's rank correlation of a metric (or of failing) with each drawn quantity;
- feasibility (rows with a ``feasible`` column, mbd/sim/feasibility.py): failures, headline quantiles and
  the paired comparison again among the feasible draws, and failures among the infeasible ones, apart.
"""
from __future__ import annotations

import math
import os
import platform
import shutil
import time
from pathlib import Path

import numpy as np
import pyarrow as pa

from mbd.app.campaign.frame import Frame
from mbd.app.writers.jsonio import write_json
from mbd.app.writers.runinfo import run_info
from mbd.core.fsutil import atomic_write_text, swap_in, temp_dir_beside
from mbd.models.controllers import CONTROLLERS
from mbd.sim.campaign import HIGHER_IS_BETTER, Campaign

Z95 = 1.959963984540054
NOT_SUMMARISED = {"track_loss_s", "fault_start_s", "fault_duration_s", "seed", "draw"}
FAIL_KINDS = ("fail_nonfinite", "fail_ground", "fail_track", "fail_recovery")
# compared draw by draw in report.md after the headline metrics (summary.json has every metric)
SECONDARY = ("rmse_x", "rmse_y", "rmse_z", "rmse_roll", "rmse_pitch", "rmse_yaw", "excursion_x", "excursion_y",
             "overshoot", "peak_down_speed", "min_z", "cmd_increment_N", "mixer_saturated_share")


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def sign_test(better: int, worse: int) -> float:
    """Two-sided sign-test p-value over the untied pairs."""
    from scipy.stats import binomtest
    n = better + worse
    return 1.0 if n == 0 else float(binomtest(better, n, 0.5).pvalue)


def quantiles(x: np.ndarray, higher_better: bool) -> dict:
    if x.size == 0:
        return {"median": None, "p90": None, "worst": None, "n_unknown": 0}
    q = 0.1 if higher_better else 0.9
    return {"median": float(np.quantile(x, 0.5, method="inverted_cdf")),
            "p90": float(np.quantile(x, q, method="inverted_cdf")),
            "worst": float(np.min(x) if higher_better else np.max(x)),
            "n_unknown": int(np.sum(~np.isfinite(x)))}


def spearman(a: np.ndarray, b: np.ndarray) -> float | None:
    """Spearman's rho of two columns (NaN rows dropped; inf ranks highest); None when undefined."""
    from scipy.stats import spearmanr
    ok = ~(np.isnan(a) | np.isnan(b))
    a, b = a[ok], b[ok]
    if a.size < 3 or np.all(a == a[0]) or np.all(b == b[0]):
        return None
    r = spearmanr(a, b).statistic
    return float(r) if np.isfinite(r) else None


def headline(c: Campaign, scenario: str, columns: list[str]) -> list[str]:
    """The metrics the report leads with: the campaign's choice, else by the scenario's kind."""
    if scenario in c.report_metrics:
        return c.report_metrics[scenario]
    if "recovery_s" in columns:
        out = ["recovery_s", "descent", "max_error", "rmse_pos"]
    else:
        out = ["rmse_pos", "max_error", "rmse_z"]
    if "payload_drop" in columns:
        out.append("payload_drop")
    return [m for m in out if m in columns]


def summarise(c: Campaign, table) -> dict:
    """Every figure of the report, per scenario."""
    cols = table.column_names
    out = {}
    for sc in c.scenarios:
        fr = Frame(table, sc.name, c.controllers)
        present = [m for m in cols if "." not in m and m not in NOT_SUMMARISED
                   and m not in ("scenario", "controller", "error", "failed") and not m.startswith("fail_")
                   and table.schema.field(m).type == pa.float64()
                   and any(v is not None for ctrl in c.controllers for v in fr.cols[ctrl][m])]
        head = headline(c, sc.name, present)
        per = {}
        for ctrl in c.controllers:
            fail = fr.flag(ctrl, "failed")
            k = int(fail.sum())
            per[ctrl] = {
                "n": fr.n,
                "failures": {"count": k, "rate": k / fr.n if fr.n else 0.0, "ci95": list(wilson(k, fr.n)),
                             "by_kind": {f[5:]: int(fr.flag(ctrl, f).sum()) for f in FAIL_KINDS},
                             "errors": int(sum(1 for e in fr.cols[ctrl]["error"] if e))},
                "metrics": {m: quantiles(fr.metric(ctrl, m), m in HIGHER_IS_BETTER) for m in present},
            }
        paired = paired_comparisons(c, fr, present, np.ones(fr.n, dtype=bool))
        params = [k for k in c.keys_for(sc.name) if k in c.dims]
        sens = {}
        for m in head + ["failed"]:
            sens[m] = {}
            for ctrl in c.controllers:
                y = fr.flag(ctrl, "failed").astype(float) if m == "failed" else fr.metric(ctrl, m)
                sens[m][ctrl] = {k: spearman(fr.values(ctrl, k), y) for k in params}
        basis = "failed" if any(per[ctrl]["failures"]["count"] for ctrl in c.controllers) else (head or ["failed"])[0]
        score = {k: max((abs(sens[basis][ctrl][k] or 0.0) for ctrl in c.controllers), default=0.0) for k in params}
        influential = sorted(params, key=lambda k: (-score[k], k))[:2]
        out[sc.name] = {"title": sc.title, "duration_s": sc.duration_s, "headline": head, "controllers": per,
                        "paired": paired, "sensitivity": sens, "influence_basis": basis,
                        "influential": influential, "parameters": params}
        if "feasible" in table.column_names:
            out[sc.name]["feasibility"] = feasibility_summary(c, fr, head)
    return out


def paired_comparisons(c: Campaign, fr: Frame, metrics: list[str], mask: np.ndarray) -> dict:
    """Every later controller against the first, over the draws in ``mask``: per metric better / worse /
    tied with the sign test, and the failed draws with the exact McNemar test."""
    n = int(mask.sum())
    out = {}
    a = c.controllers[0]
    for b in c.controllers[1:]:
        pm = {}
        for m in metrics:
            xa, xb = fr.metric(a, m)[mask], fr.metric(b, m)[mask]
            if m in HIGHER_IS_BETTER:
                xa, xb = -xa, -xb
            better, worse = int(np.sum(xb < xa)), int(np.sum(xb > xa))
            pm[m] = {"better": better, "worse": worse, "ties": n - better - worse,
                     "share_better": better / n if n else 0.0, "p_sign": sign_test(better, worse)}
        fa, fb = fr.flag(a, "failed") & mask, fr.flag(b, "failed") & mask
        only_a, only_b = int(np.sum(fa & ~fb)), int(np.sum(fb & ~fa))
        out[f"{b}_vs_{a}"] = {"metrics": pm, "failures": {
            f"only_{a}": only_a, f"only_{b}": only_b, "both": int(np.sum(fa & fb)),
            "p_mcnemar": sign_test(only_a, only_b)}}
    return out


def feasibility_summary(c: Campaign, fr: Frame, head: list[str]) -> dict:
    """Failures and headline quantiles among feasible and infeasible draws apart; paired among feasible."""
    feas, infeas = fr.feasible()
    out = {"n_feasible": int(feas.sum()), "n_infeasible": int(infeas.sum()),
           "n_unknown": int(fr.n - feas.sum() - infeas.sum()), "controllers": {}}
    for ctrl in c.controllers:
        fail = fr.flag(ctrl, "failed")
        per = {}
        for name, mask in (("feasible", feas), ("infeasible", infeas)):
            n, k = int(mask.sum()), int((fail & mask).sum())
            per[name] = {"n": n, "failures": k, "rate": k / n if n else 0.0, "ci95": list(wilson(k, n)),
                         "metrics": {m: quantiles(fr.metric(ctrl, m)[mask], m in HIGHER_IS_BETTER) for m in head}}
        out["controllers"][ctrl] = per
    out["paired"] = paired_comparisons(c, fr, head, feas)
    return out


def split_refused(table) -> tuple:
    """(the flown rows, the refused ones): a draw whose set-up the simulator refused in a scenario (for any
    controller) is left out of that scenario's statistics whole and reported apart, never as a failure."""
    import pyarrow.compute as pc
    if "refused" not in table.column_names or table.num_rows == 0:
        return table, table.slice(0, 0)
    ids = list(zip(table["scenario"].to_pylist(), table["draw"].to_pylist()))
    out = {i for i, r in zip(ids, table["refused"].to_pylist()) if r}
    mask = pa.array([i in out for i in ids], type=pa.bool_())
    return table.filter(pc.invert(mask)), table.filter(mask)


def refused_summary(c: Campaign, refused) -> dict:
    """Per scenario: the draws refused and the first reasons (the simulator's one-line errors)."""
    out = {}
    for sc in c.scenarios:
        rows = [r for r in refused.to_pylist() if r["scenario"] == sc.name]
        reasons: dict[str, int] = {}
        for r in rows:
            if r["refused"]:
                reasons[r["error"]] = reasons.get(r["error"], 0) + 1
        out[sc.name] = {"draws": len({r["draw"] for r in rows}), "reasons": dict(list(reasons.items())[:3])}
    return out


def refused_line(summ: dict) -> list[str]:
    r = summ.get("refused", {})
    if not r.get("draws"):
        return []
    return ["", f"Refused draws: {r['draws']} (the simulator refuses the drawn set-up: not flown, left out of "
                f"the figures above, not counted as failures); first reason: {next(iter(r['reasons']), '')}"]


def _fmt(v, unit_digits=3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.{unit_digits}g}" if abs(v) < 1000 else f"{v:.0f}"


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _label(ctrl: str) -> str:
    return CONTROLLERS[ctrl].label if ctrl in CONTROLLERS else ctrl


def _p(p: float) -> str:
    return f"{p:.2g}" if p >= 1e-4 else "< 1e-4"


def scenario_tables(c: Campaign, s: str, summ: dict) -> list[str]:
    """The headline table of one scenario (markdown lines)."""
    head = summ["headline"]
    lines = ["| controller | failures (95 % CI) | " + " | ".join(f"{m} median / p90 / worst" for m in head) + " |",
             "|---|---|" + "---|" * len(head)]
    for ctrl in c.controllers:
        st = summ["controllers"][ctrl]
        f = st["failures"]
        cells = [f"{ctrl}", f"{f['count']}/{st['n']} = {_pct(f['rate'])} ({_pct(f['ci95'][0])} .. {_pct(f['ci95'][1])})"]
        for m in head:
            q = st["metrics"][m]
            cells.append(f"{_fmt(q['median'])} / {_fmt(q['p90'])} / {_fmt(q['worst'])}")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def feasibility_tables(c: Campaign, summ: dict) -> list[str]:
    """Failures and headline quantiles among feasible and infeasible draws apart (markdown lines)."""
    fs = summ.get("feasibility")
    if fs is None:
        return []
    head = summ["headline"]
    lines = [f"Feasible draws (the truth vehicle can fly the reference; mbd/sim/feasibility.py): {fs['n_feasible']}, "
             f"infeasible {fs['n_infeasible']}" + (f", unknown {fs['n_unknown']}" if fs["n_unknown"] else "") + ":", "",
             "| controller | draws | failures (95 % CI) | " + " | ".join(f"{m} median / p90 / worst" for m in head)
             + " |", "|---|---|---|" + "---|" * len(head)]
    for ctrl in c.controllers:
        for name in ("feasible", "infeasible"):
            st = fs["controllers"][ctrl][name]
            if not st["n"]:
                continue
            cells = [ctrl, name, f"{st['failures']}/{st['n']} = {_pct(st['rate'])} ({_pct(st['ci95'][0])} .. "
                                 f"{_pct(st['ci95'][1])})"]
            cells += [f"{_fmt(st['metrics'][m]['median'])} / {_fmt(st['metrics'][m]['p90'])} / "
                      f"{_fmt(st['metrics'][m]['worst'])}" for m in head]
            lines.append("| " + " | ".join(cells) + " |")
    for pair, pr in fs["paired"].items():
        b, a = pair.split("_vs_")
        f = pr["failures"]
        lines += ["", f"Among feasible draws, {b} against {a}: failed only {a} {f[f'only_{a}']}, only {b} "
                      f"{f[f'only_{b}']}, both {f['both']} (McNemar p = {_p(f['p_mcnemar'])}); "
                  + "; ".join(f"{m}: {b} better on {_pct(x['share_better'])} (p {_p(x['p_sign'])})"
                              for m, x in pr["metrics"].items()) + "."]
    return lines


def markdown(c: Campaign, summary: dict, info: dict, plots: dict) -> str:
    L = [f"# Robustness campaign `{c.name}`: {c.title}", ""]
    if c.raw.get("description"):
        L += [" ".join(c.raw["description"].split()), ""]
    scen = ", ".join(f"{sc.name} ({sc.duration_s:g} s)" for sc in c.scenarios)
    L += [f"* {c.draws} paired draws ({c.sampling} sampling, master seed {c.seed}), {len(c.controllers)} controllers "
          f"({', '.join(f'{k}: {_label(k)}' for k in c.controllers)}), scenarios {scen}: "
          f"{info['flights']} flights; {c.plant} plant, {c.variant} laws, controllers at their nominal model unless "
          f"drawn or set below.",
          f"* Campaign key `{info['key']}` (content, models, code); rows in `rows/` (Parquet, one file per batch of "
          f"{c.batch} draws).",
          f"* Run {time.strftime('%Y-%m-%d %H:%M')} on {platform.node() or 'this machine'} ({os.cpu_count()} cores): "
          f"{info['flown']} flights flown now in {info['fly_s']:.1f} s, {info['resumed_batches']} of "
          f"{info['batches']} batches from an earlier run; {info.get('wall_s', 0):.1f} s in all so far.",
          "* A flight fails when it goes non-finite, touches the ground from the air, loses the track or (fault "
          "scenarios) does not recover. Quantiles are over all draws; a flight without a value counts as the worst "
          "(inf). Failure intervals: Wilson 95 %. Paired: sign test over untied draws; failures: exact McNemar.",
          "* Feasible: the truth vehicle alone can fly the scenario's reference (thrust-to-weight against the peak "
          "thrust it needs, motor lag against its rate, height against a shutdown's fall; mbd/sim/feasibility.py); "
          "failures among feasible and infeasible draws are given apart.",
          "", "## Drawn quantities", "", "| quantity | distribution | applies to |", "|---|---|---|"]
    for k in sorted(c.dists):
        d = c.dists[k]
        if d.kind == "same_as":
            desc = f"same draw as `{d.same_as}`"
        elif d.kind == "fixed":
            desc = f"fixed {d.const}"
        elif d.kind == "choice":
            desc = "choice of " + ", ".join(map(str, d.values))
        elif d.kind == "normal":
            desc = f"normal({d.mean:g}, {d.std:g}) in {d.low:g} .. {d.high:g}"
        else:
            desc = f"{d.kind} {d.low:g} .. {d.high:g}"
        if d.relative:
            desc += " (factor on the flight's value)"
        grp = k.split(".")[0]
        where = "all" if grp in ("truth", "nominal") else ", ".join(c.targets.get(grp, ()))
        L.append(f"| `{k}` | {desc} | {where} |")
    for sc in c.scenarios:
        s = sc.name
        summ = summary[s]
        L += ["", f"## {sc.title} (`{s}`, {sc.duration_s:g} s)", ""] + scenario_tables(c, s, summ) + refused_line(summ)
        L += [""] + feasibility_tables(c, summ) if "feasibility" in summ else []
        fault = "recovery_s" in summ["controllers"][c.controllers[0]]["metrics"]
        L += ["", ("What happened (a lost track that recovers is no failure in a fault scenario): " if fault
                   else "Failures by kind: ") + "; ".join(
            f"{ctrl}: " + ", ".join(f"{k} {v}" for k, v in summ["controllers"][ctrl]["failures"]["by_kind"].items())
            + (f", errors {summ['controllers'][ctrl]['failures']['errors']}"
               if summ['controllers'][ctrl]['failures']['errors'] else "")
            for ctrl in c.controllers) + "."]
        for pair, pr in summ["paired"].items():
            b, a = pair.split("_vs_")
            L += ["", f"Paired, {b} against {a} ({summ['controllers'][a]['n']} draws; lower is better except "
                      f"min_z; every metric in summary.json):", "",
                  f"| metric | {b} better | worse | tied | share of draws {b} better | sign-test p |",
                  "|---|---|---|---|---|---|"]
            for m in summ["headline"] + [m for m in SECONDARY if m in pr["metrics"] and m not in summ["headline"]]:
                x = pr["metrics"][m]
                L.append(f"| {m} | {x['better']} | {x['worse']} | {x['ties']} | {_pct(x['share_better'])} | "
                         f"{_p(x['p_sign'])} |")
            f = pr["failures"]
            L += ["", f"Failed draws: only {a} {f[f'only_{a}']}, only {b} {f[f'only_{b}']}, both {f['both']} "
                      f"(McNemar p = {_p(f['p_mcnemar'])})."]
        if summ["parameters"]:
            m0 = summ["headline"][0] if summ["headline"] else "failed"
            L += ["", f"Sensitivity (Spearman rho with each drawn quantity; most influential for "
                      f"{summ['influence_basis']}: {', '.join(f'`{k}`' for k in summ['influential'])}):", "",
                  "| quantity | " + " | ".join(f"{m0}: {ctrl}" for ctrl in c.controllers) + " | "
                  + " | ".join(f"failed: {ctrl}" for ctrl in c.controllers) + " |",
                  "|---|" + "---|" * (2 * len(c.controllers))]
            for k in summ["parameters"]:
                cells = [_fmt(summ["sensitivity"][m0][ctrl][k], 2) for ctrl in c.controllers]
                cells += [_fmt(summ["sensitivity"]["failed"][ctrl][k], 2) for ctrl in c.controllers]
                L.append(f"| `{k}` | " + " | ".join(cells) + " |")
        if plots.get(s):
            L += ["", " ".join(f"![{p.stem}](plots/{p.name})" for p in plots[s])]
    return "\n".join(L) + "\n"


def brief(c: Campaign, summary: dict) -> str:
    L = []
    for sc in c.scenarios:
        L += ["", f"{sc.title} ({sc.duration_s:g} s):"] + scenario_tables(c, sc.name, summary[sc.name])
        L += refused_line(summary[sc.name])[1:]
        L += feasibility_tables(c, summary[sc.name])
        for pair, pr in summary[sc.name]["paired"].items():
            b, a = pair.split("_vs_")
            L.append("  paired: " + "; ".join(f"{m}: {b} better on {_pct(pr['metrics'][m]['share_better'])} "
                                             f"(p {_p(pr['metrics'][m]['p_sign'])})"
                                             for m in summary[sc.name]["headline"]))
    return "\n".join(L)


def write_report(c: Campaign, out: Path, table, central: list[dict], info: dict, make_plots: bool = True) -> dict:
    """summary.json, report.md and plots/ (each written atomically; the plots folder swapped in whole)."""
    out = Path(out)
    table, refused = split_refused(table)
    summary = summarise(c, table)
    for s, r in refused_summary(c, refused).items():
        summary[s]["refused"] = r
    plots: dict = {}
    if make_plots:
        from mbd.app.campaign import plots as cplots
        tmp = temp_dir_beside(out / "plots")
        try:
            for sc in c.scenarios:
                plots[sc.name] = cplots.scenario_plots(c, sc, table, summary[sc.name], tmp)
            swap_in(tmp, out / "plots")
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    doc = {"campaign": c.name, "title": c.title, "key": info["key"], "draws": c.draws, "seed": c.seed,
           "sampling": c.sampling, "controllers": list(c.controllers),
           "scenarios": summary, "central": central,
           "run": {k: v for k, v in info.items() if k != "summary"}, "run_info": run_info()}
    write_json(out / "summary.json", doc)
    atomic_write_text(out / "report.md", markdown(c, summary, info, plots))
    doc["markdown_brief"] = brief(c, summary)
    return doc
