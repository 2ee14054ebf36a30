"""`mbd campaign --bench`: flights per second of the same campaign with 1 and with 2 workers.

Each measurement starts a LocalCluster of n single-threaded worker processes, compiles or loads the
models on every worker first (not timed), then times the flights of every batch of the campaign,
written to a temporary folder as in a real run. Repeats alternate the worker counts; the figures
are medians with their spread (the machine may be shared).
"""
from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

from mbd.app.campaign import store
from mbd.app.campaign.engine import central_rows, dask_client, fly_batches
from mbd.core.paths import results_dir
from mbd.app.campaign.fingerprint import campaign_key, fingerprint
from mbd.app.campaign.worker import warm_up
from mbd.app.writers.jsonio import write_json
from mbd.app.writers.runinfo import run_info
from mbd.core.errors import ModelError
from mbd.sim.campaign import design, load_campaign

BENCH_DRAWS = 128


def _cpu_s() -> float:
    """CPU seconds of this process (user + system)."""
    import resource
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run_campaign_bench(name_or_path="default", workers=(1, 2), repeats: int = 3, draws: int | None = None,
                       out: Path | None = None, echo=print) -> dict:
    if repeats < 1:
        raise ModelError(f"--repeats {repeats}: allowed 1 or more")
    c0 = load_campaign(name_or_path)
    c = load_campaign(name_or_path, draws or min(BENCH_DRAWS, c0.draws))
    fp = fingerprint(c)
    key = campaign_key(c, fp)
    u = design(c)
    schema = store.schema_of(central_rows(c), c.dists)
    rates: dict[int, list[float]] = {n: [] for n in workers}
    shares: dict[int, list[float]] = {n: [] for n in workers}
    per_cpu: dict[int, list[float]] = {n: [] for n in workers}
    loads: list[float] = []
    echo(f"campaign bench '{c.name}': {c.draws} draws x {len(c.scenarios)} scenarios x {len(c.controllers)} "
         f"controllers = {c.draws * len(c.scenarios) * len(c.controllers)} flights per measurement, "
         f"{len(c.batches())} batches; workers {', '.join(map(str, workers))}; {repeats} repeats; "
         f"{os.cpu_count()} cores")
    for r in range(repeats):
        for n in workers:
            with tempfile.TemporaryDirectory() as tmp:
                rows_dir = store.prepare(Path(tmp) / "bench", key)
                with dask_client(None, n, echo=lambda *_: None) as client:
                    client.run(warm_up, c, fp)
                    load = os.getloadavg()[0]
                    cpu0, me0 = client.run(_cpu_s), _cpu_s()
                    t0 = time.perf_counter()
                    flights = fly_batches(client, c, fp, key, u, schema, rows_dir, c.batches())
                    dt = time.perf_counter() - t0
                    cpu1, me1 = client.run(_cpu_s), _cpu_s()
            cpu = sum(cpu1[w] - cpu0[w] for w in cpu1 if w in cpu0)
            share = cpu / (n * dt)
            rates[n].append(flights / dt)
            shares[n].append(share)
            per_cpu[n].append(flights / cpu)
            loads.append(load)
            echo(f"  repeat {r + 1}: {n} worker(s): {flights} flights in {dt:6.2f} s = {flights / dt:6.1f} flights/s; "
                 f"{flights / cpu:5.1f} flights per worker CPU second, workers busy {100 * share:3.0f} % of their "
                 f"wall time, client {100 * (me1 - me0) / dt:3.0f} % of a core; load average before {load:.1f}")
    med = {n: statistics.median(v) for n, v in rates.items()}
    doc = {"campaign": c.name, "draws": c.draws, "flights": c.draws * len(c.scenarios) * len(c.controllers),
           "cores": os.cpu_count(), "repeats": repeats, "flights_per_s": {str(n): v for n, v in rates.items()},
           "median_flights_per_s": {str(n): v for n, v in med.items()},
           "worker_cpu_share": {str(n): v for n, v in shares.items()}, "load_average_before": loads,
           "flights_per_worker_cpu_s": {str(n): v for n, v in per_cpu.items()},
           "date": time.strftime("%Y-%m-%d %H:%M"), "run_info": run_info()}
    echo("")
    for n in workers:
        echo(f"  {n} worker(s): median {med[n]:6.1f} flights/s (spread {min(rates[n]):.1f} .. {max(rates[n]):.1f}); "
             f"median {statistics.median(per_cpu[n]):.1f} flights per worker CPU second")
    if len(workers) > 1:
        base = workers[0]
        for n in workers[1:]:
            doc[f"speedup_{n}_vs_{base}"] = med[n] / med[base]
            doc[f"speedup_best_{n}_vs_{base}"] = max(rates[n]) / max(rates[base])
            echo(f"  {n} workers / {base}: {med[n] / med[base]:.2f}x (medians), {max(rates[n]) / max(rates[base]):.2f}x "
                 f"(best of each); workers busy {100 * statistics.median(shares[n]):.0f} % vs "
                 f"{100 * statistics.median(shares[base]):.0f} % of their wall time (less: the cores were shared)")
    path = (Path(out) if out else results_dir("campaign")) / f"bench_{c.name}.json"
    write_json(path, doc)
    echo(f"wrote {path}")
    return doc
