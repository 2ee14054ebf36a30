"""Emit CasADi functions as C, compile them once, and call them through ctypes.

The only place where CasADi C is emitted and compiled: the simulator's rollout
and the code generator (mbd.codegen) both use it. Builds are cached by a hash
of the C source and the compiler command, so a second run compiles nothing.

The cache verifies what it loads: each library has a stamp (size and sha256) written after it, checked
before it is handed out for dlopen (a truncated library maps fine and dies with SIGBUS on first use);
cached sources are checked against the hash in their name. A damaged entry is rebuilt with a one-line
warning. A killed compile leaves a ``.build-<pid>-*`` folder whose lock is gone: the next compile
removes it.
"""
from __future__ import annotations

import ctypes
import fcntl
import hashlib
import json
import os
import re
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from mbd.core.errors import ModelError
from mbd.core.fsutil import atomic_write_text, pid_alive
from mbd.core.paths import cache_dir

DEFAULT_CFLAGS = ("-O2", "-fPIC", "-shared", "-fno-fast-math")


def emit_c(functions: list[ca.Function], name: str, opts: dict | None = None) -> str:
    """C source of ``functions`` as one translation unit (CasADi CodeGenerator)."""
    options = {"with_header": False, "verbose": False}
    options.update(opts or {})
    gen = ca.CodeGenerator(f"{name}.c", options)
    for f in functions:
        gen.add(f)
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(tmp + os.sep)
        return (Path(tmp) / f"{name}.c").read_text()


@dataclass
class BuildInfo:
    path: Path
    compiled: bool      # False: taken from the cache
    seconds: float      # time spent compiling (0 when cached)


def _warn(msg: str) -> None:
    sys.stderr.write(f"warning: {msg}\n")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def compile_shared(source: str, name: str, cflags: tuple[str, ...] = DEFAULT_CFLAGS) -> BuildInfo:
    """Compile one C source text to a shared library in the cache (atomic; reused).

    The cached source is named by the hash of its text; a file whose content no longer has that
    hash (truncated, edited, disk error) is rewritten with a warning."""
    src_dir = cache_dir() / "src"
    src_dir.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256(source.encode()).hexdigest()
    path = src_dir / f"{name}-{digest[:20]}.c"
    if path.exists() and _sha256(path) != digest:
        _warn(f"build cache: {path} does not match the hash in its name (damaged); rewriting it")
        path.unlink()
    if not path.exists():
        atomic_write_text(path, source)
    return compile_files([path], name, cflags=cflags)


def _stamp(lib: Path) -> Path:
    return lib.with_name(lib.name + ".sha256")


def _verified(lib: Path) -> bool:
    """True when ``lib`` is what its compile wrote: the stamp (size and sha256, written after the library)
    matches. Checked before every dlopen: a truncated library maps and then dies with SIGBUS."""
    if not lib.exists():
        return False
    problem = None
    try:
        stamp = json.loads(_stamp(lib).read_text())
        size = lib.stat().st_size
        if size != stamp["size"]:
            problem = f"size {size} B, expected {stamp['size']} B"
        elif _sha256(lib) != stamp["sha256"]:
            problem = "content does not match its hash"
    except (OSError, ValueError, KeyError, TypeError):
        problem = "no valid stamp: built by an older version, interrupted, or the stamp is damaged"
    if problem:
        _warn(f"build cache: {lib.name} is damaged ({problem}); rebuilding it")
        return False
    return True


def _remove_dead_builds(out_dir: Path) -> None:
    """Temporary build folders ``.build-<pid>-<random>`` whose compile was killed (lock no longer held)."""
    for p in out_dir.glob(".build-*"):
        lock = p / ".lock"
        try:
            with open(lock, "rb") as fh:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except FileNotFoundError:
            pid = p.name.split("-")[1] if p.name.count("-") >= 2 else ""
            if pid.isdigit() and pid_alive(int(pid)):
                continue
        except OSError:
            continue          # a live compile holds it
        shutil.rmtree(p, ignore_errors=True)
    # folders of the former tempfile-based build (``tmpXXXXXXXX``, never removed when killed)
    for p in out_dir.glob("tmp*"):
        if re.fullmatch(r"tmp[a-z0-9_]{8}", p.name) and p.is_dir() and time.time() - p.stat().st_mtime > 600:
            shutil.rmtree(p, ignore_errors=True)


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:      # not Linux
        return os.cpu_count() or 1


def _run_cc(name: str, cmd: list[str]) -> None:
    try:
        res = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        raise ModelError(f"CC={cmd[0]!r}: cannot run the C compiler ({exc.strerror})") from None
    if res.returncode != 0:
        raise RuntimeError(f"compiling {name} failed ({' '.join(cmd)}):\n{res.stderr[-4000:]}")


