"""Measure how a large campaign streams: seconds to its first written batch and the client's memory.

    .venv/bin/python tests/measure_campaign_stream.py [DRAWS ...] [--seconds S]

For each number of draws (default 1000 and 100000) it starts `mbd campaign default --draws N` into a
temporary folder, samples the client's resident memory (VmRSS) every second, notes when the first batch
file appears in rows/, stops the run with Ctrl-C after S seconds (default 90) and prints one JSON line per
run. A measurement, not a test (its wall times depend on the machine's load); the changelog quotes it.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _rss_mb(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            return next(int(line.split()[1]) // 1024 for line in f if line.startswith("VmRSS"))
    except (OSError, StopIteration):
        return None


def measure(draws: int, seconds: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "campaign"
        p = subprocess.Popen([sys.executable, "-m", "mbd", "campaign", "default", "--draws", str(draws),
                              "--out", str(out), "--no-plots"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
        t0, first, rss = time.perf_counter(), None, []
        while time.perf_counter() - t0 < seconds and p.poll() is None:
            mb = _rss_mb(p.pid)
            if mb is not None:
                rss.append((round(time.perf_counter() - t0), mb))
            rows = out / "rows"
            if first is None and rows.is_dir() and any(f.suffix == ".parquet" for f in rows.iterdir()):
                first = round(time.perf_counter() - t0, 1)
            time.sleep(1.0)
        batches = sum(1 for f in (out / "rows").iterdir() if f.suffix == ".parquet") if (out / "rows").is_dir() else 0
        p.send_signal(signal.SIGINT)
        try:
            p.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            p.kill()
            p.communicate()
    flying = [mb for t, mb in rss if t >= 30] or [mb for _, mb in rss]
    return {"draws": draws, "seconds": seconds, "first_batch_s": first, "batches_written": batches,
            "exit_code": p.returncode, "client_rss_mb_max": max(mb for _, mb in rss),
            "client_rss_mb_from_30_s": [min(flying), max(flying)], "load_average": [round(x, 1) for x in os.getloadavg()]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("draws", nargs="*", type=int, default=[1000, 100000])
    ap.add_argument("--seconds", type=float, default=90.0)
    args = ap.parse_args()
    for n in args.draws:
        print(json.dumps(measure(n, args.seconds)), flush=True)


if __name__ == "__main__":
    main()
