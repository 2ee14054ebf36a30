"""The rows of a campaign: a Parquet dataset, one file per finished batch, written atomically.

    <out>/rows/_campaign.json          the key of the campaign whose rows these are
    <out>/rows/batch-0000000-0000008.parquet   draws 0 .. 7, every scenario and controller

``pyarrow.parquet.read_table(<out>/rows)`` reads them (names starting with ``_``
or ``.`` are not data). A file is complete or absent: written to a hidden
temporary file beside it, then renamed. Each file carries the campaign key in
its metadata; resuming skips the batches whose file exists with the current
key. When a campaign's content (or the model, or the code) changes, the key
changes: the old outputs move to ``<out>/stale/<old key>/`` and come back if
that content is run again, so rows of different content never mix.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import uuid
from pathlib import Path
from typing import Iterable

import pyarrow as pa
import pyarrow.parquet as pq

from mbd.core.errors import ModelError
from mbd.core.fsutil import atomic_write_text

ROWS, STALE, MANIFEST = "rows", "stale", "_campaign.json"
KEEP = {STALE, "refly"}          # not moved aside when the key changes
HEAD = ("draw", "scenario", "controller", "seed")
FLAGS = ("failed", "fail_nonfinite", "fail_ground", "fail_track", "fail_recovery", "error")
_NAME = re.compile(r"^batch-(\d{7})-(\d{7})\.parquet$")
META_KEY = b"mbd.campaign_key"


def batch_name(d0: int, d1: int) -> str:
    return f"batch-{d0:07d}-{d1:07d}.parquet"


def schema_of(rows: Iterable[dict], drawn_keys: Iterable[str]) -> pa.Schema:
    """Column types from example rows: bool, string or float64 (draw and seed int64); fixed order:
    the row's identity, the drawn values, the mismatch ratios, the failure flags, the metrics."""
    rows = list(rows)
    seen: dict[str, set] = {}
    for r in rows:
        for k, v in r.items():
            seen.setdefault(k, set())
            if v is not None:
                seen[k].add(type(v))
    drawn = [k for k in sorted(set(drawn_keys) | {k for k in seen if "." in k and not k.startswith("mismatch.")})]
    mism = sorted(k for k in seen if k.startswith("mismatch."))
    metrics = sorted(k for k in seen if k not in HEAD and k not in FLAGS and "." not in k)

    def typ(k):
        if k in ("draw", "seed"):
            return pa.int64()
        t = seen.get(k, set())
        if t and t <= {bool}:
            return pa.bool_()
        if t & {str}:
            return pa.string()
        return pa.float64()
    names = list(HEAD) + drawn + mism + list(FLAGS) + metrics
    return pa.schema([pa.field(k, pa.string() if k in ("scenario", "controller", "error") else typ(k))
                      for k in names])


def prepare(out: Path, key: str) -> Path:
    """The rows folder of campaign ``key`` under ``out``; other content's outputs moved aside."""
    out = Path(out)
    rows = out / ROWS
    man = rows / MANIFEST
    old = json.loads(man.read_text())["key"] if man.exists() else None
    if old is None and out.exists() and any(not p.name.startswith(".") for p in out.iterdir()) \
            and not (out / "campaign.json").exists():
        raise ModelError(f"{out}: exists and holds no campaign (choose another --out)")
    if old != key and out.exists():
        movable = [p for p in out.iterdir() if p.name not in KEEP and not p.name.startswith(".")]
        if movable:
            dest = out / STALE / (old or f"unknown-{uuid.uuid4().hex[:8]}")
            dest.mkdir(parents=True, exist_ok=True)
            for p in movable:
                target = dest / p.name
                if target.is_dir():
                    shutil.rmtree(target)
                elif target.exists():
                    target.unlink()
                os.replace(p, target)
        back = out / STALE / key                          # this content ran before: its outputs come back
        if back.is_dir():
            for p in list(back.iterdir()):
                os.replace(p, out / p.name)
            back.rmdir()
    rows.mkdir(parents=True, exist_ok=True)
    if not man.exists():
        atomic_write_text(man, json.dumps({"key": key}) + "\n")
    for tmp in rows.glob(".*.tmp"):                       # an interrupted write of a batch
        tmp.unlink(missing_ok=True)
    return rows


def done_batches(rows: Path, key: str) -> set[tuple[int, int]]:
    """Draw ranges whose file exists and carries ``key``."""
    out = set()
    for p in Path(rows).iterdir():
        m = _NAME.match(p.name)
        if not m:
            continue
        try:
            meta = pq.read_schema(p).metadata or {}
        except (pa.ArrowInvalid, OSError):
            p.unlink(missing_ok=True)    # not a complete Parquet file: fly it again
            continue
        if meta.get(META_KEY) == key.encode():
            out.add((int(m.group(1)), int(m.group(2))))
    return out


def write_batch(rows_dir: Path, key: str, schema: pa.Schema, d0: int, d1: int, rows: list[dict]) -> Path:
    """One batch's rows as one Parquet file, atomically (temporary file + rename)."""
    names = set(schema.names)
    for r in rows:
        extra = set(r) - names
        if extra:
            raise ModelError(f"campaign rows: unexpected column(s) {sorted(extra)} (draw {r.get('draw')}, "
                             f"{r.get('scenario')}, {r.get('controller')}): the metrics changed during the run")
    rows = sorted(rows, key=lambda r: (r["draw"], r["scenario"], r["controller"]))
    table = pa.Table.from_pylist(rows, schema=schema.with_metadata({META_KEY: key.encode()}))
    path = Path(rows_dir) / batch_name(d0, d1)
    fd, tmp = tempfile.mkstemp(dir=rows_dir, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        pq.write_table(table, tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)          # mkstemp makes it private; rows are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_rows(out: Path) -> pa.Table:
    """Every row of the campaign in ``out``, sorted by (draw, scenario, controller)."""
    rows = Path(out) / ROWS
    if not (rows / MANIFEST).exists():
        raise ModelError(f"{out}: no campaign rows here (run `mbd campaign` first)")
    key = json.loads((rows / MANIFEST).read_text())["key"]
    files = sorted(p for p in rows.iterdir() if _NAME.match(p.name))
    if not files:
        return pa.table({})
    tables = []
    for p in files:
        t = pq.read_table(p)
        if (t.schema.metadata or {}).get(META_KEY) != key.encode():
            raise ModelError(f"{p}: rows of another campaign content (key) in {rows}")
        tables.append(t.replace_schema_metadata(None))
    t = pa.concat_tables(tables)
    return t.sort_by([("draw", "ascending"), ("scenario", "ascending"), ("controller", "ascending")])
