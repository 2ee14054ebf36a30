"""What the commands share: argument types, the controller and scenario lists, the exit code of a run."""
from __future__ import annotations

import argparse
import math
import sys

from mbd.core.errors import ModelError, shown
from mbd.models.controllers import CONTROLLERS, run_order

ALL = "all"


def registered() -> str:
    """The registered laws for a help text (the error, when the project's laws cannot be loaded)."""
    try:
        return ", ".join(CONTROLLERS)
    except ModelError as exc:
        return f"none: {shown(exc)}"


def add_controller(p, what: str = "fly") -> None:
    """``--controller`` of a command that flies or builds: a registered law, a comma list, or all."""
    p.add_argument("--controller", default=ALL, metavar="NAME[,NAME...]",
                   help=f"the laws to {what}: a comma list of registered laws ({registered()}) or {ALL} "
                        f"(default; the baseline first)")


def controllers(s: str) -> tuple[str, ...]:
    """``--controller``: a name, a comma list, or ``all`` (every registered law; ``both`` is the same);
    in run order: the project's baseline first, then registration order."""
    if s in (ALL, "both"):
        return run_order()
    names = [c.strip() for c in s.split(",")]
    for n in names:
        if n not in CONTROLLERS:
            raise ModelError(f"--controller {shown(n)!r}: allowed {', '.join(CONTROLLERS)} or {ALL}")
    return run_order(names)


def chosen(s: str) -> tuple[str, ...] | None:
    """``--controller`` of a command whose default covers every law in its own order: None for all."""
    return None if s in (ALL, "both") else controllers(s)


def scenario_names(text: str | None) -> tuple[str, ...] | None:
    """``--scenario``: none (the project's experiments), ``paper`` (the paper's experiments) or a comma list
    of names or .toml paths."""
    from mbd.sim.scenario import PAPER_EXPERIMENTS, experiments
    if text is None:
        return experiments()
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
