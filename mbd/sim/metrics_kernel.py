"""The per-sample arithmetic of the flight metrics (mbd.sim.metrics) in one compiled pass over a chunk.

A chunk's metrics took about forty numpy calls on its 2,000-row columns (angles of the quaternions, errors,
norms, the thrust axis, maxima). Here one C loop
does the same IEEE operations in the same order, sample by sample, and calls the C library's functions
that mbd.core.libm calls; what it returns are the same bits as the numpy expressions it replaces
(tests/test_metrics_kernel.py: against mbd.sim.views and mbd.sim.metrics, on logs with NaN, infinities,
signed zeros and quaternions that are not unit). The sums over the window stay numpy's (their order of
summation is numpy's), over the squares this pass writes.

``chunk`` returns, per sample: the position error and its square, the squared attitude errors (roll and
pitch against the set-point, yaw wrapped against the reference) and the squared thrust-axis angle; per
chunk: the maxima of speed, |v_x|, |v_y|, |v_z|, |roll|, tilt and position error (NaN when one is NaN, as
np.max), and the first sample whose horizontal error exceeds the track-loss distance; the maxima of
|a_x|, |a_y|, |a_z| and the horizontal |a| of the velocity's differences (np.gradient's, chunk by chunk).
"""
from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass

import numpy as np

from mbd.core import cbuild
from mbd.sim.views import SETPOINT_EULER

# no -ffast-math (cbuild's flags) and no contraction into fused multiply-adds (some CPUs have them):
# each operation rounded on its own, as numpy's
_CFLAGS = cbuild.DEFAULT_CFLAGS + ("-ffp-contract=off",)

PEAKS = ("speed", "speed_x", "speed_y", "speed_z", "roll", "tilt", "error", "acc_x", "acc_y", "acc_z", "acc_h")

