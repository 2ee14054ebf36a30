"""`mbd campaign FILE`: the draws of a campaign flown on Dask, rows stored, the report written.

By default a ``LocalCluster`` with one single-threaded worker process per core;
``scheduler="tcp://HOST:8786"`` runs the same campaign on an existing Dask
cluster (dask-jobqueue, Kubernetes, SSH ...). The client validates the
campaign, samples the whole design once, compiles the models, takes the
fingerprint of what rows depend on (fingerprint.py) and flies the central draw
to learn the row layout; each task (worker.py) flies one batch of draws (every
scenario with every controller) through the compiled rollout and returns its rows; the client writes each finished batch
as one Parquet file, atomically. Rows depend only on the campaign and the draw
index, so the number of workers and the order tasks finish in change nothing.
A worker that dies loses its task to another worker (Dask reschedules it);
the client writes each batch once. Ctrl-C cancels the tasks and keeps every
finished batch: the next run resumes.
"""
from __future__ import annotations

import logging
import math
import os
import sys
import time
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Callable

import numpy as np

from mbd.app.campaign import store
from mbd.app.campaign.fingerprint import campaign_key, fingerprint
from mbd.app.campaign.worker import BatchJob, compile_models, run_batch, warm_up
from mbd.app.writers.jsonio import write_json
from mbd.core.errors import ModelError
from mbd.core import paths
from mbd.core.inputfile import read_json
from mbd.core.paths import results_dir
from mbd.sim.campaign import Campaign, design, fly_draw, load_campaign



class Progress:
    """A one-line progress bar (flights, flights/s, ETA) on a terminal; a line every few seconds otherwise."""

    def __init__(self, total: int, done: int, stream=None, every_s: float = 10.0):
        self.total, self.done, self.start_done = total, done, done
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.t0 = time.perf_counter()
        self.every_s, self.last = every_s, 0.0

    def rate(self) -> float:
        dt = time.perf_counter() - self.t0
        return (self.done - self.start_done) / dt if dt > 0 else 0.0

    def update(self, n: int) -> None:
        self.done += n
        now = time.perf_counter()
        if not self.tty and now - self.last < self.every_s and self.done < self.total:
            return
        self.last = now
        r = self.rate()
        eta = (self.total - self.done) / r if r > 0 else float("inf")
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        eta_s = f"{eta:5.0f} s" if math.isfinite(eta) else "    ? s"
        line = f"  [{bar}] {self.done}/{self.total} flights  {r:6.1f} flights/s  ETA {eta_s}"
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        if self.tty and self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def _dashboard(client) -> str | None:
    import importlib.util
    if importlib.util.find_spec("bokeh") is None:      # the dashboard's pages need bokeh
        return None
    try:
        if "dashboard" in client.scheduler_info().get("services", {}):
            return client.dashboard_link
    except Exception:          # the address is a courtesy, never a failure
        return None
    return None


SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")      # where a scheduler of another process can listen
CONNECT_TIMEOUT_S = 20.0


def check_scheduler(address: str) -> str:
    """``--scheduler`` as Dask takes it (``HOST:PORT`` is ``tcp://HOST:PORT``); a malformed address is one
    line before anything runs."""
    from distributed.comm.addressing import parse_host_port
    text = str(address).strip()
    allowed = f"allowed: SCHEME://HOST:PORT with SCHEME {' | '.join(SCHEMES)}, e.g. tcp://head-node:8786"
    scheme, sep, loc = text.partition("://")
    if not sep:
        scheme, loc = "tcp", text
    if scheme == "inproc":
        raise ModelError(f"--scheduler {text}: an inproc:// address names a scheduler inside this very process "
                         f"({allowed})")
    if scheme not in SCHEMES:
        raise ModelError(f"--scheduler {text}: unknown scheme '{scheme}' ({allowed})")
    try:
        host, port = parse_host_port(loc)
    except (ValueError, TypeError) as exc:
        raise ModelError(f"--scheduler {text}: not an address ({exc}; {allowed})") from None
    if not host or not isinstance(port, int) or not 0 < port < 65536:
        raise ModelError(f"--scheduler {text}: needs a host and a port 1 .. 65535 ({allowed})")
    return f"{scheme}://{loc}"


