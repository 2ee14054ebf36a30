"""Comparisons shared by the back-to-back tests, running the command line, and tools that may be missing."""
import os
import subprocess
import sys

import numpy as np


def mbd(*args, cwd=None, env=None):
    """`python -m mbd ARGS` in a child process (exit code, stdout, stderr)."""
    return subprocess.run([sys.executable, "-m", "mbd", *args], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, **(env or {})})


def one_line_exit_2(res, *words):
    """Bad input: exit code 2 and one line on stderr holding each of ``words``."""
    assert res.returncode == 2, (res.returncode, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def until_ground_contact(res, *logs):
    """Samples before the first ground contact: at impact the accelerometer leaves its valid range
    (tens of g), the generated controller refuses the input by design and the CasADi model has no such check."""
    hit = np.nonzero(res["p_z"] <= 0.0)[0]
    n = hit[0] if hit.size else len(res.t)
    return [lg[:n] for lg in logs]


def bits(a: np.ndarray) -> np.ndarray:
    """The raw bits of a float array (little-endian unsigned integers of the same width): equal bits are
    the same number, -0.0 differs from 0.0 and a NaN equals only the same NaN."""
    a = np.ascontiguousarray(a)
    if a.dtype.kind != "f" or a.dtype.itemsize not in (4, 8):
        raise TypeError(f"bits() of {a.dtype}: float32 or float64 expected")
    return a.view("<u8" if a.dtype.itemsize == 8 else "<u4")


def assert_same_bits(a: np.ndarray, b: np.ndarray, names=None, what: str = "") -> None:
    """``a`` and ``b`` are the same floats bit for bit (same dtype and shape); otherwise the message counts
    the differing elements and names the first (row, column or signal name, both values)."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, f"{what}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"
    ba, bb = bits(a), bits(b)
    if np.array_equal(ba, bb):
        return
    bad = np.argwhere(ba != bb)
    first = tuple(int(i) for i in bad[0])
    col = first[-1] if a.ndim > 1 else None
    label = names[col] if names is not None and col is not None else col
    raise AssertionError(f"{what}: {len(bad)} of {a.size} elements differ in their bits; first at row {first[0]}"
                         f"{'' if label is None else f', {label}'}: {a[first]!r} vs {b[first]!r}")


def missing_tool(what: str, ci_hint: str = "see .ci/run") -> None:
    """A tool the test needs is not installed: skip, except in CI (CI=true), where it is a failure."""
    import pytest

    if os.environ.get("CI") == "true":
        pytest.fail(f"{what} (CI must have it: {ci_hint})")
    pytest.skip(what)


# --- the back-to-back checks every registered law gets (tests/test_codegen.py, test_fmu.py, test_project.py) ---
# C float against C double: (absolute, relative) on RMSE x/y/z and roll/pitch/yaw; absolute on the others
FLOAT_TOL = {"position_rmse_m": (0.01, 0.02),
             "attitude_rmse_deg": (0.1, 0.02),
             "descent_m": 0.01, "recovery_s": 0.05, "track_loss_s": 0.5}


def _close(a, b, abs_tol, rel_tol):
    return abs(a - b) <= abs_tol + rel_tol * abs(a)


def c_equals_casadi(sc, controller, values, backend="c"):
    """The generated C (``c``; an FMU pair: ``fmi2``/``fmi3``) flies ``sc`` as the CasADi rollout: every logged
    signal with the same bits (up to ground contact: at impact the accelerometer leaves its valid range and the
    generated controller refuses it by design)."""
    from mbd import backends
    from mbd.sim.flights import fly
    from mbd.sim.rollout import CASADI
    ra = fly(sc, controller, values, backend=CASADI)
    a, b = until_ground_contact(ra, ra.log, fly(sc, controller, values, backend=backends.get(backend)).log)
    assert len(a) > 100, f"{sc.name}/{controller} {backend}: {len(a)} samples before ground contact"
    assert_same_bits(a, b, ra.names, f"{sc.name}/{controller} {backend}")


def float_within_tolerance(sc, controller, values):
    """The float build's metrics within FLOAT_TOL of the double build's."""
    from mbd import backends
    from mbd.sim.flights import fly
    from mbd.sim.metrics import flight_metrics
    md, mf = (flight_metrics(fly(sc, controller, values, backend=backends.get(b)), sc) for b in ("c", "c-float"))
    for k in ("rmse_x", "rmse_y", "rmse_z"):
        assert _close(md[k], mf[k], *FLOAT_TOL["position_rmse_m"]), (sc.name, controller, k, md[k], mf[k])
    for k in ("rmse_roll", "rmse_pitch", "rmse_yaw"):
        assert _close(md[k], mf[k], *FLOAT_TOL["attitude_rmse_deg"]), (sc.name, controller, k, md[k], mf[k])
    if "descent" in md:
        assert md["recovered"] == mf["recovered"], sc.name
        assert abs(md["descent"] - mf["descent"]) <= FLOAT_TOL["descent_m"], sc.name
        if md["recovered"]:
            assert abs(md["recovery_s"] - mf["recovery_s"]) <= FLOAT_TOL["recovery_s"], sc.name
    assert (md["track_loss_s"] is None) == (mf["track_loss_s"] is None), sc.name
    if md["track_loss_s"] is not None:
        assert abs(md["track_loss_s"] - mf["track_loss_s"]) <= FLOAT_TOL["track_loss_s"], sc.name
