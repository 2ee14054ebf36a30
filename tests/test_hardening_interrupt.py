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

# `mbd codegen --no-build --out OUT` after the imports; the instant the output is written is printed
DRIVER = """
import sys, time
import mbd.codegen.generate as g
from mbd.app import cli
write_tree = g.write_tree
def stamped(files, out):
    print(f"write {time.monotonic()!r}", file=sys.stderr, flush=True)
    return write_tree(files, out)
g.write_tree = stamped
print("ready", flush=True)
sys.exit(cli.main(["codegen", "--no-build", "--out", sys.argv[1]]))
"""


def _run(out, sig=None, after_s=0.0):
    """(exit code, instant the signal was sent or None, instant the output was written or None)."""
    p = subprocess.Popen([sys.executable, "-c", DRIVER, str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    assert p.stdout.readline().strip() == "ready"
    t0 = time.monotonic()
    sent = None
    if sig is not None:
        time.sleep(after_s)
        if p.poll() is None:
            p.send_signal(sig)
            sent = time.monotonic()
    _, err = p.communicate(timeout=300)
    wrote = [float(line.split()[1]) for line in err.splitlines() if line.startswith("write ")]
    return p.returncode, sent, (wrote[0] if wrote else None), t0


def test_codegen_stops_on_every_signal_during_the_model_build(tmp_path):
    rc, _, wrote, t0 = _run(tmp_path / "clean")
    assert rc == 0 and wrote is not None
    build_s = wrote - t0                     # the model build: from main() to writing the tree
    early = 0
    for i, frac in enumerate((0.02, 0.15, 0.3, 0.45, 0.6, 0.75, 0.9)):
        for sig, code in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
            out = tmp_path / f"out{i}_{sig.name}"
            rc, sent, wrote, _ = _run(out, sig, frac * build_s)
            assert sent is not None
            assert rc == code, (frac, sig.name, rc)
            if wrote is None or sent < wrote:      # sent during the model build: nothing written
                early += 1
                assert wrote is None and not out.exists(), (frac, sig.name)
    assert early >= 10     # most signals did land in the model build (the machine is shared: not all)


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
