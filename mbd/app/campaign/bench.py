"""`mbd campaign --bench`: flights per second of the same campaign with 1 and with 2 workers, beside the
same flights flown alone in this process.

Each campaign measurement starts a LocalCluster of n single-threaded worker processes, compiles or loads
the models on every worker first (not timed), then times the flights of every batch of the campaign,
written to a temporary folder as in a real run. In each repeat the same flights are also flown alone,
one after the other in this process: through the rollout only (what `make bench` times: the inputs made
before the clock starts) and end to end as a worker flies them (inputs, rollout, metrics, rows: no
Dask), and their inputs alone are made once more. The per-core rate of the campaign is its flights per
worker CPU second; set against the flights alone per CPU second it is the share the campaign keeps, and
the differences say where the rest goes (inputs, metrics and rows, the engine). Repeats alternate; the
figures are medians with their spread (the machine may be shared; CPU seconds move less than wall time).
"""
from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

from mbd.app.campaign import store
from mbd.app.campaign.engine import central_rows, dask_client, fly_batches
from mbd.app.campaign.fingerprint import campaign_key, fingerprint
from mbd.app.campaign.worker import warm_up
from mbd.app.writers.jsonio import write_json
from mbd.app.writers.runinfo import run_info
from mbd.core.errors import ModelError
from mbd.core.paths import results_dir
from mbd.sim.campaign import design, draw_flights, fly_draw, load_campaign

BENCH_DRAWS = 128


def _cpu_s() -> float:
    """CPU seconds of this process (user + system)."""
    import resource
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _campaign_once(c, n: int, fp, key, u, schema) -> dict:
    """One timed campaign on a fresh LocalCluster of ``n`` workers (models loaded before the clock)."""
    with tempfile.TemporaryDirectory() as tmp:
        rows_dir = store.prepare(Path(tmp) / "bench", key, echo=lambda *_: None)
        with dask_client(None, n, echo=lambda *_: None) as client:
            client.run(warm_up, c, fp)
            load = os.getloadavg()[0]
            cpu0, me0 = client.run(_cpu_s), _cpu_s()
            t0 = time.perf_counter()
            flights = fly_batches(client, c, fp, key, u, schema, rows_dir, c.batches())
            dt = time.perf_counter() - t0
            cpu1, me1 = client.run(_cpu_s), _cpu_s()
    cpu = sum(cpu1[w] - cpu0[w] for w in cpu1 if w in cpu0)
    return {"flights": flights, "wall_s": dt, "cpu_s": cpu, "client_cpu_s": me1 - me0, "load": load}


def _alone(c, u) -> dict:
    """The campaign's flights flown alone in this thread: CPU and wall seconds of the rollout calls only,
    of the whole draws end to end (fly_draw: inputs, rollout, metrics, rows), and of the inputs alone."""
    out = {"flights": 0, "rollout_cpu_s": 0.0, "rollout_wall_s": 0.0}
    for d in range(c.draws):
        for _, _, run in draw_flights(c, d, u[d]):
            exo = run.exo()                                    # made before the clock, as in make bench
            c0, w0 = time.thread_time(), time.perf_counter()
            run.sim.run(exo, run.params, run.x0)
            out["rollout_cpu_s"] += time.thread_time() - c0
            out["rollout_wall_s"] += time.perf_counter() - w0
            out["flights"] += 1
    c0, w0 = time.thread_time(), time.perf_counter()
    for d in range(c.draws):
        fly_draw(c, d, u[d])
    out["end_to_end_cpu_s"], out["end_to_end_wall_s"] = time.thread_time() - c0, time.perf_counter() - w0
    c0 = time.thread_time()
    for d in range(c.draws):                       # the inputs as fly_draw makes them: once per scenario
        seen = set()
        for sc, _, run in draw_flights(c, d, u[d]):
            if sc not in seen:
                seen.add(sc)
                for _ in run.signals.chunks(run.chunk_ticks):
                    pass
    out["inputs_cpu_s"] = time.thread_time() - c0
    return out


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
    runs: dict[int, list[dict]] = {n: [] for n in workers}
    alone: list[dict] = []
    echo(f"campaign bench '{c.name}': {c.draws} draws x {len(c.scenarios)} scenarios x {len(c.controllers)} "
         f"controllers = {c.draws * len(c.scenarios) * len(c.controllers)} flights per measurement, "
         f"{len(c.batches())} batches; workers {', '.join(map(str, workers))}; {repeats} repeats; "
         f"{os.cpu_count()} cores; the same flights alone in this process in each repeat")
    for r in range(repeats):
        a = _alone(c, u)
        alone.append(a)
        echo(f"  repeat {r + 1}: alone: {a['flights'] / a['rollout_cpu_s']:6.1f} flights per CPU second in the "
             f"rollout only, {a['flights'] / a['end_to_end_cpu_s']:6.1f} end to end (inputs "
             f"{100 * a['inputs_cpu_s'] / a['end_to_end_cpu_s']:.0f} %, rollout "
             f"{100 * a['rollout_cpu_s'] / a['end_to_end_cpu_s']:.0f} % of it)")
        for n in workers:
            m = _campaign_once(c, n, fp, key, u, schema)
            runs[n].append(m)
            f, dt, cpu = m["flights"], m["wall_s"], m["cpu_s"]
            echo(f"  repeat {r + 1}: {n} worker(s): {f} flights in {dt:6.2f} s = {f / dt:6.1f} flights/s; "
                 f"{f / cpu:5.1f} flights per worker CPU second, workers busy {100 * cpu / (n * dt):3.0f} % of "
                 f"their wall time, client {100 * m['client_cpu_s'] / dt:3.0f} % of a core; load average before "
                 f"{m['load']:.1f}")
    doc = _figures(c, workers, repeats, runs, alone)
    echo("")
    _summary(doc, workers, echo)
    path = (Path(out) if out else results_dir("campaign")) / f"bench_{c.name}.json"
    write_json(path, doc)
    echo(f"wrote {path}")
    return doc


