"""Parameter files (TOML): one table per parameter with value, unit and source.

    [m]
    value = 0.752
    unit = "kg"
    source = "paper Table 1"

Loading checks every entry against the block's parameter table: known name,
finite number, inside the allowed range, the declared unit, a source line.
"""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Sequence

from mbd.blocks import ModelError, Param
from mbd.fsutil import atomic_write_text

ENTRY_KEYS = {"value", "unit", "source"}


def read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ModelError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{path}: not valid TOML: {exc}") from None


def load_params(path: Path, table: Sequence[Param], *, require_all: bool = True) -> dict[str, float]:
    """Values of ``table`` read from ``path``; raises ModelError naming the key."""
    path = Path(path)
    data = read_toml(path)
    by_name = {p.name: p for p in table}
    out: dict[str, float] = {}
    for key, entry in data.items():
        if key not in by_name:
            raise ModelError(f"{path}: unknown parameter '{key}' (allowed: {', '.join(by_name)})")
        prm = by_name[key]
        if not isinstance(entry, dict):
            raise ModelError(f"{path}: '{key}' must be a table with keys value, unit, source")
        extra = set(entry) - ENTRY_KEYS
        if extra:
            raise ModelError(f"{path}: '{key}' has unknown key(s) {sorted(extra)} (allowed: value, unit, source)")
        if "value" not in entry:
            raise ModelError(f"{path}: '{key}' has no value (allowed: {prm.lo} .. {prm.hi} {prm.unit})")
        if entry.get("unit") != prm.unit:
            raise ModelError(f"{path}: '{key}' has unit {entry.get('unit')!r}; expected '{prm.unit}'")
        if not str(entry.get("source", "")).strip():
            raise ModelError(f"{path}: '{key}' needs a one-line source or reason")
        if isinstance(entry["value"], bool):
            raise ModelError(f"{path}: '{key}' = {entry['value']!r} is not a number")
        out[key] = prm.check(entry["value"], str(path))
    if require_all:
        missing = [p.name for p in table if p.name not in out and p.default is None]
        if missing:
            raise ModelError(f"{path}: missing parameter(s) {missing}")
    return out


def write_params(path: Path, table: Sequence[Param], values: dict[str, float], sources: dict[str, str],
                 header: str = "") -> None:
    """Write a parameter file atomically (temp file, then rename)."""
    lines = [f"# {h}" if h else "#" for h in header.splitlines()] if header else []
    for prm in table:
        if prm.name not in values:
            continue
        v = prm.check(values[prm.name], str(path))
        lines += ["", f"[{prm.name}]", f"value = {v!r}", f'unit = "{prm.unit}"',
                  f'source = "{sources.get(prm.name, "")}"']
    text = "\n".join(lines).lstrip("\n") + "\n"
    atomic_write_text(Path(path), text)
