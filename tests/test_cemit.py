"""The C emitter (codegen/cemit.py) computes a value only where it is read, and fuses CasADi's
``(c?a:0) + (!c?b:0)`` into one selection: the emitted C must still give CasADi's bits for every input,
signed zeros, NaN and infinities among them, and the allocation's desaturation must sit inside its ``if``."""
from __future__ import annotations

import ctypes
import itertools
import subprocess

import casadi as ca
import numpy as np
import pytest

from mbd.codegen.cemit import emit
from mbd.core.cbuild import CFunction, compile_shared, emit_c
from mbd.sim.rollout import ROLLOUT_CFLAGS
from mbd.models import airframe
from mbd.models.allocation import MIXER_PRIORITIES, allocate, keeps_yaw

SPECIAL = (-0.0, 0.0, 1.5, -2.0, np.nan, np.inf, -np.inf)


def _compiled(fn: ca.Function, tmp_path):
    """``fn`` (one vector input, one vector output) emitted as double C and loaded: x -> y."""
    n_in, n_out = fn.nnz_in(0), fn.nnz_out(0)
    body = emit(fn, "double", [[f"x[{k}]" for k in range(n_in)]], [[f"y[{k}]" for k in range(n_out)]])
    src = tmp_path / "f.c"
    src.write_text("#include <math.h>\nvoid f(const double* x, double* y)\n{\n" + "\n".join(body.lines) + "\n}\n")
    lib = tmp_path / "f.so"
    subprocess.run(["cc", "-std=c99", "-O2", "-fPIC", "-shared", "-fno-fast-math", "-Wall", "-Wextra", "-Werror",
                    str(src), "-o", str(lib), "-lm"], check=True, capture_output=True, text=True)
    c_fn = ctypes.CDLL(str(lib)).f
    dbl = ctypes.POINTER(ctypes.c_double)

    def run(x):
        x = np.ascontiguousarray(x, dtype=np.float64)
        y = np.zeros(n_out)
        c_fn(x.ctypes.data_as(dbl), y.ctypes.data_as(dbl))
        return y
    return run, body


def _same_bits(fn, run, rows):
    """The emitted C against CasADi's own C of ``fn``, compiled as the simulator compiles it (C89: its fmin
    and fmax are comparisons too, unlike CasADi's interpreter)."""
    ref = CFunction(compile_shared(emit_c([fn], f"cemit_{fn.name()}"), f"cemit_{fn.name()}", ROLLOUT_CFLAGS).path, fn)
    want = np.zeros(fn.nnz_out(0))
    for x in rows:
        ref([np.ascontiguousarray(x, dtype=np.float64)], [want])
        got = run(x)
        assert np.array_equal(want.view(np.uint64), got.view(np.uint64)), (x, want, got)


def test_a_selection_gives_casadis_bits_for_signed_zeros_nan_and_infinities(tmp_path):
    x = ca.SX.sym("x", 5)
    c, a, b, d, e = (x[i] for i in range(5))
    out = ca.vertcat(ca.if_else(c, a, b), ca.if_else(c, a * d, b - e), ca.if_else(c > 0, -a, b * 0),
                     ca.if_else(ca.logic_not(c), ca.sqrt(a) + b, ca.fmax(d, e)), ca.if_else(c, c, b))
    fn = ca.Function("f", [x], [out])
    run, body = _compiled(fn, tmp_path)
    assert any("?" in ln and "+0.0" in ln for ln in body.lines)      # the fused form, with the +0 of the sum
    _same_bits(fn, run, [np.array(v) for v in itertools.product(SPECIAL[:5], repeat=5)])


def test_nested_selections_compute_each_branch_under_its_conditions_with_casadis_bits(tmp_path):
    x = ca.SX.sym("x", 4)
    c1, c2, a, b = (x[i] for i in range(4))
    inner = ca.if_else(c2 > 0, ca.sin(a) * ca.cos(b) + ca.exp(a - b), ca.atan2(a, b) * ca.log(ca.fabs(b) + 1))
    out = ca.vertcat(ca.if_else(c1 > 0, inner, ca.sqrt(ca.fabs(a)) + b), inner * (c1 > 0))
    fn = ca.Function("f", [x], [out])
    run, body = _compiled(fn, tmp_path)
    assert sum(ln.strip().startswith("if (") for ln in body.lines) >= 2
    rng = np.random.default_rng(3)
    rows = [np.array(v) for v in itertools.product((-1.0, 0.0, -0.0, 1.0, np.nan), repeat=2)]
    rows = [np.r_[r, rng.normal(size=2)] for r in rows] + [rng.normal(size=4) for _ in range(200)]
    _same_bits(fn, run, rows)


@pytest.mark.parametrize("name", ["quad_x", "hexa_x"])
def test_the_allocation_emitted_guarded_gives_casadis_bits_and_skips_its_desaturation(name, tmp_path):
    af = airframe.load(name)
    n = af.n
    B_num = airframe.effectiveness_of(af)
    x = ca.SX.sym("x", 4 + n + 4 * n)       # T, tau (3), ok (n), B (4 x n, column-major)
    T, tau, ok, B = x[0], x[1:4], x[4:4 + n], ca.reshape(x[4 + n:], 4, n)
    F, tau_ach, sat = allocate(T, tau, B, 7.0, MIXER_PRIORITIES, ok=ok, yaw_kept=keeps_yaw(B_num))
    fn = ca.Function("alloc", [x], [ca.vertcat(F, tau_ach, sat)])
    run, body = _compiled(fn, tmp_path)
    top = [ln for ln in body.lines if ln.startswith("    ") and not ln.startswith("     ")]
    inside = len(body.lines) - len(top)
    # the desaturation and the lost-motor inverse are most of the work, and both sit inside an if
    assert inside > 3 * len(top), (inside, len(top))
    rng = np.random.default_rng(0)
    B_flat = np.asarray(B_num).ravel(order="F")
    rows = []
    for k in range(400):
        ok_v = np.ones(n)
        if k % 3 == 0:
            ok_v[rng.integers(n)] = 0.0
        demand = np.r_[rng.uniform(0, 8 * n), rng.normal(0, 2.0, 3)] if k % 2 else np.r_[2.0 * n, rng.normal(0, 0.1, 3)]
        rows.append(np.r_[demand, ok_v, B_flat])
    rows.append(np.r_[0.0, -0.0, 0.0, -0.0, np.ones(n), B_flat])
    _same_bits(fn, run, rows)
    sats = [run(r)[-1] for r in rows]
    assert 0 < sum(sats) < len(rows)         # both the plain pseudo-inverse and the desaturation were exercised
