"""The C library's sin, cos, arcsin, arccos and arctan2 over float64 arrays: the same digits on every machine.

numpy sends its float64 arctan2, arcsin and arccos to vectorised approximations of its own on CPUs with
AVX-512 and to the C library's functions elsewhere, so the same flight's figures differed in their last
digits between two machines of this project (the pinned `make sil` figures of an AVX-512 machine against an
AVX2 one: peak tilt, peak roll, the attitude RMSEs). Everything a flight's figures or files are computed
from (inputs, metrics, feasibility, the ULog's angles, plots and 3D scenes) takes these instead: a loop over
the C library's functions, the ones the compiled rollout calls, compiled once into the build cache
(mbd.core.cbuild) and called through ctypes: one call per array, no Python per sample.
"""
from __future__ import annotations

import ctypes
import functools

import numpy as np

from mbd.core import cbuild

_UNARY = ("sin", "cos", "asin", "acos", "wrap")

# no -ffast-math (cbuild's flags): the loops call the C library, never its vector variants
_SOURCE = r"""
#include <math.h>
#define MBD_UNARY(name, expr) \
    void mbd_##name(const double* x, double* y, long n) { long i; for (i = 0; i < n; ++i) y[i] = expr; }
MBD_UNARY(sin, sin(x[i]))
MBD_UNARY(cos, cos(x[i]))
MBD_UNARY(asin, asin(x[i]))
MBD_UNARY(acos, acos(x[i]))
MBD_UNARY(wrap, atan2(sin(x[i]), cos(x[i])))
void mbd_atan2(const double* y, const double* x, double* z, long n) {
    long i; for (i = 0; i < n; ++i) z[i] = atan2(y[i], x[i]);
}
"""


@functools.cache
def _lib():
    lib = ctypes.CDLL(str(cbuild.compile_shared(_SOURCE, "mbd_libm").path))
    for f in _UNARY:
        getattr(lib, f"mbd_{f}").argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long]
    lib.mbd_atan2.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_long]
    return lib


def _unary(name: str, x):
    a = np.asarray(x, dtype=np.float64)
    out = np.empty(a.shape)                  # C order; ascontiguousarray would make a 0-d input 1-d
    c = np.ascontiguousarray(a)              # held while C reads it
    getattr(_lib(), f"mbd_{name}")(c.ctypes.data, out.ctypes.data, out.size)
    return out if out.ndim else out[()]


def sin(x):
    return _unary("sin", x)


def cos(x):
    return _unary("cos", x)


def arcsin(x):
    return _unary("asin", x)


def arccos(x):
    return _unary("acos", x)


def wrap(x):
    """An angle [rad] wrapped into [-pi, pi] as atan2(sin x, cos x), in one pass."""
    return _unary("wrap", x)


def arctan2(y, x):
    """atan2(y, x) elementwise, y and x broadcast as numpy does."""
    y, x = np.broadcast_arrays(np.asarray(y, dtype=np.float64), np.asarray(x, dtype=np.float64))
    out = np.empty(y.shape)
    y, x = np.ascontiguousarray(y), np.ascontiguousarray(x)      # held while C reads them
    _lib().mbd_atan2(y.ctypes.data, x.ctypes.data, out.ctypes.data, out.size)
    return out if out.ndim else out[()]
