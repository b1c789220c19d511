"""Independent runs in worker processes, with progress and Ctrl-C as a study needs them.

:func:`run_parallel` calls ``function(*task, report)`` for each task in one of ``workers``
processes and returns the results in task order. ``report(event)`` in a worker hands
``event`` to ``on_progress`` in the parent (for a progress bar).

Each worker talks to the parent over a pipe of its own, and the parent hands out the tasks
one at a time: no lock is shared between processes, so a worker that dies (killed, crashed)
cannot block the others (with one shared queue, a worker killed while writing to it held
its lock for ever and the run hung).

Ctrl-C or SIGTERM (a KeyboardInterrupt in the parent) is passed on to every worker as
SIGINT, where it is a KeyboardInterrupt as in a run of one process: the function ends its
run early and returns what it finished (a worker takes no further task, and ignores any
further signal while it hands its result over). The parent collects those results and
returns them; tasks that never started give None. An exception in a worker is raised in
the parent after every worker has stopped; a worker that dies without a result is a
:class:`WorkerDied` (a RuntimeError). With ``keep_going=True`` neither is raised: the
failed task's slot holds the exception and the other tasks run on.

A worker dies with its parent (Linux: the parent-death signal; elsewhere it sees its pipe
close): a parent killed with SIGKILL leaves no worker behind holding the caller's terminal
or pipes. Each worker closes the parent's ends of the pipes it inherited, its own and the
earlier workers', so that the parent's death reads as the end of its pipe.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections import deque
from multiprocessing.connection import Connection, wait
from typing import Callable

from threadpoolctl import threadpool_limits

from .interrupt import deferred
from .processes import die_with_parent, how_it_ended

__all__ = ["run_parallel", "WorkerDied"]

_MISSING = object()  # (a task that never ran, or whose worker died)


class WorkerDied(RuntimeError):
    """A worker process ended without handing its task's result over (killed, crashed)."""


def _interrupt_once(signum, frame):
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _worker(function, parent: Connection, inherited: list[Connection], parent_pid: int) -> None:
    die_with_parent(parent_pid)
    for connection in inherited:
        connection.close()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _interrupt_once)
    # The processes are the parallelism: BLAS threads on top of them would compete for the
    # same cores (measured: the convergence report's two laws took 19 s instead of 7 s).
    threadpool_limits(1)
    try:
        while (item := parent.recv()) is not None:
            index, task = item
            try:
                value = function(*task, lambda event: parent.send(("progress", index, event)))
            except KeyboardInterrupt:
                return  # interrupted outside the function's own handling: nothing to hand over
            except BaseException as exc:  # noqa: BLE001 - handed to the parent to raise
                parent.send(("error", index, exc))
                continue  # (the parent answers with the next task, or None to stop)
            parent.send(("result", index, value))
            if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
                return  # interrupted during the task: take no further one
    except KeyboardInterrupt:
        return


def _hand_next(connection: Connection, todo: deque) -> None:
    try:
        connection.send(todo.popleft() if todo else None)
    except (BrokenPipeError, ConnectionResetError):
        pass  # (the worker has died: its end of the pipe reads as closed)


def run_parallel(function: Callable, tasks: list[tuple], workers: int,
                 on_progress: Callable[[int, object], None] | None = None,
                 keep_going: bool = False) -> tuple[list, bool]:
    """``function(*task, report)`` for every task in ``workers`` processes: (results in task
    order, None where a task did not run; whether the run was interrupted). ``keep_going``:
    a task that raised, or whose worker died (:class:`WorkerDied`), has its exception as its
    result instead of it being raised."""
    context = multiprocessing.get_context("fork")
    todo = deque(enumerate(tasks))
    processes, connections = [], []
    running_task: dict[Connection, int] = {}
    for _ in range(max(1, min(workers, len(tasks)))):
        ours, theirs = context.Pipe()
        process = context.Process(target=_worker, args=(function, theirs, [ours, *connections], os.getpid()),
                                  daemon=True)
        process.start()
        theirs.close()  # (so that the worker's death reads as the end of the pipe)
        processes.append(process)
        connections.append(ours)
        if todo:
            running_task[ours] = todo[0][0]
        _hand_next(ours, todo)
    values, error, running = [_MISSING] * len(tasks), None, list(connections)
    process_of = dict(zip(connections, processes))
    with deferred(raise_after=False) as received:  # signals are noted here, not raised
        forwarded = False
        while running:
            if received and not forwarded:
                forwarded = True
                todo.clear()
                for process in processes:
                    if process.is_alive():
                        os.kill(process.pid, signal.SIGINT)
            for connection in wait(running, timeout=0.2):
                try:
                    kind, index, payload = connection.recv()
                except (EOFError, OSError):  # the worker has ended (or died mid-message)
                    running.remove(connection)
                    index = running_task.pop(connection, None)
                    if keep_going and index is not None and values[index] is _MISSING and not received:
                        process = process_of[connection]
                        process.join()
                        values[index] = WorkerDied(f"the worker process running task {index + 1} died "
                                                   f"({how_it_ended(process.exitcode)})")
                    continue
                if kind == "progress" and on_progress is not None:
                    on_progress(index, payload)
                elif kind in ("result", "error"):
                    if kind == "result" or keep_going:
                        values[index] = payload
                    else:  # raised once every worker has stopped; no task is started after it
                        error = error or payload
                        todo.clear()
                    running_task.pop(connection, None)
                    if todo:
                        running_task[connection] = todo[0][0]
                    _hand_next(connection, todo)
        interrupted = bool(received)
    for process, connection in zip(processes, connections):
        process.join()
        connection.close()
    if error is not None:
        raise error
    if keep_going and not interrupted:
        values = [WorkerDied("not run: every worker process had died") if v is _MISSING else v for v in values]
    if not interrupted and any(v is _MISSING for v in values):
        codes = ", ".join(str(p.exitcode) for p in processes)
        raise WorkerDied(f"a worker process ended without handing its result over (exit codes {codes})")
    return [None if v is _MISSING else v for v in values], interrupted
