"""JSON output of results: numpy scalars as numbers, non-finite values as null, written atomically."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mbd.core.fsutil import atomic_write_text


def jsonable(v):
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return None if not np.isfinite(v) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def dumps(doc) -> str:
    return json.dumps(jsonable(doc), indent=1, sort_keys=True) + "\n"


def write_json(path: Path, doc) -> None:
    atomic_write_text(Path(path), dumps(doc))
