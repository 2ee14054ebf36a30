"""Issue 21, item 7: Ctrl-C or SIGTERM during `mbd codegen`'s model build always stops the run (exit 130 or
143) and writes nothing. CasADi's wrappers call back into Python and swallow the exception a signal handler
raises there: the stop is a flag, acted on between steps (mbd.core.interrupt)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from mbd.core import interrupt

# `mbd codegen --no-build --out OUT` after the imports; each model the build describes is announced on
# stderr ("model N") before its CasADi work, which waits for the test's go-ahead on stdin; "write" when the
# output is written
DRIVER = """
import sys, time
import mbd.codegen.describe as d
import mbd.codegen.generate as g
from mbd.app import cli
n = [0]
def announced(fn):
    def inner(*a, **k):
        n[0] += 1
        print(f"model {n[0]}", file=sys.stderr, flush=True)
        sys.stdin.readline()            # the test's go-ahead
        return fn(*a, **k)
    return inner
d.controller_model = announced(d.controller_model)
d.plant_model = announced(d.plant_model)
write_tree = g.write_tree
def stamped(files, out):
    print("write", file=sys.stderr, flush=True)
    return write_tree(files, out)
g.write_tree = stamped
sys.exit(cli.main(["codegen", "--no-build", "--out", sys.argv[1]]))
"""


def _run(out, sig=None, at_model=0):
    """(exit code, models announced, whether the output was written); the signal is sent just after the
    go-ahead of model ``at_model``: during its CasADi work, and always before the next model's go-ahead,
    so inside the model build whatever the machine's load."""
    p = subprocess.Popen([sys.executable, "-c", DRIVER, str(out)], stdin=subprocess.PIPE,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    models, wrote = 0, False
    for line in p.stderr:
        if line.startswith("model "):
            models = int(line.split()[1])
            try:
                p.stdin.write("go\n")
                p.stdin.flush()
            except BrokenPipeError:         # it stopped already
                pass
            if sig is not None and models == at_model:
                time.sleep(0.02)            # into model N's CasADi work (where the handler's exception was lost)
                p.send_signal(sig)          # and before model N + 1, which waits for its go-ahead
        wrote |= line.strip() == "write"
    return p.wait(timeout=300), models, wrote


def test_codegen_stops_on_every_signal_during_the_model_build(tmp_path):
    rc, n_models, wrote = _run(tmp_path / "clean")
    assert rc == 0 and wrote and n_models >= 4
    for at in sorted({1, 2, n_models // 2, n_models - 1}):   # each with a model after it
        for sig, code in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
            out = tmp_path / f"out{at}_{sig.name}"
            rc, _, wrote = _run(out, sig, at)
            assert rc == code, (at, sig.name, rc)
            assert not wrote and not out.exists(), (at, sig.name)


# --- the mechanism, in-process ---------------------------------------------------------------------------
def test_a_signal_inside_is_acted_on_at_the_next_checkpoint():
    seen = []
    with interrupt.deferred():
        os.kill(os.getpid(), signal.SIGINT)
        seen.append("after the signal")        # not raised inside (where CasADi would swallow it)
        with pytest.raises(KeyboardInterrupt):
            interrupt.checkpoint()
        interrupt.checkpoint()                 # acted on once
    assert seen == ["after the signal"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_signal_at_the_end_of_the_block_is_raised_there_with_the_previous_handler():
    got = []

    def term(signum, frame):
        got.append(signum)
        raise SystemExit(128 + signum)
    old = signal.signal(signal.SIGTERM, term)
    try:
        with pytest.raises(SystemExit) as e:
            with interrupt.deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                assert not got
        assert e.value.code == 143 and got == [signal.SIGTERM]
        assert signal.getsignal(signal.SIGTERM) is term
    finally:
        signal.signal(signal.SIGTERM, old)


def test_an_ignored_signal_stays_ignored():
    old = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        with interrupt.deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            interrupt.checkpoint()
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, old)
