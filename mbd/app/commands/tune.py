"""`mbd tune`: every registered law (or those of --controller) tuned with the same optimiser and budget."""
from __future__ import annotations

from mbd.app.commands.common import SEED, add_controller, controllers, int_in


def add(sub):
    p = sub.add_parser("tune", help="tune the laws with the same optimiser and budget; rewrites their gains files")
    add_controller(p, "tune")
    p.add_argument("--evals", type=int_in(2, 10**6, "the start and at least one candidate"),
                   default=None, help="evaluations per controller (default: the committed budget)")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--dry-run", action="store_true", help="do not write the gains files")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.app.tune import run_tune
    run_tune(controllers(args.controller), args.evals, args.seed, write=not args.dry_run)
    return 0