_SOURCE = r"""
#include <math.h>

/* numpy's np.clip(x, -1, 1): NaN stays NaN */
static double clip1(double x) { return x < -1.0 ? -1.0 : (x > 1.0 ? 1.0 : x); }

/* np.max's NaN: once seen, the maximum is NaN */
static void peak(double* m, int* nan, double v) { if (v != v) *nan = 1; else if (v > *m) *m = v; }

/* the body z axis of quaternion (w, x, y, z) in earth axes (metrics._z_axis) */
static void z_axis(double w, double x, double y, double z, double* b) {
    b[0] = 2.0 * (x * z + w * y);
    b[1] = 2.0 * (y * z - w * x);
    b[2] = 1.0 - 2.0 * (x * x + y * y);
}

/* col: p_x p_y p_z v_x v_y v_z, then q_w q_x q_y q_z (quat) or phi theta psi, then sp_q_w .. sp_q_z (quat);
   sp: roll and pitch set-points at sp[i * sp_stride], sp[i * sp_stride + 1] */
long mbd_metrics_chunk(long n, long ncol, const double* log, const long* col, int quat,
                       const double* sp, long sp_stride, const double* ref_pos, const double* ref_psi,
                       double loss, const double* tail, long n_tail, int fwd, double dx,
                       double* err, double* sqe, double* sqa, double* sqt, double* pk) {
    long i, lost = -1;
    int j, nan[11] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
    double m[11];
    for (j = 0; j < 11; ++j) m[j] = -INFINITY;
    for (i = 0; i < n; ++i) {
        const double* r = log + i * ncol;
        double e0 = r[col[0]] - ref_pos[3 * i], e1 = r[col[1]] - ref_pos[3 * i + 1];
        double e2 = r[col[2]] - ref_pos[3 * i + 2];
        double vx = r[col[3]], vy = r[col[4]], vz = r[col[5]];
        double roll, pitch, yaw, a0, a1, a2, h;
        if (quat) {            /* views.quat_euler */
            double w = r[col[6]], x = r[col[7]], y = r[col[8]], z = r[col[9]];
            double b[3], d[3], c0, c1, c2;
            roll = atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
            pitch = asin(clip1(2.0 * (w * y - z * x)));
            yaw = atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
            /* metrics.thrust_axis_error: the angle between the body z axis and the set-point's */
            z_axis(w, x, y, z, b);
            z_axis(r[col[10]], r[col[11]], r[col[12]], r[col[13]], d);
            c0 = b[1] * d[2] - b[2] * d[1];
            c1 = b[2] * d[0] - b[0] * d[2];
            c2 = b[0] * d[1] - b[1] * d[0];
            h = atan2(sqrt((c0 * c0 + c1 * c1) + c2 * c2), (b[0] * d[0] + b[1] * d[1]) + b[2] * d[2]);
            sqt[i] = h * h;
        } else {               /* views.true_euler of a plant with Euler angles */
            roll = r[col[6]];
            pitch = r[col[7]];
            yaw = atan2(sin(r[col[8]]), cos(r[col[8]]));
        }
        a0 = roll - sp[i * sp_stride];
        a1 = pitch - sp[i * sp_stride + 1];
        a2 = yaw - ref_psi[i];
        a2 = atan2(sin(a2), cos(a2));
        err[3 * i] = e0; err[3 * i + 1] = e1; err[3 * i + 2] = e2;
        sqe[3 * i] = e0 * e0; sqe[3 * i + 1] = e1 * e1; sqe[3 * i + 2] = e2 * e2;
        sqa[3 * i] = a0 * a0; sqa[3 * i + 1] = a1 * a1; sqa[3 * i + 2] = a2 * a2;
        peak(&m[0], &nan[0], sqrt((vx * vx + vy * vy) + vz * vz));
        peak(&m[1], &nan[1], fabs(vx));
        peak(&m[2], &nan[2], fabs(vy));
        peak(&m[3], &nan[3], fabs(vz));
        peak(&m[4], &nan[4], fabs(roll));
        peak(&m[5], &nan[5], acos(clip1(cos(roll) * cos(pitch))));
        peak(&m[6], &nan[6], sqrt((e0 * e0 + e1 * e1) + e2 * e2));
        if (lost < 0 && sqrt(e0 * e0 + e1 * e1) > loss) lost = i;
    }
    /* the accelerations of np.gradient(v, dx) over the last rows before this chunk (tail) and its own:
       forward at the flight's first sample (fwd), central inside; the backward one at the flight's last sample
       is FlightMetrics.result's */
    for (i = fwd ? -1 : 0; i + 2 < n_tail + n; ++i) {
        const long lo = i < 0 ? 0 : i, hi = i < 0 ? 1 : i + 2;
        const double h = i < 0 ? dx : 2.0 * dx;
        double a[3];
        for (j = 0; j < 3; ++j) {
            const double v1 = hi < n_tail ? tail[3 * hi + j] : log[(hi - n_tail) * ncol + col[3 + j]];
            const double v0 = lo < n_tail ? tail[3 * lo + j] : log[(lo - n_tail) * ncol + col[3 + j]];
            a[j] = (v1 - v0) / h;
            peak(&m[7 + j], &nan[7 + j], fabs(a[j]));
        }
        peak(&m[10], &nan[10], sqrt(a[0] * a[0] + a[1] * a[1]));
    }
    for (j = 0; j < 11; ++j) pk[j] = nan[j] ? NAN : m[j];
    return lost;
}
"""


@functools.cache
def _fn():
    lib = ctypes.CDLL(str(cbuild.compile_shared(_SOURCE, "mbd_metrics_kernel", _CFLAGS).path))
    f = lib.mbd_metrics_chunk
    f.restype = ctypes.c_long
    f.argtypes = ([ctypes.c_long, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p,
                   ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, ctypes.c_long,
                   ctypes.c_int, ctypes.c_double] + [ctypes.c_void_p] * 5)
    return f


