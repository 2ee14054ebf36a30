"""`make sil`'s figures are the pinned ones, exactly (tests/pinned/sil_figures.json; `make pin` regenerates
them deliberately when a law, the gains or the plant change: see tests/pin_sil.py)."""
from __future__ import annotations

import json

from pin_sil import PINNED, canonical, figures

from mbd.app.writers.report import markdown_table, sweep_table
from mbd.models.controllers import baseline, run_order


def test_make_sil_gives_exactly_the_pinned_figures(sil_paper):
    out, _ = sil_paper
    got = figures(json.loads((out / "summary.json").read_text()))
    want = json.loads(PINNED.read_text())
    moved = sorted(f"{scen}/{ctrl}" for scen, by in want["experiments"].items() for ctrl in by
                   if canonical(by[ctrl]) != canonical(got["experiments"].get(scen, {}).get(ctrl, {})))
    assert canonical(got) == canonical(want), (f"figures of {moved or 'the table'} differ from {PINNED.name}; if a "
                                               f"change of the law, gains or plant is meant, run `make pin` and "
                                               f"commit the new figures with it")


def test_the_table_written_is_the_pinned_table(sil_paper):
    out, _ = sil_paper
    want = json.loads(PINNED.read_text())
    md = (out / "table.md").read_text()
    # the pinned file's keys are sorted: the laws' order and the baseline come from the registry
    assert markdown_table(want["table"], run_order(), baseline()) in md
    assert sweep_table(want["experiments"], run_order()) in md
