"""The log of one flight: time, named signals with units, the final state."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class SimResult:
    t: np.ndarray                  # log times [s]
    log: np.ndarray                # (n_samples, n_signals)
    names: tuple[str, ...]
    units: tuple[str, ...]
    final_state: np.ndarray        # frame state after the last whole frame of the input (NaN where unknown)
    run_s: float                   # wall time of the rollout calls
    meta: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.log[:, self.names.index(name)]

    def has(self, name: str) -> bool:
        return name in self.names
