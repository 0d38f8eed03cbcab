"""One interruption path for long runs.

Inside :func:`deferred`, the first Ctrl-C (SIGINT) does not raise: it sets a flag that the
running loop polls after every step (a co-simulation step, an accepted integration step);
the loop then stops, keeps every row computed, writes its summary and reports the status
``"interrupted at t = ... s"`` (the command-line interface exits with status 130).  A second
Ctrl-C raises ``KeyboardInterrupt`` at once (exit status 130, what is already written
stays).  Outside :func:`deferred` (and in threads other than the main one, or when SIGINT
is ignored) nothing changes.
"""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager

__all__ = ["Interrupt", "deferred", "interrupted_status"]

NOTE = ("flexase: interrupt: stopping after the current step and keeping what is computed "
        "(Ctrl-C again to abort)")


class Interrupt:
    """The flag of a deferred interruption; calling it returns whether one was requested."""

    def __init__(self):
        self.requested = False

    def __call__(self) -> bool:
        return self.requested


class _Handler:
    def __init__(self):
        self.flag = Interrupt()

    def __call__(self, signum, frame):
        if self.flag.requested:
            raise KeyboardInterrupt
        self.flag.requested = True
        print(f"\n{NOTE}", file=sys.stderr, flush=True)


@contextmanager
def deferred():
    """Context in which a first SIGINT only sets the yielded :class:`Interrupt` flag.

    Nested uses share the outer flag.
    """
    if threading.current_thread() is not threading.main_thread():
        yield Interrupt()
        return
    current = signal.getsignal(signal.SIGINT)
    if isinstance(current, _Handler):
        yield current.flag
        return
    if current is signal.SIG_IGN:
        yield Interrupt()
        return
    handler = _Handler()
    signal.signal(signal.SIGINT, handler)
    try:
        yield handler.flag
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler if current is None else current)


def interrupted_status(t: float) -> str:
    """The status of a run interrupted at time ``t`` [s]."""
    return f"interrupted at t = {t:.6g} s"
