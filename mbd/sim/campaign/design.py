"""The sampling design of a campaign and the seed of each draw: pure functions of the master seed.

The design (the uniform quantiles of every draw, one column per drawn quantity) is sampled once
(``random``: one stream per draw; ``lhs`` / ``sobol``: scipy.stats.qmc, scrambled); the noise seed of
draw ``d`` comes from the master seed and ``d`` only, so rows do not depend on which process flies
them or when.
"""
from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from mbd.sim.campaign.spec import Campaign


def _stream(seed: int, *key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))


def design(c: Campaign) -> np.ndarray:
    """(draws, dims) uniform quantiles in [0, 1): the whole design, sampled once from the master seed."""
    k = len(c.dims)
    if k == 0:
        return np.zeros((c.draws, 0))
    if c.sampling == "random":
        return np.array([_stream(c.seed, 1, d).random(k) for d in range(c.draws)])
    from scipy.stats import qmc
    rng = _stream(c.seed, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # Sobol's balance warning for N not a power of two
        eng = qmc.Sobol(k, scramble=True, rng=rng) if c.sampling == "sobol" else qmc.LatinHypercube(k, rng=rng)
        return np.asarray(eng.random(c.draws), dtype=np.float64)


def draw_seed(c: Campaign, d: int) -> int:
    """The noise seed of draw ``d`` (every controller and scenario of the draw flies it)."""
    return int(np.random.SeedSequence(c.seed, spawn_key=(0, d)).generate_state(1, np.uint32)[0])


def drawn(c: Campaign, u: np.ndarray) -> dict[str, Any]:
    """The drawn number (a factor for relative keys) or name of every vary key for one design row."""
    q = dict(zip(c.dims, (float(x) for x in u)))
    out = {}
    for k, d in c.dists.items():
        if d.kind == "same_as":
            out[k] = c.dists[d.same_as].value(q[d.same_as])
        else:
            out[k] = d.value(q.get(k, 0.0))
    return out
