"""Reading a user's input file (scenario, campaign, parameter file): regular files only, of bounded size.

A path may name anything: a FIFO (reading it waits forever for a writer), ``/dev/zero`` or
``/dev/urandom`` (endless), a symbolic link to them, a folder. The file is opened without blocking
(``O_NONBLOCK``: a FIFO opens at once), and what was opened, the target of any link, must be a regular
file no larger than the limit; anything else is a one-line ModelError naming the path. TOML that
nests deeper than the parser's recursion allows is the same one-line error, not a RecursionError.
"""
from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path

from mbd.core.errors import ModelError

MAX_TOML_BYTES = 1 << 20     # 1 MiB: a hand-written scenario or campaign is a few kB


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "something else"


def open_regular(path: Path):
    """The regular file ``path`` (links followed) open for binary reading; anything else a ModelError."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ModelError(f"{path}: file not found") from None
    except PermissionError:
        raise ModelError(f"{path}: not readable (permission denied)") from None
    except OSError as exc:      # a dangling or looping link, a name too long ...
        raise ModelError(f"{path}: cannot be opened ({exc.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            link = f" (a link to {os.path.realpath(path)})" if path.is_symlink() else ""
            raise ModelError(f"{path}: is {_kind(st.st_mode)}{link}, not a file (allowed: a regular file)")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_bytes(path: Path, limit: int = MAX_TOML_BYTES) -> bytes:
    """The bytes of the regular file ``path`` (links followed), at most ``limit`` of them."""
    with open_regular(path) as fh:
        size = os.fstat(fh.fileno()).st_size
        if size > limit:
            raise ModelError(f"{path}: {size} bytes; allowed: a file of at most {limit} bytes")
        data = fh.read(limit + 1)       # never past the limit (the file may grow meanwhile)
        if len(data) > limit:
            raise ModelError(f"{path}: more than {limit} bytes; allowed: a file of at most {limit} bytes")
        return data


def read_toml(path: Path) -> dict:
    """The TOML document in the regular file ``path``; every failure one ModelError line."""
    data = read_bytes(path)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ModelError(f"{path}: not a text file (not UTF-8)") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ModelError(f"{path}: arrays or tables nested too deeply for the TOML reader "
                         f"(allowed: a few levels)") from None


def read_json(path: Path, limit: int = 64 * MAX_TOML_BYTES, what: str = "a JSON object") -> dict:
    """The JSON object in the regular file ``path`` (a file this tool wrote: a manifest, campaign.json);
    empty, damaged or of another shape, one ModelError line naming the file."""
    import json
    data = read_bytes(path, limit)
    if not data.strip():
        raise ModelError(f"{path}: is empty (expected {what})")
    try:
        doc = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise ModelError(f"{path}: damaged: not a text file (not UTF-8; expected {what})") from None
    except json.JSONDecodeError as exc:
        raise ModelError(f"{path}: damaged: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno}; "
                         f"expected {what})") from None
    except RecursionError:
        raise ModelError(f"{path}: damaged: nested too deeply (expected {what})") from None
    if not isinstance(doc, dict):
        raise ModelError(f"{path}: damaged: a JSON {type(doc).__name__}, expected {what}")
    return doc
