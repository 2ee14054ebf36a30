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


def max_rel_diff(a: np.ndarray, b: np.ndarray) -> tuple[float, int]:
    """Largest difference relative to each signal's largest magnitude, and that signal's column."""
    rel = np.max(np.abs(a - b), axis=0) / np.maximum(np.max(np.abs(a), axis=0), 1e-300)
    worst = int(np.argmax(rel))
    return float(rel[worst]), worst


def missing_tool(what: str, ci_hint: str = "see .ci/run") -> None:
    """A tool the test needs is not installed: skip, except in CI (CI=true), where it is a failure."""
    import pytest

    if os.environ.get("CI") == "true":
        pytest.fail(f"{what} (CI must have it: {ci_hint})")
    pytest.skip(what)
