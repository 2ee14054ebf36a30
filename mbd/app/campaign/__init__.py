"""Robustness campaigns (`mbd campaign`): Monte Carlo over model mismatch, wind, payload and faults.

- ``engine``: the Dask run (LocalCluster or ``--scheduler``), resume, progress;
- ``worker``: what runs on a worker (batch job, warm-up, fingerprint check, cache folder);
- ``fingerprint``: what the rows depend on besides the campaign (the description's models, the code);
- ``store``: the rows as a Parquet dataset, one file per batch, written atomically;
- ``report``: summary.json and report.md (Wilson intervals, quantiles, paired sign tests, sensitivities);
- ``plots``: CDFs, sensitivity scatter, failure map;
- ``refly``: one draw flown again with full logs (`mbd sil --campaign RESULTS --draw K --scenario S`);
- ``bench``: flights per second with 1 and 2 workers (`mbd campaign --bench`).

The campaign file, its design and the flights of a draw as rows are in mbd.sim.campaign.
"""
from mbd.app.campaign.engine import run_campaign
from mbd.app.campaign.store import read_rows

__all__ = ["run_campaign", "read_rows"]
