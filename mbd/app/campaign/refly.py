"""`mbd sil --campaign RESULTS --draw K --scenario S`: fly one draw of a campaign again, with full logs.

The draw is rebuilt from the campaign stored in RESULTS (its file content, design and noise seed),
flown through the same function as the campaign's batches, saved as NPZ time series and plots, and
compared column by column with the campaign's rows: identical, or the differences are listed (exit 1).
A campaign whose content, model or code changed since RESULTS was written cannot be re-flown (its key
differs) and is refused.
"""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import pyarrow.compute as pc
import pyarrow.parquet as pq

from mbd.app.campaign import store
from mbd.app.campaign.engine import read_campaign_json
from mbd.app.campaign.fingerprint import campaign_key, fingerprint
from mbd.app.writers.jsonio import dumps
from mbd.core.errors import ModelError
from mbd.core.fsutil import swap_in, temp_dir_beside
from mbd.sim.campaign import design, fly_draw, parse_campaign


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def stored_rows(results: Path, draw: int, scenario: str, batch: int) -> dict[str, dict]:
    d0 = draw // batch * batch
    rows_dir = Path(results) / store.ROWS
    files = [p for p in rows_dir.glob(f"batch-{d0:07d}-*.parquet")]
    if not files:
        raise ModelError(f"{results}: draw {draw} is not among the campaign's finished batches (run it first)")
    t = pq.read_table(files[0])
    t = t.filter(pc.and_(pc.equal(t["draw"], draw), pc.equal(t["scenario"], scenario)))
    return {r["controller"]: r for r in t.to_pylist()}


def run_refly(results: Path, draw: int, scenario: str, controllers=None, out: Path | None = None,
              make_plots: bool = True, echo=print, rerun: bool = False) -> int:
    results = Path(results)
    doc = read_campaign_json(results)
    c = parse_campaign(doc["data"], doc["file"])
    key = campaign_key(c, fingerprint(c))
    if key != doc["key"]:
        raise ModelError(f"{results}: written by campaign key {doc['key']}; the campaign, model or code now give "
                         f"{key}: run the campaign again before re-flying a draw")
    if not 0 <= draw < c.draws:
        raise ModelError(f"--draw {draw}: allowed 0 .. {c.draws - 1}")
    if scenario not in c.scenario_names:
        raise ModelError(f"--scenario {scenario}: not a scenario of campaign '{c.name}' "
                         f"(allowed: {', '.join(c.scenario_names)})")
    ctrls = [k for k in c.controllers if controllers is None or k in controllers]
    if not ctrls:
        raise ModelError(f"--controller: campaign '{c.name}' flies {', '.join(c.controllers)}")
    stored = stored_rows(results, draw, scenario, c.batch)
    rows, flown = fly_draw(c, draw, design(c)[draw], scenarios=[scenario], controllers=ctrls, keep=True)
    out = Path(out) if out else results / "refly" / f"draw{draw}_{scenario}"
    from mbd.app.writers.npz import write_npz
    tmp = temp_dir_beside(out)
    diffs: dict[str, list] = {}
    try:
        for row in rows:
            ctrl = row["controller"]
            ref = stored.get(ctrl)
            if ref is None:
                diffs[ctrl] = ["no stored row"]
                continue
            diffs[ctrl] = [f"{k}: stored {ref[k]!r}, re-flown {row.get(k)!r}" for k in ref
                           if not _same(ref[k], row.get(k))]
            if (scenario, ctrl) in flown:
                sc, res = flown[(scenario, ctrl)]
                write_npz(tmp / f"{scenario}_{ctrl}.npz", res)
        runs = {ctrl: flown[(scenario, ctrl)][1] for ctrl in ctrls if (scenario, ctrl) in flown}
        if make_plots and runs:
            from mbd.app.writers import plots
            sc = flown[(scenario, next(iter(runs)))][0]
            plots.experiment_figure(sc, runs, tmp / "plots" / f"{scenario}.png", attitude=True)
        if rerun and runs:
            from mbd.app.writers.rerun import write_scenario
            write_scenario(tmp / "rerun" / f"{scenario}.rrd", flown[(scenario, next(iter(runs)))][0], runs,
                           {r["controller"]: r for r in rows})
        (tmp / "rows.json").write_text(dumps({"draw": draw, "scenario": scenario, "rows": rows,
                                              "stored": stored, "differences": diffs}))
        swap_in(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    bad = {k: v for k, v in diffs.items() if v}
    for row in rows:
        ctrl = row["controller"]
        fl = "FAILED" if row["failed"] else "flew"
        echo(f"  draw {draw} {scenario} {ctrl}: {fl}; " + ("identical to the campaign's row "
             f"({len(stored.get(ctrl, {}))} columns)" if not diffs.get(ctrl) else
             f"{len(diffs[ctrl])} column(s) differ from the campaign's row: " + "; ".join(diffs[ctrl][:5])))
    echo(f"wrote {out}/*.npz, rows.json" + (", plots/" if make_plots else "")
         + (f", rerun/{scenario}.rrd (mbd view {out})" if rerun else ""))
    return 1 if bad else 0
