"""The one error type for bad models and bad user input.

Raised with a one-line message that names the file, key or value and what is
allowed; the command line turns it into that line on stderr and exit code 2.
"""
from __future__ import annotations

import difflib


class ModelError(ValueError):
    """A model, a description or a user input is malformed (bad name, key, value, range)."""


def shown(text: str) -> str:
    """``text`` for a one-line message: as it is when printable, else with its escapes (a TOML key or a
    --set key may hold a newline)."""
    text = str(text)
    return text if text.isprintable() else repr(text)[1:-1]


def nearest(key: str, known, n: int = 3) -> list[str]:
    """Known keys closest to ``key``: those that end in ``.key`` first, then by spelling."""
    known = sorted(known)
    last = key.split(".")[-1]
    tail = [k for k in known if k.split(".")[-1] == last]
    close = difflib.get_close_matches(key, known, n=n, cutoff=0.6)
    prefix = [k for k in known if last and (last.startswith(k.split(".")[-1]) or k.split(".")[-1].startswith(last))]
    out = []
    for k in tail + close + prefix:
        if k not in out:
            out.append(k)
    return out[:n]


def unknown_key(what: str, key: str, known) -> ModelError:
    """``what: unknown key 'x' (nearest: a, b)`` with the closest known keys."""
    near = nearest(key, known)
    known = sorted(known)
    hint = f"nearest: {', '.join(near)}" if near else f"known: {', '.join(known[:30])}" + (" ..." if len(known) > 30 else "")
    return ModelError(f"{what}: unknown key '{shown(key)}' ({shown(hint)})")