@dataclass
class Chunk:
    """What one pass over a chunk gives (arrays of its n samples; ``peaks`` in PEAKS order)."""

    err: np.ndarray        # (n, 3) position error [m]
    sq_err: np.ndarray     # (n, 3) its square
    sq_att: np.ndarray     # (n, 3) squared roll, pitch, yaw errors [rad^2]
    sq_thrust: np.ndarray  # (n,) squared thrust-axis angle [rad^2] (zeros without a quaternion)
    peaks: dict
    lost: int | None       # first sample with horizontal error above the track-loss distance


class Layout:
    """Where a log's columns are, found once per flight from its names. ``sp``: the column of the law's own
    roll set-point when its pitch set-point sits next to it (the pass reads both through a view), else None."""

    def __init__(self, names):
        i = {n: k for k, n in enumerate(names)}
        self.quat = "q_w" in i
        own = all(n in i for n in SETPOINT_EULER) and i["sp_theta"] == i["sp_phi"] + 1
        self.sp = i["sp_phi"] if own else None
        att = [f"q_{k}" for k in "wxyz"] + [f"sp_q_{k}" for k in "wxyz"] if self.quat else ["phi", "theta", "psi"]
        self.cols = np.array([i[n] for n in [f"p_{a}" for a in "xyz"] + [f"v_{a}" for a in "xyz"] + att],
                             dtype=np.int64)
        self.ncol = len(names)


def chunk(layout: Layout, log: np.ndarray, sp: np.ndarray, ref_pos: np.ndarray, ref_psi: np.ndarray,
          loss: float, v_tail: np.ndarray | None = None, forward: bool = False, dx: float = 1.0) -> Chunk:
    """One pass over ``log`` (n, ncol); ``sp``: (n, k >= 2) rows whose first two entries are the roll and
    pitch set-points (a view of the log's columns or an array of its own). Accelerations: the velocity
    rows before the chunk (``v_tail``, at most 2 x 3), ``forward``: the first difference of the flight is
    forward (its first sample), ``dx``: the log interval [s]."""
    n = len(log)
    log = np.ascontiguousarray(log, dtype=np.float64)
    sp = np.asarray(sp, dtype=np.float64)
    if sp.strides[1] != 8 or sp.strides[0] % 8:
        sp = np.ascontiguousarray(sp)
    ref_pos = np.ascontiguousarray(ref_pos, dtype=np.float64)
    ref_psi = np.ascontiguousarray(ref_psi, dtype=np.float64)
    # C reads these by pointer: every shape checked first
    if log.shape != (n, layout.ncol) or sp.ndim != 2 or sp.shape[0] != n or sp.shape[1] < 2 \
            or ref_pos.shape != (n, 3) or ref_psi.shape != (n,):
        raise ValueError(f"metrics chunk: log {log.shape} of {layout.ncol} columns, set-points {sp.shape}, "
                         f"reference {ref_pos.shape} and {ref_psi.shape} do not fit")
    err, sqe, sqa = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    sqt = np.zeros(n) if not layout.quat else np.empty(n)
    pk = np.empty(len(PEAKS))
    tail = np.ascontiguousarray(np.zeros((0, 3)) if v_tail is None else v_tail, dtype=np.float64)
    if tail.shape[1:] != (3,) or len(tail) > 2:
        raise ValueError(f"v_tail: at most 2 rows of 3, not {tail.shape}")
    lost = _fn()(n, layout.ncol, log.ctypes.data, layout.cols.ctypes.data, int(layout.quat), sp.ctypes.data,
                 sp.strides[0] // 8, ref_pos.ctypes.data, ref_psi.ctypes.data, float(loss), tail.ctypes.data,
                 len(tail), int(forward), float(dx), err.ctypes.data,
                 sqe.ctypes.data, sqa.ctypes.data, sqt.ctypes.data, pk.ctypes.data)
    return Chunk(err, sqe, sqa, sqt, dict(zip(PEAKS, pk.tolist())), None if lost < 0 else int(lost))
