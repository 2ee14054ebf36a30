"""The rows of a campaign: a Parquet dataset, one file per finished batch, written atomically.

    <out>/rows/_campaign.json          the key of the campaign whose rows these are
    <out>/rows/batch-0000000-0000008.parquet   draws 0 .. 7, every scenario and controller

``pyarrow.parquet.read_table(<out>/rows)`` reads them (names starting with ``_``
or ``.`` are not data). A file is complete or absent: written to a hidden
temporary file beside it, then renamed. Each file carries the campaign key in
its metadata; resuming skips the batches whose file exists with the current
key. When a campaign's content (or the model, or the code) changes, the key
changes: the old outputs move to ``<out>/stale/<old key>/`` and come back if
that content is run again, so rows of different content never mix. Only this tool's own outputs move
(``OWN``); the folder itself follows the rules of every output folder (mbd.core.fsutil: a new or empty
folder, or one holding the ``campaign`` marker). A resumed campaign reads every batch file whole, its pages
checked against their checksums; a damaged one is flown again, with a warning naming it.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import sys
import tempfile
import uuid
from pathlib import Path
from typing import Iterable

import pyarrow as pa
import pyarrow.parquet as pq

from mbd.core import fsutil
from mbd.core.errors import ModelError
from mbd.core.inputfile import read_json

ROWS, STALE, MANIFEST = "rows", "stale", "_campaign.json"
# this tool's own outputs in a campaign folder: moved to stale/<key>/ when the content changes (refly/ and
# stale/ stay; anything else in the folder is not ours and is never moved)
OWN = frozenset({"campaign.json", "summary.json", "report.md", ROWS, "plots"})
KIND_OF_OUTPUT = "campaign"
CAMPAIGN_NOTE = ("A campaign adds its rows here run after run; a campaign of other content moves this tool's "
                 "outputs to stale/<key>/. Do not keep your own files here.")
HEAD = ("draw", "scenario", "controller", "seed")
FLAGS = ("failed", "fail_nonfinite", "fail_ground", "fail_track", "fail_recovery", "error")
KIND = ("refused",)             # a drawn set-up the simulator refuses: not flown, not a failure
_NAME = re.compile(r"^batch-(\d{7})-(\d{7})\.parquet$")
META_KEY = b"mbd.campaign_key"
META_DIGEST = b"mbd.rows_sha256"    # of the rows' values as written: what a resumed run reads must be them


def rows_digest(table: pa.Table) -> bytes:
    """sha256 of a table's columns and values (exact: floats by their shortest round-trip text)."""
    import hashlib
    h = hashlib.sha256()
    for name in table.column_names:
        h.update(json.dumps([name, table[name].to_pylist()], default=repr).encode())
    return h.hexdigest().encode()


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
    metrics = sorted(k for k in seen if k not in HEAD and k not in FLAGS and k not in KIND and "." not in k)

    def typ(k):
        if k in ("draw", "seed"):
            return pa.int64()
        t = seen.get(k, set())
        if t and t <= {bool}:
            return pa.bool_()
        if t & {str}:
            return pa.string()
        return pa.float64()
    names = list(HEAD) + drawn + mism + list(FLAGS) + list(KIND) + metrics
    return pa.schema([pa.field(k, pa.string() if k in ("scenario", "controller", "error") else typ(k))
                      for k in names])


def _manifest_key(man: Path) -> str | None:
    """The key in ``rows/_campaign.json`` (None when there is none); a damaged manifest is one line."""
    if not os.path.lexists(man):
        return None
    key = read_json(man, what='{"key": "<campaign key>"}').get("key")
    if not isinstance(key, str) or not key:
        raise ModelError(f"{man}: damaged: no campaign key in it (expected {{\"key\": \"<campaign key>\"}})")
    return key


def check_out(out: Path) -> Path:
    """``out`` as an absolute path if a campaign may write there (a new or empty folder, or one holding the
    campaign marker), before anything is written; else the one-line ModelError of every output folder."""
    return fsutil.check_out(Path(out), KIND_OF_OUTPUT)


