"""`mbd scenarios`: the scenario files and their titles."""
from __future__ import annotations


def add(sub):
    p = sub.add_parser("scenarios", help="list the scenario files")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.sim.scenario import list_scenarios, load_scenario
    for n in list_scenarios():
        print(f"{n:18s} {load_scenario(n).title}")
    return 0
