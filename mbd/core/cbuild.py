"""Emit CasADi functions as C, compile them once, and call them through ctypes.

The only place where CasADi C is emitted and compiled: the simulator's rollout
and the code generator (mbd.codegen) both use it. Builds are cached by a hash
of the C source and the compiler command, so a second run compiles nothing.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

DEFAULT_CFLAGS = ("-O2", "-fPIC", "-shared", "-fno-fast-math")


def cache_dir() -> Path:
    root = os.environ.get("MBD_CACHE_DIR")
    return Path(root) if root else Path(__file__).resolve().parents[2] / "build" / "cache"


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


def compile_shared(source: str, name: str, cflags: tuple[str, ...] = DEFAULT_CFLAGS) -> BuildInfo:
    """Compile one C source text to a shared library in the cache (atomic; reused)."""
    src_dir = cache_dir() / "src"
    src_dir.mkdir(parents=True, exist_ok=True)
    path = src_dir / f"{name}-{hashlib.sha256(source.encode()).hexdigest()[:20]}.c"
    if not path.exists():
        tmp = path.with_suffix(".tmp")
        tmp.write_text(source)
        os.replace(tmp, path)
    return compile_files([path], name, cflags=cflags)


def compile_files(sources: list[Path], name: str, include_dirs=(), cflags: tuple[str, ...] = DEFAULT_CFLAGS,
                  extra: tuple[str, ...] = ()) -> BuildInfo:
    """Compile several C files into one shared library in the cache (reused)."""
    cc = os.environ.get("CC", "cc")
    texts = [(Path(s).name.split("-")[0], Path(s).read_text()) for s in sources]
    key_src = "\0".join(n + "\0" + t for n, t in texts) + "\0" + cc + " " + " ".join(cflags + tuple(extra))
    key = hashlib.sha256(key_src.encode()).hexdigest()[:20]
    out_dir = cache_dir()
    lib = out_dir / f"{name}-{key}.so"
    if lib.exists():
        return BuildInfo(lib, False, 0.0)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        tmp_lib = Path(tmp) / "lib.so"
        cmd = [cc, *cflags, *extra, *[f"-I{d}" for d in include_dirs], "-o", str(tmp_lib),
               *[str(s) for s in sources], "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"compiling {name} failed ({' '.join(cmd)}):\n{res.stderr[-4000:]}")
        os.replace(tmp_lib, lib)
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


