"""Ctrl-C and SIGTERM: stop a run between steps, never in the middle of writing its results.

The command line turns SIGTERM into the same KeyboardInterrupt as Ctrl-C
(:func:`terminate_as_interrupt`); code that writes a set of result files that belong
together holds both signals back until the set is complete (:func:`deferred`).
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["terminate_as_interrupt", "deferred"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


@contextmanager
def terminate_as_interrupt():
    """Within the block, SIGTERM raises KeyboardInterrupt as Ctrl-C does."""
    if not _in_main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def deferred(raise_after: bool = True):
    """Hold Ctrl-C and SIGTERM back until the block is done, then raise KeyboardInterrupt
    (or, with ``raise_after=False``, leave the caller to look at the yielded list of the
    signals received)."""
    received: list[int] = []
    if not _in_main_thread():
        yield received
        return
    previous = {s: signal.signal(s, lambda signum, frame: received.append(signum)) for s in _SIGNALS}
    try:
        yield received
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if received and raise_after:
        raise KeyboardInterrupt(signal.Signals(received[0]).name)
