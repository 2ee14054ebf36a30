"""`mbd bench`: the simulator's speed (medians over repeats), optionally beside an older revision."""
from __future__ import annotations

from mbd.app.commands.common import add_controller, controllers, int_in, scenario_names


def add(sub):
    p = sub.add_parser("bench", help="benchmark the simulator (medians over repeats)")
    p.add_argument("--repeats", type=int_in(1, 1000), default=5)
    p.add_argument("--scenario", default=None,
                   help="default: the project's experiments; 'paper', or a comma list of names or .toml paths")
    add_controller(p, "time")
    p.add_argument("--baseline", default=None, metavar="REV",
                   help="also time the same flights on git revision REV (checked out once into build/bench/), "
                        "one repeat here and one there in turn, and print the ratio")
    p.add_argument("--sil-only", action="store_true", help="skip the co-simulation and per-step figures")
    p.add_argument("--json", default=None, metavar="FILE",
                   help="where the figures go as JSON, with the date, machine and commit of the run (default: "
                        "the project's results/bench/bench.json; the docs' speed page is rendered from it)")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from pathlib import Path

    from mbd.app.bench import run_bench
    from mbd.app.writers.jsonio import write_json
    from mbd.app.writers.runinfo import run_info
    from mbd.core.paths import results_dir
    path = Path(args.json) if args.json else results_dir() / "bench" / "bench.json"
    doc = run_bench(scenario_names(args.scenario), args.repeats, baseline=args.baseline, extras=not args.sil_only,
                    controllers=controllers(args.controller))
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, {**doc, "run_info": run_info()})
    print(f"wrote {path}")
    return 0