def connect(address: str, echo=print):
    """A client of the Dask scheduler at ``address`` (checked by check_scheduler); one line when it cannot
    be reached or refuses us."""
    from dask.distributed import Client
    try:
        client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")
    except Exception as exc:      # OSError, TimeoutError, TLS configuration (TypeError), a refused handshake ...
        msg = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise ModelError(f"--scheduler {address}: no Dask scheduler answers ({msg})") from None
    n = len(client.scheduler_info().get("workers", {}))
    echo(f"  Dask cluster at {address}: {n} worker(s)")
    return client


PROFILE_ENV = "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED"   # set (True) to keep the dashboard's profile


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, echo=print):
    """A Dask client: of the cluster at ``scheduler``, or of a new LocalCluster of ``workers``
    single-threaded worker processes (default: one per core)."""
    from dask.distributed import Client, LocalCluster
    cluster = None
    if scheduler:
        client = connect(check_scheduler(scheduler), echo)
    else:
        import dask
        n = workers or os.cpu_count() or 1
        # Dask sets MALLOC_TRIM_THRESHOLD_ in its workers, which makes glibc map and unmap every large
        # array afresh (about a fifth of a flight's time in page faults): keep freed memory instead.
        env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
        env.update(MALLOC_TRIM_THRESHOLD_=str(1 << 28), MALLOC_MMAP_THRESHOLD_=str(1 << 25))
        if paths.project().file is not None:      # the workers fly the laws of this run's project
            env[paths.ENV] = str(paths.root())
        # the workers leave Ctrl-C to the client (worker.dask_setup): no traceback of theirs on the terminal
        preload = list(dask.config.get("distributed.worker.preload", [])) + ["mbd.app.campaign.worker"]
        conf = {"distributed.nanny.pre-spawn-environ": env, "distributed.worker.preload": preload}
        # Dask's statistical profiler samples every worker's stacks 100 times a second: 0.6 ms of worker CPU
        # per flight (half of what a worker spends beside its tasks, measured); off unless asked for
        if PROFILE_ENV not in os.environ:
            conf["distributed.worker.profile.enabled"] = False
        with dask.config.set(conf):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                   silence_logs=logging.ERROR)
        client = Client(cluster)
        echo(f"  Dask LocalCluster: {n} single-threaded worker process(es)")
    link = _dashboard(client)
    echo(f"  Dask dashboard: {link}" if link else "  (Dask dashboard: not available; `pip install bokeh` enables it)")
    try:
        yield client
    finally:
        quiet_close(client, cluster)


def quiet_close(client, cluster=None) -> None:
    """Close the client (and our cluster) without the tracebacks of tasks cancelled on the way out."""
    log = logging.getLogger("distributed")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        client.close()
        if cluster is not None:
            cluster.close()
    finally:
        log.setLevel(level)


def central_rows(c: Campaign) -> list[dict]:
    """The central draw (every quantile 0.5) flown in the client: it checks that the campaign flies
    and gives the layout of the rows. An error here stops the campaign before any output."""
    rows = fly_draw(c, 0, np.full(len(c.dims), 0.5))
    for r in rows:
        r["draw"] = -1                 # not a draw of the design
        if r["error"]:
            raise ModelError(f"{c.where}: the central draw fails in {r['scenario']} with {r['controller']}: "
                             f"{r['error']}")
    names = {k for r in rows for k in r}
    for s, ms in c.report_metrics.items():
        for m in ms:
            if m not in names or "." in m:
                known = sorted(k for r in rows if r["scenario"] == s for k in r if "." not in k)
                raise ModelError(f"{c.where}: report.metrics.{s}: unknown metric '{m}' (known: {', '.join(known)})")
    return rows


WINDOW_PER_WORKER = 3          # batches in flight per worker: one flying, the next ones queued on it


