"""The command-line reference: every command of ``mbd`` and every option, read from the parser itself
(mbd.app.cli.parser), so that a new option appears here when the reference is regenerated."""
from __future__ import annotations

import argparse

from mbd.app.docs.md import GENERATED, code, table


def _help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    if not action.help or action.help == argparse.SUPPRESS:
        return ""
    return parser._get_formatter()._expand_help(action)     # %(default)s and the like, as --help shows them


def _name(action: argparse.Action) -> str:
    if action.option_strings:
        names = ", ".join(action.option_strings)
        if action.nargs == 0:
            return code(names)
        metavar = action.metavar or action.dest.upper()
        return code(f"{names} {metavar}")
    return code(action.metavar or action.dest)


def _default(action: argparse.Action) -> str:
    if action.nargs == 0 or action.default in (None, argparse.SUPPRESS) or action.required:
        return ""
    return code(action.default)


def _choices(action: argparse.Action) -> str:
    return ", ".join(f"`{c}`" for c in action.choices) if action.choices else ""


def _rows(parser: argparse.ArgumentParser) -> list[list]:
    return [[_name(a), _default(a), _choices(a), _help(parser, a)] for a in parser._actions
            if not isinstance(a, argparse._HelpAction)]


def page() -> str:
    from mbd.app.cli import parser as make_parser
    top = make_parser()
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    helps = {c.dest: c.help for c in sub._choices_actions}
    out = [GENERATED, "", "# Command-line reference", "",
           "Every command of `mbd` (`.venv/bin/mbd` in this repository; on PATH when the toolchain is installed) "
           "and every option, read from its parser. Bad input is one line and exit code 2; an interruption "
           "exits 130. The make targets call these commands (`make help`).", "",
           table(["command", "what"], [[f"[`mbd {name}`](#mbd-{name})", helps.get(name, "")]
                                       for name in sub.choices])]
    for name, p in sub.choices.items():
        usage = " ".join(p.format_usage().split())
        out += ["", f"## mbd {name}", "", p.description or helps.get(name, ""), "", f"Usage: `{usage[7:]}`", "",
                table(["option", "default", "choices", "what"], _rows(p))]
    return "\n".join(out) + "\n"
