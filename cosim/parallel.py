"""Independent runs in worker processes, with progress and Ctrl-C as a study needs them.

:func:`run_parallel` calls ``function(*task, report)`` for each task in one of ``workers``
processes and returns the results in task order. ``report(event)`` in a worker hands
``event`` to ``on_progress`` in the parent (for a progress bar).

Ctrl-C or SIGTERM (a KeyboardInterrupt in the parent) is passed on to every worker as
SIGINT, where it is a KeyboardInterrupt as in a run of one process: the function ends its
run early and returns what it finished (a worker takes no further task, and ignores any
further signal while it hands its result over). The parent collects those results and
returns them; tasks that never started give None. An exception in a worker is raised in
the parent after every worker has stopped; a worker that dies without a result (killed,
crashed) is a RuntimeError.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import signal
from typing import Callable

from threadpoolctl import threadpool_limits

from .interrupt import deferred

__all__ = ["run_parallel"]

_MISSING = object()  # (a task that never ran, or whose worker died)


def _interrupt_once(signum, frame):
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _worker(function, tasks, results) -> None:
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _interrupt_once)
    # The processes are the parallelism: BLAS threads on top of them would compete for the
    # same cores (measured: the convergence report's two laws took 19 s instead of 7 s).
    threadpool_limits(1)
    try:
        while True:
            item = tasks.get()
            if item is None:
                return
            index, task = item
            try:
                value = function(*task, lambda event: results.put(("progress", index, event)))
            except KeyboardInterrupt:
                return  # interrupted outside the function's own handling: nothing to hand over
            except BaseException as exc:  # noqa: BLE001 - handed to the parent to raise
                results.put(("error", index, exc))
                return
            results.put(("result", index, value))
            if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
                return  # interrupted during the task: take no further one
    except KeyboardInterrupt:
        return
    finally:
        results.put(("done", None, None))


def run_parallel(function: Callable, tasks: list[tuple], workers: int,
                 on_progress: Callable[[int, object], None] | None = None) -> tuple[list, bool]:
    """``function(*task, report)`` for every task in ``workers`` processes: (results in task
    order, None where a task did not run; whether the run was interrupted)."""
    context = multiprocessing.get_context("fork")
    pending, results = context.Queue(), context.Queue()
    for index, task in enumerate(tasks):
        pending.put((index, task))
    processes = [context.Process(target=_worker, args=(function, pending, results), daemon=True)
                 for _ in range(max(1, min(workers, len(tasks))))]
    for _ in processes:
        pending.put(None)
    for process in processes:
        process.start()
    values, error, running = [_MISSING] * len(tasks), None, len(processes)
    with deferred(raise_after=False) as received:  # signals are noted here, not raised
        forwarded = False
        while running:
            if received and not forwarded:
                forwarded = True
                for process in processes:
                    if process.is_alive():
                        os.kill(process.pid, signal.SIGINT)
            try:
                kind, index, payload = results.get(timeout=0.2)
            except queue.Empty:
                if not any(p.is_alive() for p in processes):
                    break  # (a worker killed without saying done)
                continue
            if kind == "progress" and on_progress is not None:
                on_progress(index, payload)
            elif kind == "result":
                values[index] = payload
            elif kind == "error" and error is None:
                error = payload
            elif kind == "done":
                running -= 1
        interrupted = bool(received)
    for process in processes:
        process.join()
    if error is not None:
        raise error
    if not interrupted and any(v is _MISSING for v in values):
        codes = ", ".join(str(p.exitcode) for p in processes)
        raise RuntimeError(f"a worker process ended without handing its result over (exit codes {codes})")
    return [None if v is _MISSING else v for v in values], interrupted
