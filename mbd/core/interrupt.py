"""Ctrl-C (SIGINT) and SIGTERM during CasADi work: noted when they arrive, acted on between steps.

CasADi's wrappers call back into Python while they match an argument's type (``.shape``) and swallow
any exception raised there. A signal handler that raises (Python's KeyboardInterrupt, the command
line's SystemExit(143) for SIGTERM) may run inside such a call: its exception was lost and the run
went on to write its output. Inside :func:`deferred` the handlers only note the signal; at the next
:func:`checkpoint` (between the steps of the work, and when the block ends) the handler that was
installed before runs, as if the signal had arrived there.
"""
from __future__ import annotations

import contextlib
import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_previous: dict = {}        # signal -> the handler before the outermost deferred block
_pending: list[int] = []    # signals noted and not acted on yet


def _note(signum, frame) -> None:
    _pending.append(signum)


def _act(signum: int, handler) -> None:
    if handler == signal.SIG_IGN:
        return
    if handler in (signal.SIG_DFL, None):       # the default action (ends the process)
        signal.signal(signum, signal.SIG_DFL)
        signal.raise_signal(signum)
        return
    handler(signum, None)


def checkpoint() -> None:
    """Act on a signal noted since the last checkpoint (raises what its handler raises)."""
    if _pending and _previous:
        signum = _pending.pop(0)
        _pending.clear()
        _act(signum, _previous[signum])


@contextlib.contextmanager
def deferred():
    """Signals noted inside, acted on at checkpoints and at the end (no-op outside the main thread, where
    Python runs no handler, and inside an outer block)."""
    if _previous or threading.current_thread() is not threading.main_thread():
        yield
        return
    _previous.update({s: signal.getsignal(s) for s in SIGNALS})
    _pending.clear()
    try:
        for s in SIGNALS:
            signal.signal(s, _note)
        yield
    finally:
        before = dict(_previous)
        _previous.clear()
        for s, h in before.items():
            signal.signal(s, signal.SIG_DFL if h is None else h)   # None: set outside Python
        pending, _pending[:] = _pending[:1], []
    for signum in pending:
        _act(signum, before[signum])
