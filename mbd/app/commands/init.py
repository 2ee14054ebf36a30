"""`mbd init DIR`: write a small working project (its [tool.mbd] table, vehicle, scenario, campaign, example law)."""
from __future__ import annotations

from pathlib import Path


def add(sub):
    p = sub.add_parser("init", help="write a new project into DIR (a new or empty folder)",
                       description="Write a small working project: pyproject.toml with its [tool.mbd] table, a "
                                   "vehicle file, a scenario, a campaign and an example law with its gains file. "
                                   "Every other command runs in it (or with --project DIR).")
    p.add_argument("dir", metavar="DIR", help="the project's folder (new, or empty)")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.app.init import run_init
    run_init(Path(args.dir))
    return 0
