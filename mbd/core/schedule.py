"""The multirate schedule: which block runs on which tick. Stated here once.

Every block period is a whole number of controller ticks; the major frame is
the least common multiple of the block periods (40 ticks of 0.5 ms for 2.5 ms
and 4 ms). Within a tick the blocks that are due run in their given order
(position before attitude). The simulator's composition, the code-generation
description, the generated C, the FMUs and the target programs all read this
object (or its serialised form in ``generated/description.json``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import reduce

from mbd.core.errors import ModelError


@dataclass(frozen=True)
class Schedule:
    tick_s: float
    blocks: tuple[str, ...]       # run order within a tick
    every: tuple[int, ...]        # period of each block in ticks
    frame_ticks: int              # least common multiple of ``every``

    def every_of(self, block: str) -> int:
        return self.every[self.blocks.index(block)]

    def period_s(self, block: str) -> float:
        return self.every_of(block) * self.tick_s

    def due(self, tick: int) -> tuple[str, ...]:
        """Blocks that run on ``tick`` (counted from 0 in the frame, or from the start)."""
        return tuple(b for b, n in zip(self.blocks, self.every) if tick % n == 0)

    @property
    def fastest(self) -> str:
        return self.blocks[self.every.index(min(self.every))]

    @property
    def slowest(self) -> str:
        return self.blocks[self.every.index(max(self.every))]

    def to_dict(self) -> dict:
        return {"tick_s": self.tick_s, "blocks": list(self.blocks), "every": list(self.every),
                "frame_ticks": self.frame_ticks}

    @staticmethod
    def from_dict(d: dict) -> "Schedule":
        return Schedule(float(d["tick_s"]), tuple(d["blocks"]), tuple(int(n) for n in d["every"]),
                        int(d["frame_ticks"]))


def ticks_of(period_s: float, tick_s: float, name: str) -> int:
    n = round(period_s / tick_s)
    if n < 1 or abs(n * tick_s - period_s) > 1e-12:
        raise ModelError(f"block '{name}': period {period_s} s is not a whole number of {tick_s} s ticks")
    return n


def schedule(blocks, tick_s: float) -> Schedule:
    """The schedule of discrete ``blocks`` (objects with ``name`` and ``period_s``) at ``tick_s``."""
    every = tuple(ticks_of(b.period_s, tick_s, b.name) for b in blocks)
    frame = reduce(lambda a, b: a * b // math.gcd(a, b), every, 1)
    return Schedule(float(tick_s), tuple(b.name for b in blocks), every, frame)
