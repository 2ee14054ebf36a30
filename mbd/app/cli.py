"""Command line: `mbd <command>`, one module per command (mbd.app.commands) assembled here, and the one
way every command fails: bad input is one line and exit code 2, an interruption exit code 130.

Every command but `init` takes ``--project DIR`` (mbd.core.paths): it is read before the parser is made,
so that the help of ``--controller`` and ``--scenario`` lists that project's laws and scenarios; likewise
``--airframe NAME|FILE`` (mbd.models.airframe: a preset or an airframe file), which sets the motor count of
every model the command builds."""
from __future__ import annotations

import argparse
import signal
import sys

from mbd.app.commands import bench, campaign, codegen, cosim, cross, fmu, hil, init, pil, scenarios, sil, tune, view
from mbd.core import paths
from mbd.core.errors import ModelError, shown

COMMANDS = (init, sil, campaign, tune, bench, codegen, fmu, cosim, cross, pil, hil, scenarios, view)
AIRFRAME_HELP = ("the airframe: a preset name (quad_x, quad_plus, hexa_x, octo_x) or an airframe .toml file "
                 "(default: the vehicle file's airframe; docs/airframes.md)")
PROJECT_HELP = ("the project: a folder whose pyproject.toml has a [tool.mbd] table (default: the nearest one from "
                "the current folder up; without one, the current folder with the toolchain's defaults)")


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line on stderr, exit code 2, like every other bad input."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _terminate(signum, frame):
    # SIGTERM (what CI timeouts and `kill` send) unwinds like Ctrl-C, so that the temporary output is
    # removed at once (a SIGKILL's leftovers are removed by the next run)
    raise SystemExit(128 + signum)


def parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="mbd", description="Model-based design toolchain for multirotor control")
    sub = ap.add_subparsers(dest="cmd", required=True)
    for command in COMMANDS:
        p = command.add(sub)
        if command is not init:
            p.add_argument("--project", default=None, metavar="DIR", help=PROJECT_HELP)
            p.add_argument("--airframe", default=None, metavar="NAME|FILE", help=AIRFRAME_HELP)
    return ap


def _early(argv, option: str, apply) -> None:
    """``option VALUE`` (or ``option=VALUE``) of the command line, applied before the parser is made."""
    argv = list(argv)
    for i, a in enumerate(argv):
        if a == option and i + 1 < len(argv):
            apply(argv[i + 1])
        elif a.startswith(option + "="):
            apply(a.split("=", 1)[1])


def _project(argv) -> None:
    """``--project DIR``: the project of this process and of those it starts."""
    _early(argv, "--project", paths.set_project)


def _airframe(argv) -> None:
    """``--airframe NAME|FILE`` (or ``--set airframe=NAME|FILE``): the airframe of every model the command
    builds (after the project: a file is read relative to it); two different choices are refused."""
    from mbd.models import airframe
    specs: list[tuple[str, str]] = []
    _early(argv, "--airframe", lambda v: specs.append(("--airframe", v)))
    key = airframe.SET_KEY + "="
    for i, a in enumerate(argv):
        value = argv[i + 1] if a == "--set" and i + 1 < len(argv) else a[len("--set="):] if a.startswith("--set=") else ""
        if value.strip().startswith(key):
            specs.append((f"--set {key}", value.strip()[len(key):].strip()))
    chosen = [(how, v, airframe.load(v, how)) for how, v in specs]
    for how, v, af in chosen[1:]:
        if (af.name, af.rotors) != (chosen[0][2].name, chosen[0][2].rotors):
            raise ModelError(f"{how}{'' if how.endswith('=') else ' '}{shown(v)}: the airframe is also chosen by "
                             f"{chosen[0][0]}{'' if chosen[0][0].endswith('=') else ' '}{shown(chosen[0][1])}; give one")
    if chosen:
        airframe.select(chosen[0][1])


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        _project(argv)
        _airframe(argv)
    except ModelError as exc:
        print(f"error: {shown(exc)}", file=sys.stderr)
        return 2
    args = parser().parse_args(argv)
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminate)
    try:
        return args.run(args)
    except ModelError as exc:
        print(f"error: {shown(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        # the file system refused (full, read-only, unwritable --out ...): one line, the old output is kept
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {shown(where)}{shown(exc.strerror or exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
