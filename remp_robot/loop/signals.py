"""SIGTERM and SIGHUP end a run the way Ctrl-C does.

Inside :func:`interrupt_on_signals` the two signals raise :class:`Terminated` (a
``KeyboardInterrupt``) in the main thread, so the same ``except KeyboardInterrupt`` that
stops the arm and closes the session on Ctrl-C handles a ``kill``, a closed terminal or
a supervisor's stop too.  The previous handlers come back on exit.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Iterator

SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """The process was asked to stop by a signal (its name is the message)."""


def _raise(signum: int, frame) -> None:
    raise Terminated(signal.Signals(signum).name)


@contextmanager
def interrupt_on_signals(signals=SIGNALS) -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may set handlers; elsewhere the process's own apply
        return
    old = {s: signal.signal(s, _raise) for s in signals}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def stopped_by(e: KeyboardInterrupt) -> str:
    """``Ctrl-C`` or the signal's name, for the one line that says why the run ended."""
    return str(e) if isinstance(e, Terminated) else "Ctrl-C"
