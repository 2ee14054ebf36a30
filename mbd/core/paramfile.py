"""Parameter files (TOML): one table per parameter with value, unit and source.

    [m]                      # a file of one table (the vehicle): plain names
    value = 0.752
    unit = "kg"
    source = "paper Table 1"

    [fpid_tde.m_bar]         # a file of several blocks (gains): qualified block.param
    value = 0.762
    unit = "kg"
    source = "make tune (...)"

Loading checks every entry against the parameter table it is read for: known
key (an unknown one is named with the nearest known keys), a number inside the
range (a switch: one of its names or its integer), the declared unit, a source.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from mbd.core.errors import ModelError, shown, unknown_key
from mbd.core.fsutil import atomic_write_text
from mbd.core.inputfile import read_toml
from mbd.core.params import Param

ENTRY_KEYS = {"value", "unit", "source"}


def _entries(data: dict, path: Path, prefix: str = ""):
    """(qualified key, entry table) for every parameter entry; nested tables are block names."""
    for key, val in data.items():
        qkey = f"{prefix}{key}"
        if not isinstance(val, dict):
            raise ModelError(f"{path}: '{shown(qkey)}' must be a table with keys value, unit, source")
        if set(val) & ENTRY_KEYS:
            yield qkey, val
        else:
            yield from _entries(val, path, qkey + ".")


def load_params(path: Path, table: Mapping[str, Param], *, require_all: bool = True,
                skip: tuple[str, ...] = ()) -> dict[str, float]:
    """Values for the keys of ``table`` (key -> Param) read from ``path``; ModelError naming the key.
    ``skip``: top-level keys that are no parameter (the vehicle file's ``airframe``)."""
    path = Path(path)
    out: dict[str, float] = {}
    data = {k: v for k, v in read_toml(path).items() if k not in skip}
    for key, entry in _entries(data, path):
        if key not in table:
            raise unknown_key(str(path), key, table)
        prm = table[key]
        extra = set(entry) - ENTRY_KEYS
        if extra:
            raise ModelError(f"{path}: '{key}' has unknown key(s) {sorted(extra)} (allowed: value, unit, source)")
        if "value" not in entry:
            raise ModelError(f"{path}: '{key}' has no value (allowed: {prm.allowed})")
        if entry.get("unit") != prm.unit:
            raise ModelError(f"{path}: '{key}' has unit {entry.get('unit')!r}; expected '{prm.unit}'")
        if not str(entry.get("source", "")).strip():
            raise ModelError(f"{path}: '{key}' needs a one-line source or reason")
        out[key] = float(prm.parse(entry["value"], str(path)))
    if require_all:
        missing = [k for k, p in table.items() if k not in out and p.default is None]
        if missing:
            raise ModelError(f"{path}: missing parameter(s) {', '.join(missing)}")
    return out


def _toml_value(p: Param, v: float) -> str:
    return f'"{p.choice(v)}"' if p.kind == "switch" else repr(float(v))


def write_params(path: Path, table: Mapping[str, Param], values: Mapping[str, float], sources: Mapping[str, str],
                 header: str = "") -> None:
    """Write a parameter file atomically (temp file, then rename), keys in table order."""
    lines = [f"# {h}" if h else "#" for h in header.splitlines()] if header else []
    for key, prm in table.items():
        if key not in values:
            continue
        v = prm.check(values[key], str(path))
        source = sources.get(key, "").replace('"', "'")
        lines += ["", f"[{key}]", f"value = {_toml_value(prm, v)}", f'unit = "{prm.unit}"', f'source = "{source}"']
    text = "\n".join(lines).lstrip("\n") + "\n"
    atomic_write_text(Path(path), text)