def _figures(c, workers, repeats, runs, alone) -> dict:
    rates = {n: [m["flights"] / m["wall_s"] for m in runs[n]] for n in workers}
    per_cpu = {n: [m["flights"] / m["cpu_s"] for m in runs[n]] for n in workers}
    med = {n: statistics.median(v) for n, v in rates.items()}
    single = {"rollout_flights_per_cpu_s": [a["flights"] / a["rollout_cpu_s"] for a in alone],
              "rollout_flights_per_s": [a["flights"] / a["rollout_wall_s"] for a in alone],
              "end_to_end_flights_per_cpu_s": [a["flights"] / a["end_to_end_cpu_s"] for a in alone],
              "end_to_end_flights_per_s": [a["flights"] / a["end_to_end_wall_s"] for a in alone],
              "inputs_share_of_end_to_end": [a["inputs_cpu_s"] / a["end_to_end_cpu_s"] for a in alone],
              "rollout_share_of_end_to_end": [a["rollout_cpu_s"] / a["end_to_end_cpu_s"] for a in alone]}
    per_core = statistics.median(v for n in workers for v in per_cpu[n])
    doc = {"campaign": c.name, "draws": c.draws, "flights": c.draws * len(c.scenarios) * len(c.controllers),
           "cores": os.cpu_count(), "repeats": repeats, "flights_per_s": {str(n): v for n, v in rates.items()},
           "median_flights_per_s": {str(n): v for n, v in med.items()},
           "worker_cpu_share": {str(n): [m["cpu_s"] / (n * m["wall_s"]) for m in runs[n]] for n in workers},
           "load_average_before": [runs[n][r]["load"] for r in range(repeats) for n in workers],
           "flights_per_worker_cpu_s": {str(n): v for n, v in per_cpu.items()},
           "single_flight": single, "median_flights_per_worker_cpu_s": per_core,
           "per_core_share_of_rollout": per_core / statistics.median(single["rollout_flights_per_cpu_s"]),
           "per_core_share_of_end_to_end": per_core / statistics.median(single["end_to_end_flights_per_cpu_s"]),
           "date": time.strftime("%Y-%m-%d %H:%M"), "run_info": run_info()}
    if len(workers) > 1:
        base = workers[0]
        for n in workers[1:]:
            doc[f"speedup_{n}_vs_{base}"] = med[n] / med[base]
            doc[f"speedup_best_{n}_vs_{base}"] = max(rates[n]) / max(rates[base])
    return doc


def _summary(doc: dict, workers, echo) -> None:
    rates, per_cpu, single = doc["flights_per_s"], doc["flights_per_worker_cpu_s"], doc["single_flight"]
    for n in workers:
        v = rates[str(n)]
        echo(f"  {n} worker(s): median {statistics.median(v):6.1f} flights/s (spread {min(v):.1f} .. {max(v):.1f}); "
             f"median {statistics.median(per_cpu[str(n)]):.1f} flights per worker CPU second")
    ro, e2e = (statistics.median(single[k]) for k in ("rollout_flights_per_cpu_s", "end_to_end_flights_per_cpu_s"))
    echo(f"  alone: median {ro:.1f} flights per CPU second in the rollout only (as make bench), {e2e:.1f} end to "
         f"end (inputs {100 * statistics.median(single['inputs_share_of_end_to_end']):.0f} %, rollout "
         f"{100 * statistics.median(single['rollout_share_of_end_to_end']):.0f} % of that)")
    echo(f"  per core the campaign keeps {100 * doc['per_core_share_of_rollout']:.0f} % of the rollout-only rate "
         f"and {100 * doc['per_core_share_of_end_to_end']:.0f} % of the end-to-end rate of the flights alone "
         f"(median {doc['median_flights_per_worker_cpu_s']:.1f} flights per worker CPU second)")
    if len(workers) > 1:
        base = workers[0]
        for n in workers[1:]:
            sh = doc["worker_cpu_share"]
            echo(f"  {n} workers / {base}: {doc[f'speedup_{n}_vs_{base}']:.2f}x (medians), "
                 f"{doc[f'speedup_best_{n}_vs_{base}']:.2f}x (best of each); workers busy "
                 f"{100 * statistics.median(sh[str(n)]):.0f} % vs {100 * statistics.median(sh[str(base)]):.0f} % of "
                 f"their wall time (less: the cores were shared)")