def fly_batches(client, c: Campaign, fp: dict, key: str, u: np.ndarray, schema, rows_dir: Path,
                todo: list[tuple[int, int]], progress: Progress | None = None,
                on_batch: Callable[[dict], None] | None = None, resubmits: int = 3,
                per_worker: int = WINDOW_PER_WORKER, written: set | None = None) -> int:
    """Fly the batches of ``todo``, a few per worker in flight at a time (the client holds a bounded
    window of tasks, not the whole campaign); write each result as it arrives. Returns the flights written.

    A batch whose result is lost before the client fetched it (its worker died just after finishing) is
    submitted again, up to ``resubmits`` times; every batch is written once (and added to ``written``)."""
    from concurrent.futures import CancelledError

    from dask.distributed import as_completed
    token = os.urandom(3).hex()
    tries: dict[tuple[int, int], int] = {}
    waiting = iter(todo)
    futures: dict = {}                 # in flight: future -> batch
    ac = as_completed()

    def submit(batch):
        d0, d1 = batch
        n = tries[batch] = tries.get(batch, -1) + 1
        fut = client.submit(run_batch, BatchJob(c, d0, d1, u[d0:d1], fp), pure=False,
                            key=f"mbd-campaign-{key[:8]}-{d0:07d}-{d1:07d}-{token}-{n}")
        futures[fut] = batch
        ac.add(fut)

    def top_up():
        window = per_worker * max(1, len(client.scheduler_info().get("workers", {})))
        while len(futures) < window:
            batch = next(waiting, None)
            if batch is None:
                return
            submit(batch)

    flights = 0
    try:
        top_up()
        for fut in ac:
            batch = futures.pop(fut)
            try:
                res = fut.result()
            except (ModelError, KeyboardInterrupt):
                raise
            except CancelledError as exc:     # the result was lost with its worker: fly the batch again
                if tries[batch] >= resubmits:
                    raise ModelError(f"Dask task {fut.key}: lost {tries[batch] + 1} times ({exc})") from None
                submit(batch)
                continue
            except Exception as exc:   # on the cluster: a worker that cannot import us, died too often ...
                msg = " ".join(str(exc).split())[:300]
                raise ModelError(f"Dask task {fut.key} failed: {type(exc).__name__}: {msg}") from None
            store.write_batch(rows_dir, key, schema, res["d0"], res["d1"], res["rows"])
            tries.pop(batch, None)
            if written is not None:
                written.add(batch)
            fut.release()
            flights += len(res["rows"])
            if progress:
                progress.update(len(res["rows"]))
            if on_batch:
                on_batch(res)
            top_up()
    except BaseException:
        client.cancel(list(futures))
        raise
    return flights


def prepare_models(c: Campaign):
    """Compile, hash, sample and probe (nothing written): fingerprint, key, design, central rows, schema,
    compile seconds."""
    t0 = time.perf_counter()
    compile_models(c)
    compile_s = time.perf_counter() - t0
    fp = fingerprint(c)
    key = campaign_key(c, fp)
    u = design(c)
    central = central_rows(c)
    return fp, key, u, central, store.schema_of(central, c.dists), compile_s


def write_manifest(c: Campaign, out: Path, key: str, fp: dict, schema, central, echo=print) -> Path:
    """The campaign folder for ``key`` (stale outputs moved aside, see store.prepare) and its campaign.json."""
    rows_dir = store.prepare(out, key, echo)
    write_json(out / "campaign.json", {"key": key, "name": c.name, "title": c.title, "file": c.where,
                                       "data": c.raw, "content": c.content(), "fingerprint": fp,
                                       "columns": schema.names, "central": central})
    return rows_dir


