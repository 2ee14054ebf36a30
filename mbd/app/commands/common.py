"""What the commands share: argument types, the controller and scenario lists, the exit code of a run."""
from __future__ import annotations

import argparse
import math
import sys

from mbd.core.errors import ModelError
from mbd.models.controllers import CONTROLLERS


def controllers(s: str) -> tuple[str, ...]:
    """``--controller``: a name, a comma list, or ``both`` (every controller), PID first."""
    names = list(CONTROLLERS) if s == "both" else [c.strip() for c in s.split(",")]
    for n in names:
        if n not in CONTROLLERS:
            raise ModelError(f"--controller {n!r}: allowed {', '.join(CONTROLLERS)} or both")
    return tuple(sorted(names, key=lambda n: list(CONTROLLERS).index(n) * -1))  # pid first


def scenario_names(text: str) -> tuple[str, ...]:
    """``--scenario``: ``paper`` (the paper's experiments) or a comma list of names or .toml paths."""
    from mbd.sim.scenario import PAPER_EXPERIMENTS
    return PAPER_EXPERIMENTS if text == "paper" else tuple(text.split(","))


def int_in(lo: int, hi: int, why: str = ""):
    """An argparse type: an integer in lo .. hi (argparse turns the error into its usage error, exit 2)."""
    why = f" ({why})" if why else ""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer (allowed: {lo} .. {hi}{why})") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{v} is outside the allowed {lo} .. {hi}{why}")
        return v
    return parse


SEED = int_in(0, 2**32 - 1)
port = int_in(1, 65535)


def positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: allowed: a positive number")
    return v


def incomplete(doc: dict, out) -> int:
    """Exit code 1 with one line when a requested flight did not complete (went non-finite)."""
    bad = doc["meta"].get("non_finite") or []
    if not bad:
        return 0
    print(f"error: {len(bad)} flight(s) went non-finite: {', '.join(bad)} (results, flagged finite=false, "
          f"in {out})", file=sys.stderr)
    return 1


def with_tools(stage: str, run, *args, **kw) -> int:
    """Run a stage that needs the cross tools: a missing tool is one line naming it and its package, exit 2."""
    from mbd.codegen.firmware.toolchain import ToolMissing
    try:
        run(*args, **kw)
    except ToolMissing as e:
        print(f"{stage}: {e}", file=sys.stderr)
        return 2
    return 0
