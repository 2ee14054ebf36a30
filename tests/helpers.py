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