def compile_files(sources: list[Path], name: str, include_dirs=(), cflags: tuple[str, ...] = DEFAULT_CFLAGS,
                  extra: tuple[str, ...] = ()) -> BuildInfo:
    """Compile several C files into one shared library in the cache (reused once verified)."""
    cc = os.environ.get("CC", "cc")
    texts = [(Path(s).name.split("-")[0], Path(s).read_text()) for s in sources]
    key_src = "\0".join(n + "\0" + t for n, t in texts) + "\0" + cc + " " + " ".join(cflags + tuple(extra))
    key = hashlib.sha256(key_src.encode()).hexdigest()[:20]
    out_dir = cache_dir()
    lib = out_dir / f"{name}-{key}.so"
    if _verified(lib):
        return BuildInfo(lib, False, 0.0)
    if shutil.which(cc) is None:
        raise ModelError(f"CC={cc!r}: C compiler not found (set CC to a C compiler on PATH, e.g. cc or gcc)")
    out_dir.mkdir(parents=True, exist_ok=True)
    _remove_dead_builds(out_dir)
    t0 = time.perf_counter()
    tmp = out_dir / f".build-{os.getpid()}-{secrets.token_hex(4)}"
    tmp.mkdir()
    try:
        with open(tmp / ".lock", "w") as lock:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX)   # held while compiling: the next run keeps this folder
            tmp_lib = tmp / "lib.so"
            inc = [f"-I{d}" for d in include_dirs]
            if len(sources) == 1:
                _run_cc(name, [cc, *cflags, *extra, *inc, "-o", str(tmp_lib), str(sources[0]), "-lm"])
            else:   # one compiler per source on every core, largest first, then one link
                compile_flags = [f for f in cflags if f != "-shared"]
                order = sorted(range(len(sources)), key=lambda i: -Path(sources[i]).stat().st_size)
                objs = [tmp / f"{i}.o" for i in range(len(sources))]
                with ThreadPoolExecutor(_cores()) as pool:
                    list(pool.map(lambda i: _run_cc(name, [cc, *compile_flags, *extra, *inc, "-c", "-o",
                                                           str(objs[i]), str(sources[i])]), order))
                _run_cc(name, [cc, *cflags, *extra, "-o", str(tmp_lib), *map(str, objs), "-lm"])
            stamp = {"size": tmp_lib.stat().st_size, "sha256": _sha256(tmp_lib)}
            os.replace(tmp_lib, lib)
            atomic_write_text(_stamp(lib), json.dumps(stamp) + "\n")   # last: a library without it is redone
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return BuildInfo(lib, True, time.perf_counter() - t0)


class CFunction:
    """A compiled CasADi function called on preallocated float64 numpy buffers."""

    def __init__(self, lib_path: Path, fn: ca.Function):
        self._lib = ctypes.CDLL(str(lib_path))
        self.name = fn.name()
        self._f = getattr(self._lib, self.name)
        self._f.restype = ctypes.c_int
        self._f.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        sz_arg, sz_res, sz_iw, sz_w = (ctypes.c_longlong() for _ in range(4))
        work = getattr(self._lib, f"{self.name}_work")
        work(ctypes.byref(sz_arg), ctypes.byref(sz_res), ctypes.byref(sz_iw), ctypes.byref(sz_w))
        self._arg = (ctypes.c_void_p * sz_arg.value)()
        self._res = (ctypes.c_void_p * sz_res.value)()
        self._iw = np.zeros(max(sz_iw.value, 1), dtype=np.int64)
        self._w = np.zeros(max(sz_w.value, 1), dtype=np.float64)
        self.in_shapes = [(fn.size1_in(i), fn.size2_in(i)) for i in range(fn.n_in())]
        self.out_shapes = [(fn.size1_out(i), fn.size2_out(i)) for i in range(fn.n_out())]
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise ValueError(f"{self.name}: input {i} is not dense")
        for i in range(fn.n_out()):
            if not fn.sparsity_out(i).is_dense():
                raise ValueError(f"{self.name}: output {i} is not dense")

    def __call__(self, inputs: list[np.ndarray], outputs: list[np.ndarray]) -> None:
        """Evaluate into ``outputs``. Arrays are column-major blocks of the
        CasADi shapes: pass C-contiguous float64 arrays of shape (cols, rows)."""
        for i, a in enumerate(inputs):
            assert a.dtype == np.float64 and a.flags.c_contiguous and a.size == np.prod(self.in_shapes[i])
            self._arg[i] = a.ctypes.data
        for i, a in enumerate(outputs):
            assert a.dtype == np.float64 and a.flags.c_contiguous and a.size == np.prod(self.out_shapes[i])
            self._res[i] = a.ctypes.data
        rc = self._f(self._arg, self._res, self._iw.ctypes.data, self._w.ctypes.data, 0)
        if rc != 0:
            raise RuntimeError(f"{self.name} returned {rc}")