def run_campaign(name_or_path=None, out: Path | None = None, scheduler: str | None = None,
                 workers: int | None = None, draws: int | None = None, echo=print, make_report: bool = True,
                 make_plots: bool = True, on_batch=None, campaign: Campaign | None = None,
                 warn=store.warn, controllers=None) -> dict:
    """Fly a campaign (resuming what is done) and write its report; returns the run's facts.

    Every check comes before the first write: the campaign, the output folder, the scheduler's address
    and (with ``scheduler``) the connection to it."""
    t_start = time.perf_counter()
    c = campaign or load_campaign(name_or_path, draws, controllers)
    out = store.check_out(Path(out) if out else results_dir("campaign", c.name))
    with ExitStack() as stack:
        client = stack.enter_context(dask_client(scheduler, None, echo)) if scheduler else None
        fp, key, u, central, schema, compile_s = prepare_models(c)
        rows_dir = write_manifest(c, out, key, fp, schema, central, echo)
        batches = c.batches()
        per_draw = len(c.scenarios) * len(c.controllers)
        done = store.done_batches(rows_dir, key, per_draw, schema, warn)
        todo = [b for b in batches if b not in done]
        total = c.draws * per_draw
        echo(f"campaign '{c.name}' ({key}): {c.draws} draws x {len(c.scenarios)} scenarios x "
             f"{len(c.controllers)} controllers = {total} flights, {len(batches)} batches of {c.batch} draws; "
             f"{len(batches) - len(todo)} batches done before")
        echo(f"  {c.sampling} design over {len(c.dims)} drawn quantities; models compiled (or loaded) and hashed "
             f"in {compile_s:.1f} s; the central draw flies; {time.perf_counter() - t_start:.1f} s so far")
        flown, fly_s = 0, 0.0
        if todo:
            if client is None:
                client = stack.enter_context(dask_client(None, workers, echo))
            prog = Progress(total, sum(b[1] - b[0] for b in done) * per_draw)
            t0 = time.perf_counter()
            written: set = set()
            try:
                flown = fly_batches(client, c, fp, key, u, schema, rows_dir, todo, prog, on_batch,
                                    written=written)
            except KeyboardInterrupt:
                echo(f"\ninterrupted: {len(done) + len(written)} of {len(batches)} batches are written in "
                     f"{rows_dir}; run the same campaign again to resume")
                raise
            fly_s = time.perf_counter() - t0
    info = {"key": key, "out": str(out), "flights": total, "flown": flown, "fly_s": fly_s,
            "compile_s": compile_s, "batches": len(batches), "resumed_batches": len(batches) - len(todo)}
    if make_report:
        from mbd.app.campaign.report import write_report
        t_rep = time.perf_counter()
        table = store.read_rows(out)
        if table.num_rows != total:
            raise ModelError(f"{rows_dir}: {table.num_rows} rows, expected {total}")
        info["wall_s"] = time.perf_counter() - t_start
        summary = write_report(c, out, table, central, info, make_plots=make_plots)
        info["summary"] = summary
        info["report_s"] = time.perf_counter() - t_rep
        echo(summary["markdown_brief"])
    info["wall_s"] = time.perf_counter() - t_start
    rate = f" ({flown / fly_s:.1f} flights/s)" if fly_s > 0 else ""
    rep = f", report and plots {info['report_s']:.1f} s" if "report_s" in info else ""
    echo(f"\n{flown} flights flown in {fly_s:.1f} s{rate}{rep}; {info['wall_s']:.1f} s in all; "
         f"wrote {out}/rows/*.parquet" + (", summary.json, report.md" if make_report else "")
         + (", plots/*.png" if make_report and make_plots else ""))
    return info


def read_campaign_json(out: Path) -> dict:
    path = Path(out) / "campaign.json"
    if not path.exists():
        raise ModelError(f"{out}: not a campaign result folder (no campaign.json)")
    doc = read_json(path, what="a campaign result's campaign.json")
    for k in ("key", "data", "file"):
        if k not in doc:
            raise ModelError(f"{path}: damaged: no '{k}' in it (expected a campaign result's campaign.json)")
    return doc


__all__ = ["run_campaign", "dask_client", "check_scheduler", "fly_batches", "prepare_models", "Progress",
           "read_campaign_json",
           "warm_up"]
