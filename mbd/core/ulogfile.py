"""A minimal writer of ULog files, the log format of PX4 (file version 1).

Written as the format specification of PX4's developer guide lays it out:

* a 16-byte header: the magic ``ULog`` 0x01 0x12 0x35, the file version (1) and
  the start time [us];
* the definitions: the flag bits message ('B', first, no flags set), one format
  message ('F') per topic (``name:type field;type[n] field;...``), information
  messages ('I', key ``"<type> <name>"``) and parameters ('P', ``int32_t`` or
  ``float`` only);
* the data: one subscription ('A', multi id, message id, name) per topic before its
  data, then the data messages ('D', message id and the packed fields, no padding)
  of all topics interleaved in time order, and logged strings ('L', log level as the
  ASCII digit '0'..'7', time [us], text) among them.

Each topic's samples are given as columns; the records are assembled with numpy
(one structured array per topic, topics of the same instants side by side, merged
in time order as runs of memory slices), so a flight of some 10^5 samples is
written in a few tens of milliseconds. The module
knows nothing of PX4's topics or frames (mbd.app.writers.ulog maps a flight onto them).
"""
from __future__ import annotations

import os
import struct
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MAGIC = b"ULog\x01\x12\x35"
FILE_VERSION = 1
TYPES = {"int8_t": "<i1", "uint8_t": "<u1", "int16_t": "<i2", "uint16_t": "<u2", "int32_t": "<i4",
         "uint32_t": "<u4", "int64_t": "<i8", "uint64_t": "<u8", "float": "<f4", "double": "<f8",
         "bool": "<u1", "char": "S1"}
LOG_LEVELS = {"emerg": 0, "alert": 1, "crit": 2, "err": 3, "warning": 4, "notice": 5, "info": 6, "debug": 7}
_MAX_MSG = 0xFFFF


def _msg(kind: str, payload: bytes) -> bytes:
    if len(payload) > _MAX_MSG:
        raise ValueError(f"ULog message '{kind}' of {len(payload)} bytes (at most {_MAX_MSG})")
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def _key_value(key: str, value: bytes) -> bytes:
    k = key.encode()
    if len(k) > 255:
        raise ValueError(f"ULog key longer than 255 bytes: {key!r}")
    return struct.pack("<B", len(k)) + k + value


@dataclass
class Topic:
    name: str
    fields: list[tuple[str, str, int]]      # (type, name, array length; 0 = scalar), timestamp first
    data: np.ndarray                        # structured, packed, little-endian
    multi_id: int = 0

    @property
    def format(self) -> str:
        parts = [f"{t}[{n}] {f}" if n else f"{t} {f}" for t, f, n in self.fields]
        return f"{self.name}:" + "".join(p + ";" for p in parts)


