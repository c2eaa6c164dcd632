"""Turn SIGINT and SIGTERM into :class:`~cdprfollow.errors.RunInterrupted` during a run.

Raising an exception (instead of dying) lets the run's ``finally`` blocks flush the log and
write a ``metrics.json`` that says the run was interrupted.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

from cdprfollow.errors import RunInterrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _raise(signum: int, frame: FrameType | None) -> None:
    raise RunInterrupted(signum, signal.Signals(signum).name)


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Within the block, SIGINT/SIGTERM raise :class:`RunInterrupted`.

    Outside the main thread (where Python cannot install handlers) the block runs unchanged.
    The previous handlers are restored on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Within the block, SIGINT/SIGTERM wait; the first one is raised again after it.

    For work a signal must not cut in two: a log flush (its rows written and counted) and the
    last words of an interrupted run (its ``metrics.json``). The Python-level handlers are
    swapped for one that only records the signal: blocking the signal in this thread
    (``pthread_sigmask``) would not do, since the kernel hands a process-directed signal to
    any thread that does not block it (BLAS's, a ROS executor's) and Python then runs the
    handler in the main thread all the same. Outside the main thread the block runs
    unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        pending.append(signum)

    previous = {s: signal.signal(s, hold) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if pending:
            signal.raise_signal(pending[0])
