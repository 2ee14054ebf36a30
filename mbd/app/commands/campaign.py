"""`mbd campaign`: a robustness campaign on Dask (or, with --bench, its flights per second)."""
from __future__ import annotations

from pathlib import Path

from mbd.app.commands.common import controllers
from mbd.core.errors import ModelError


def add(sub):
    p = sub.add_parser("campaign", help="robustness campaign: Monte Carlo over model mismatch, wind, payload "
                                        "and faults, on Dask",
                       description="Fly every draw of a campaign file with every controller it names "
                                   "in every scenario, on a Dask LocalCluster (one worker process per core) or "
                                   "an existing cluster; rows as Parquet (resumed when run again), "
                                   "summary.json, report.md and plots.")
    p.add_argument("file", nargs="?", default="default",
                   help="campaign name (the project's campaigns folder, then the built-in ones: default) or a "
                        ".toml path")
    p.add_argument("--out", default=None, help="output folder (default results/campaign/<name>; with --bench, the folder of bench_<name>.json, default results/campaign)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                   help="run on an existing Dask cluster (dask-jobqueue, Kubernetes, SSH ...) instead of a "
                        "LocalCluster")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--draws", type=int, default=None, help="override the campaign's number of draws")
    p.add_argument("--controller", default=None, metavar="NAME[,NAME...]",
                   help="override the campaign's laws: a comma list of registered laws or all (default: the "
                        "file's controllers, else every registered law)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--bench", action="store_true",
                   help="measure flights per second with 1 and with 2 workers on the campaign (default: its "
                        "first 128 draws) instead of running it")
    p.add_argument("--repeats", type=int, default=3, help="--bench: measurements per worker count (default 3)")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    if args.workers is not None and args.workers < 1:
        raise ModelError(f"--workers {args.workers}: allowed 1 or more")
    if args.bench:
        from mbd.app.campaign.bench import run_campaign_bench
        run_campaign_bench(args.file, repeats=args.repeats, draws=args.draws,
                           out=Path(args.out) if args.out else None)
    else:
        from mbd.app.campaign import run_campaign
        run_campaign(args.file, Path(args.out) if args.out else None, args.scheduler, args.workers,
                     args.draws, make_plots=not args.no_plots,
                     controllers=controllers(args.controller) if args.controller else None)
    return 0