def prepare(out: Path, key: str, echo=print) -> Path:
    """The rows folder of campaign ``key`` under ``out`` (checked by ``check_out``): the folder and its marker
    made when new; when another content's outputs are there, this tool's own (OWN) moved to
    ``stale/<their key>/`` and, if this content ran before, its outputs brought back. Files of anyone else
    are never moved. What moved is said."""
    out = check_out(out)
    rows = out / ROWS
    man = rows / MANIFEST
    old = _manifest_key(man)
    if not out.exists() or fsutil.marker_kind(out) is None:
        try:
            out.mkdir(parents=True, exist_ok=True)
            fsutil.atomic_write_text(out / fsutil.MARKER, fsutil.marker_text(KIND_OF_OUTPUT, CAMPAIGN_NOTE))
        except OSError as exc:
            raise ModelError(f"--out {str(out)!r}: cannot write there ({exc.strerror})") from None
    if old != key:
        movable = sorted(p.name for p in out.iterdir() if p.name in OWN)
        if movable:
            label = old or f"unknown-{uuid.uuid4().hex[:8]}"
            dest = out / STALE / label
            dest.mkdir(parents=True, exist_ok=True)
            for name in movable:
                target = dest / name
                if target.is_dir() and not target.is_symlink():
                    shutil.rmtree(target)
                elif os.path.lexists(target):
                    target.unlink()
                os.replace(out / name, target)
            echo(f"  {out}: the outputs of another campaign content ({old or 'no key'}) moved to "
                 f"{STALE}/{label}/: {', '.join(movable)}")
        back = out / STALE / key                          # this content ran before: its outputs come back
        if back.is_dir():
            names = sorted(p.name for p in back.iterdir() if p.name in OWN)
            for name in names:
                os.replace(back / name, out / name)
            shutil.rmtree(back, ignore_errors=True)
            echo(f"  {out}: this content's outputs from an earlier run brought back from {STALE}/{key}/: "
                 f"{', '.join(names)}")
    rows.mkdir(parents=True, exist_ok=True)
    if _manifest_key(man) is None:
        fsutil.atomic_write_text(man, json.dumps({"key": key}) + "\n")
    for tmp in rows.glob(".*.tmp"):                       # an interrupted write of a batch
        tmp.unlink(missing_ok=True)
    return rows


def warn(msg: str) -> None:
    sys.stderr.write(f"warning: {msg}\n")
    sys.stderr.flush()


def check_batch(path: Path, key: str, d0: int, d1: int, per_draw: int, schema: pa.Schema | None = None) -> str | None:
    """What is wrong with a batch file (None: complete, of this content and, given ``schema``, of these
    columns). Read whole, every page checked against its checksum: a file damaged anywhere, not only in
    its footer, is found."""
    try:
        t = pq.read_table(path, page_checksum_verification=True)
    except (pa.ArrowException, OSError, ValueError) as exc:
        return " ".join(str(exc).split())[:200] or type(exc).__name__
    meta = t.schema.metadata or {}
    if meta.get(META_KEY) != key.encode():
        return "rows of another campaign content (key)"
    if schema is not None and not t.schema.remove_metadata().equals(schema.remove_metadata()):
        return "other columns than this campaign's rows"
    if meta.get(META_DIGEST) != rows_digest(t):
        return "its rows are not the rows written (checksum)"
    if t.num_rows != (d1 - d0) * per_draw:
        return f"{t.num_rows} rows, expected {(d1 - d0) * per_draw}"
    draws = t["draw"].to_numpy(zero_copy_only=False) if "draw" in t.column_names else None
    if draws is None or draws.min() < d0 or draws.max() >= d1:
        return f"rows of draws outside {d0} .. {d1 - 1}"
    return None


def done_batches(rows: Path, key: str, per_draw: int, schema: pa.Schema | None = None,
                 warn=warn) -> set[tuple[int, int]]:
    """Draw ranges whose file is complete and carries ``key``; a damaged file is removed (its draws are
    flown again) with a one-line warning naming it."""
    out = set()
    for p in sorted(Path(rows).iterdir()):
        m = _NAME.match(p.name)
        if not m:
            continue
        d0, d1 = int(m.group(1)), int(m.group(2))
        why = check_batch(p, key, d0, d1, per_draw, schema)
        if why is None:
            out.add((d0, d1))
            continue
        warn(f"{p}: damaged ({why}); flying its draws {d0} .. {d1 - 1} again")
        p.unlink(missing_ok=True)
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
    table = pa.Table.from_pylist(rows, schema=schema.remove_metadata())
    table = table.replace_schema_metadata({META_KEY: key.encode(), META_DIGEST: rows_digest(table)})
    path = Path(rows_dir) / batch_name(d0, d1)
    fd, tmp = tempfile.mkstemp(dir=rows_dir, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        pq.write_table(table, tmp, write_page_checksum=True)     # checked page by page when resumed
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
    key = _manifest_key(rows / MANIFEST)
    if key is None:
        raise ModelError(f"{out}: no campaign rows here (run `mbd campaign` first)")
    files = sorted(p for p in rows.iterdir() if _NAME.match(p.name))
    if not files:
        return pa.table({})
    tables = []
    for p in files:
        try:
            t = pq.read_table(p, page_checksum_verification=True)
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise ModelError(f"{p}: damaged ({' '.join(str(exc).split())[:200]}); run the campaign again to fly "
                             f"its draws again") from None
        if (t.schema.metadata or {}).get(META_KEY) != key.encode():
            raise ModelError(f"{p}: rows of another campaign content (key) in {rows}")
        tables.append(t.replace_schema_metadata(None))
    t = pa.concat_tables(tables)
    return t.sort_by([("draw", "ascending"), ("scenario", "ascending"), ("controller", "ascending")])
