"""Ctrl-C and SIGTERM: stop a run between steps, never in the middle of writing its results.

The command line turns SIGTERM into the same KeyboardInterrupt as Ctrl-C
(:func:`terminate_as_interrupt`); code that writes a set of result files that belong
together holds both signals back until the set is complete (:func:`deferred`).

Python acts on a signal only between its own instructions: inside a C call that never
returns (an FMU whose ``doStep`` hangs) Ctrl-C and SIGTERM would go unheeded for ever.
:func:`stoppable_when_stuck` watches for that and ends the process after a grace period.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from contextlib import contextmanager

__all__ = ["terminate_as_interrupt", "deferred", "stoppable_when_stuck"]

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


STUCK_MESSAGE = ("interrupted while a call into native code (an FMU?) did not return for {grace:g} s: "
                 "stopped at once; results not yet written are lost (an FMU you do not trust can "
                 "run with --isolate)")


@contextmanager
def stoppable_when_stuck(grace: float = 5.0):
    """Within the block, a Ctrl-C or SIGTERM that Python cannot act on (the main thread stays
    at the same instruction for ``grace`` seconds: it is inside a C call) ends the process
    with exit status 130 and a message. A thread reads the signals from Python's wakeup file
    descriptor and looks at where the main thread is."""
    if not _in_main_thread():
        yield
        return
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    try:
        previous = signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    except ValueError:
        os.close(read_end)
        os.close(write_end)
        yield
        return
    done = threading.Event()
    watcher = threading.Thread(target=_watch, args=(read_end, done, grace), daemon=True, name="stuck-watch")
    watcher.start()
    try:
        yield
    finally:
        done.set()
        signal.set_wakeup_fd(previous)
        os.write(write_end, b"\0")  # (wakes the watcher, which sees done and ends)
        watcher.join()
        os.close(read_end)
        os.close(write_end)


def _watch(read_end: int, done: threading.Event, grace: float) -> None:
    main = threading.main_thread().ident
    while True:
        received = os.read(read_end, 64)
        if done.is_set() or not received:
            return
        if not set(received) & {s.value for s in _SIGNALS}:
            continue
        where = _position(main)
        if not done.wait(grace) and where is not None and _position(main) == where:
            sys.stderr.write(STUCK_MESSAGE.format(grace=grace) + "\n")
            sys.stderr.flush()
            os._exit(130)


def _position(thread: int):
    """Where ``thread`` is: its innermost frame and instruction (the frame object itself, held,
    so that a new frame cannot take its place; frames compare by identity)."""
    frame = sys._current_frames().get(thread)
    return None if frame is None else (frame, frame.f_lasti)
