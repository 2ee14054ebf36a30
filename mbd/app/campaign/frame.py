"""The rows of one scenario of a campaign as columns per controller, aligned by draw (for the report
and the plots)."""
from __future__ import annotations

import numpy as np

from mbd.sim.campaign import HIGHER_IS_BETTER


def worst_filled(values, higher_better: bool) -> np.ndarray:
    """Floats with a missing value (None or NaN) as the worst possible one (-inf or inf)."""
    x = np.array([np.nan if v is None else v for v in values], dtype=float)
    x[np.isnan(x)] = -np.inf if higher_better else np.inf
    return x


class Frame:
    """The rows of one scenario as numpy columns, per controller, aligned by draw."""

    def __init__(self, table, scenario: str, controllers):
        import pyarrow.compute as pc
        t = table.filter(pc.equal(table["scenario"], scenario))
        self.cols = {}
        self.draws = None
        for ctrl in controllers:
            tc = t.filter(pc.equal(t["controller"], ctrl))
            d = np.asarray(tc["draw"].to_pylist())
            order = np.argsort(d, kind="stable")
            if self.draws is None:
                self.draws = d[order]
            elif not np.array_equal(self.draws, d[order]):
                raise ValueError(f"{scenario}: the controllers' draws differ")
            lists = {name: tc[name].to_pylist() for name in tc.column_names}
            self.cols[ctrl] = {name: [v[int(i)] for i in order] for name, v in lists.items()}
        self.n = 0 if self.draws is None else len(self.draws)

    def metric(self, ctrl: str, name: str) -> np.ndarray:
        return worst_filled(self.cols[ctrl][name], name in HIGHER_IS_BETTER)

    def values(self, ctrl: str, name: str) -> np.ndarray:
        """A column as floats (missing: NaN; names: their index in sorted order)."""
        col = self.cols[ctrl][name]
        if any(isinstance(v, str) for v in col):
            names = sorted({v for v in col if v is not None})
            return np.array([np.nan if v is None else names.index(v) for v in col], dtype=float)
        return np.array([np.nan if v is None else v for v in col], dtype=float)

    def flag(self, ctrl: str, name: str) -> np.ndarray:
        return np.array([bool(v) for v in self.cols[ctrl][name]])

    def feasible(self) -> tuple[np.ndarray, np.ndarray]:
        """(feasible, infeasible) draws: the truth vehicle can or cannot fly the scenario
        (mbd/sim/feasibility.py); a draw without a verdict (a scenario that could not be drawn) is neither."""
        cols = [self.cols[ctrl]["feasible"] for ctrl in self.cols]
        return (np.logical_and.reduce([np.array([v is True for v in col], dtype=bool) for col in cols]),
                np.logical_and.reduce([np.array([v is False for v in col], dtype=bool) for col in cols]))