@dataclass
class ULogWriter:
    """Collects info messages, parameters, topics and logged strings; ``to_bytes`` or ``write``."""

    start_us: int = 0
    infos: list[bytes] = field(default_factory=list)       # key length, "<type> <name>", value
    params: list[bytes] = field(default_factory=list)
    topics: list[Topic] = field(default_factory=list)
    strings: list[tuple[int, int, str]] = field(default_factory=list)

    # --- definitions ----------------------------------------------------------
    def info(self, name: str, value, kind: str | None = None) -> None:
        """An information message: text as ``char[n]``, else ``kind`` (default ``int32_t`` for int)."""
        if isinstance(value, str) and kind is None:
            raw = value.encode()
            self.infos.append(_key_value(f"char[{len(raw)}] {name}", raw))
            return
        kind = kind or ("int32_t" if isinstance(value, (int, np.integer)) else "float")
        self.infos.append(_key_value(f"{kind} {name}", np.array(value, dtype=TYPES[kind]).tobytes()))

    def param(self, name: str, value) -> None:
        """A parameter: ``int32_t`` for integers (and switches), ``float`` for everything else."""
        if isinstance(value, (bool, int, np.integer)):
            self.params.append(_key_value(f"int32_t {name}", struct.pack("<i", int(value))))
        else:
            self.params.append(_key_value(f"float {name}", struct.pack("<f", float(value))))

    def topic(self, name: str, timestamp_us: np.ndarray, columns: dict[str, tuple[str, np.ndarray]],
              multi_id: int = 0) -> None:
        """A topic with ``timestamp`` (uint64 [us]) and ``columns``: field -> (type, values); values of
        shape (n,) are a scalar field, (n, k) an array field ``type[k]``."""
        ts = np.asarray(timestamp_us, dtype=np.uint64)
        if ts.ndim != 1:
            raise ValueError(f"topic {name}: timestamps must be one-dimensional")
        if ts.size > 1 and np.any(np.diff(ts.astype(np.int64)) < 0):
            raise ValueError(f"topic {name}: timestamps must not decrease")
        fields = [("uint64_t", "timestamp", 0)]
        dtype = [("timestamp", "<u8")]
        for fname, (ftype, values) in columns.items():
            v = np.asarray(values)
            if v.shape[0] != ts.size or v.ndim not in (1, 2):
                raise ValueError(f"topic {name}.{fname}: {v.shape} values for {ts.size} timestamps")
            n = v.shape[1] if v.ndim == 2 else 0
            fields.append((ftype, fname, n))
            dtype.append((fname, TYPES[ftype], (n,)) if n else (fname, TYPES[ftype]))
        data = np.zeros(ts.size, dtype=np.dtype(dtype))   # packed: numpy aligns nothing by default
        data["timestamp"] = ts
        for fname, (_, values) in columns.items():
            data[fname] = values
        if any(t.name == name and t.multi_id == multi_id for t in self.topics):
            raise ValueError(f"topic {name} (instance {multi_id}) given twice")
        self.topics.append(Topic(name, fields, data, multi_id))

    def log(self, t_us: int, text: str, level: str = "info") -> None:
        """A logged string (shown by Flight Review and ulog_messages)."""
        self.strings.append((int(t_us), LOG_LEVELS[level], text))

    # --- output ---------------------------------------------------------------
    def _definitions(self) -> bytes:
        out = [MAGIC + struct.pack("<BQ", FILE_VERSION, self.start_us),
               _msg("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))]
        formats = {}
        for tp in self.topics:
            if formats.setdefault(tp.name, tp.format) != tp.format:
                raise ValueError(f"topic {tp.name}: instances with different formats")
        out += [_msg("F", f.encode()) for f in formats.values()]
        out += [_msg("I", kv) for kv in self.infos]
        out += [_msg("P", kv) for kv in self.params]
        return b"".join(out)

    def _data(self) -> list:
        """Subscriptions, then every data message and logged string in time order (at one instant: the
        strings, then the topics by message id), as a list of bytes-like pieces. Topics with the same
        timestamps form one group whose records are laid side by side per instant (one array per group);
        the groups are merged by time into runs of consecutive rows, each one memory slice."""
        pieces: list = [_msg("A", struct.pack("<BH", tp.multi_id, i) + tp.name.encode())
                        for i, tp in enumerate(self.topics)]
        groups: list[tuple[np.ndarray, list[int], int]] = []     # (timestamps, topic indices, first id)
        for i, tp in enumerate(self.topics):
            ts = tp.data["timestamp"]
            g = next((g for g in groups if np.array_equal(g[0], ts)), None)
            if g is None:
                groups.append((ts, [i], i))
            else:
                g[1].append(i)
        blocks = []
        for ts, members, _ in groups:
            n = ts.size
            block = np.empty((n, sum(5 + self.topics[i].data.dtype.itemsize for i in members)), dtype=np.uint8)
            col = 0
            for i in members:
                data = self.topics[i].data
                size = data.dtype.itemsize
                head = np.zeros(n, dtype=[("size", "<u2"), ("kind", "u1"), ("id", "<u2")])
                head["size"], head["kind"], head["id"] = 2 + size, ord("D"), i
                block[:, col:col + 5] = head.view(np.uint8).reshape(n, 5)
                block[:, col + 5:col + 5 + size] = data.view(np.uint8).reshape(n, size)
                col += 5 + size
            blocks.append(block)
        for t_us, level, text in self.strings:
            body = _msg("L", struct.pack("<BQ", ord("0") + level, t_us) + text.encode())
            groups.append((np.array([t_us], dtype=np.uint64), [], -1))
            blocks.append(np.frombuffer(body, dtype=np.uint8)[None, :])
        if not groups:
            return pieces
        views = [memoryview(b).cast("B") for b in blocks]
        width = np.array([b.shape[1] for b in blocks])
        ts = np.concatenate([g[0] for g in groups])
        gid = np.concatenate([np.full(g[0].size, k) for k, g in enumerate(groups)])
        row = np.concatenate([np.arange(g[0].size) for g in groups])
        prio = np.concatenate([np.full(g[0].size, g[2]) for g in groups])
        perm = np.lexsort((prio, ts))
        gid, row = gid[perm], row[perm]
        new = np.ones(gid.size, dtype=bool)           # runs: consecutive rows of one group
        new[1:] = (gid[1:] != gid[:-1]) | (row[1:] != row[:-1] + 1)
        first = np.flatnonzero(new)
        last = np.append(first[1:], gid.size) - 1
        g_run = gid[first]
        lo = (row[first] * width[g_run]).tolist()
        hi = ((row[last] + 1) * width[g_run]).tolist()
        pieces += [views[g][a:b] for g, a, b in zip(g_run.tolist(), lo, hi)]
        return pieces

    def to_bytes(self) -> bytes:
        return self._definitions() + b"".join(self._data())

    def write(self, path: Path) -> Path:
        """Write the file atomically (a temporary file beside ``path``, renamed over it)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            os.fchmod(fd, 0o644)          # as a plain file (mkstemp makes it private)
            with os.fdopen(fd, "wb") as fh:
                fh.write(self._definitions())
                fh.writelines(self._data())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return path
