"""The worker side of a campaign: what runs on a Dask worker (batch job, warm-up, fingerprint check,
cache folder). The engine (engine.py) submits ``run_batch`` tasks and ``warm_up`` calls.
"""
from __future__ import annotations

import json
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from mbd.app.campaign.fingerprint import fingerprint
from mbd.core.errors import ModelError
from mbd.core.paths import cache_dir
from mbd.sim.campaign import Campaign, fly_draw
from mbd.sim.flights import simulator
from mbd.sim.rollout import CASADI
from mbd.sim.values import flight_values


@dataclass
class BatchJob:
    """What one task flies: a range of draws of a campaign, with their design rows."""

    campaign: Campaign
    d0: int
    d1: int
    u: np.ndarray                   # (d1 - d0, dims)
    fingerprint: dict               # what the client computed: the worker checks it flies the same


_CHECKED: set = set()


def ensure_cache() -> None:
    """A worker whose build cache cannot be written (a read-only install on a cluster node) compiles
    into a private temporary folder instead: once per node and user, reused by later workers."""
    d = cache_dir()
    try:
        d.mkdir(parents=True, exist_ok=True)
        if os.access(d, os.W_OK):
            return
    except OSError:
        pass
    os.environ["MBD_CACHE_DIR"] = str(Path(tempfile.gettempdir()) / f"mbd-cache-{os.getuid()}")


def compile_models(c: Campaign) -> None:
    """The compiled simulator of every scenario and controller in this process (one per switch set;
    loaded from the build cache when it is there)."""
    for sc in c.scenarios:
        for ctrl in c.controllers:
            simulator(c.plant, ctrl, CASADI, flight_values(c.values[ctrl], sc))


def check_fingerprint(c: Campaign, expected: Mapping) -> None:
    """Refuse to fly when this process would fly other models or run other code than the client."""
    token = json.dumps(expected, sort_keys=True)
    if token in _CHECKED:
        return
    ensure_cache()
    got = fingerprint(c)
    if got != dict(expected):
        diff = [k for k in expected["models"] if got["models"].get(k) != expected["models"][k]]
        what = (f"models {', '.join(diff)}" if diff else "generated models (generated/description.json)"
                if got["description"] != expected["description"] else
                "code (simulator, laws, framework) or library versions")
        raise ModelError(f"campaign '{c.name}': this worker would fly other {what} than the client "
                         f"(install the same version of the toolchain on every worker)")
    _CHECKED.add(token)


def run_batch(job: BatchJob) -> dict:
    """Fly draws ``d0 .. d1 - 1``: every scenario with every controller. Runs on a worker."""
    t0 = time.perf_counter()
    check_fingerprint(job.campaign, job.fingerprint)
    rows = []
    for i, d in enumerate(range(job.d0, job.d1)):
        rows.extend(fly_draw(job.campaign, d, job.u[i]))
    return {"d0": job.d0, "d1": job.d1, "rows": rows, "seconds": time.perf_counter() - t0, "pid": os.getpid()}


def warm_up(c: Campaign, expected: Mapping) -> int:
    """Check the fingerprint and compile (or load from the cache) every model of the campaign in this process."""
    check_fingerprint(c, expected)
    compile_models(c)
    return os.getpid()


def dask_setup(worker) -> None:
    """Preload of the LocalCluster's workers (engine.dask_client): Ctrl-C is the client's to handle (it
    cancels the tasks and closes the cluster); a worker that took the terminal's SIGINT itself printed an
    asyncio CancelledError traceback."""
    import signal
    import threading
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
