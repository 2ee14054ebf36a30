"""NPZ files written as a stream: arrays whose rows arrive in chunks, bounded memory.

The file is what ``np.savez`` writes (a zip of ``.npy`` members, zip64), read
back by ``np.load``; an array whose row count is known up front is written
row chunk by row chunk, so a one-hour log never sits in memory. Members are
stored, not deflated: a flight log's doubles deflate by about 15 % at some
30 MB/s on this machine, which made compression most of the time `make sil`
spent writing. Every member carries the same fixed timestamp: the same arrays
give the same bytes.
"""
from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

_EPOCH = (1980, 1, 1, 0, 0, 0)      # the zip format's first representable date


def _info(name: str) -> zipfile.ZipInfo:
    zi = zipfile.ZipInfo(f"{name}.npy", date_time=_EPOCH)
    zi.compress_type = zipfile.ZIP_STORED
    zi.external_attr = 0o644 << 16
    return zi


class NpzWriter:
    """``with NpzWriter(path) as w: w.rows("log", n, n_cols) ...; w.array("t", t)``."""

    def __init__(self, path):
        """``path``: a file name, or a binary file open for writing (fsutil.atomic_file)."""
        self.zf = zipfile.ZipFile(path, "w", zipfile.ZIP_STORED)

    def array(self, name: str, arr) -> None:
        """A whole array (as np.save writes it; no pickled objects)."""
        with self.zf.open(_info(name), "w", force_zip64=True) as fh:
            np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)

    def rows(self, name: str, n_rows: int, n_cols: int, dtype=np.float64) -> "RowStream":
        """A float array of ``n_rows`` x ``n_cols`` written by ``.write(rows)`` calls (exactly n_rows in all)."""
        return RowStream(self.zf.open(_info(name), "w", force_zip64=True), name, n_rows, n_cols, np.dtype(dtype))

    def close(self) -> None:
        self.zf.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class RowStream:
    def __init__(self, fh, name: str, n_rows: int, n_cols: int, dtype: np.dtype):
        self.fh, self.name, self.n_rows, self.n_cols, self.dtype = fh, name, n_rows, n_cols, dtype
        self.done = 0
        np.lib.format.write_array_header_1_0(fh, {"descr": np.lib.format.dtype_to_descr(dtype),
                                                  "fortran_order": False, "shape": (n_rows, n_cols)})

    def write(self, rows: np.ndarray) -> None:
        rows = np.ascontiguousarray(rows, dtype=self.dtype)
        if rows.ndim != 2 or rows.shape[1] != self.n_cols or self.done + len(rows) > self.n_rows:
            raise ValueError(f"{self.name}: rows of shape {rows.shape} after {self.done} of "
                             f"({self.n_rows}, {self.n_cols})")
        self.fh.write(rows.tobytes())
        self.done += len(rows)

    def close(self) -> None:
        if self.done != self.n_rows:
            raise ValueError(f"{self.name}: {self.done} rows written of {self.n_rows}")
        self.fh.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        if exc_type is None:
            self.close()
        else:
            self.fh.close()
