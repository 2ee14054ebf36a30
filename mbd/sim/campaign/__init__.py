"""Robustness campaigns on the simulator's side: the file, the design, one draw's flights as rows.

- ``spec``: the campaign file's format and validation (``Campaign``, ``load_campaign``);
- ``dists``: one drawn quantity's distribution;
- ``design``: the sampling design and the noise seed of each draw;
- ``draws``: a draw's scenario and values;
- ``rows``: the flights of one draw as rows (``fly_draw``; ``draw_flights``: the same flights, to fly alone).

Everything here is a pure function of the campaign and the draw index. The worker side (batch job,
warm-up, fingerprint check, cache folder) and the Dask engine that distributes batches, stores rows
and writes the report live in mbd.app.campaign.
"""
from mbd.sim.campaign.design import design, draw_seed, drawn
from mbd.sim.campaign.rows import HIGHER_IS_BETTER, draw_flights, fly_draw
from mbd.sim.campaign.spec import Campaign, load_campaign, parse_campaign

__all__ = ["Campaign", "HIGHER_IS_BETTER", "design", "draw_flights", "draw_seed", "drawn", "fly_draw", "load_campaign",
           "parse_campaign"]
