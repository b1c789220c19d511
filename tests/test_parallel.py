"""Worker processes (cosim.parallel): results in task order, progress, errors and crashes
reported in the parent."""

import os
import subprocess
import sys

import pytest

from cosim.parallel import WorkerDied, run_parallel


def square(x, report):
    report(("started", x))
    return x * x


def crash_on_two(x, report):
    if x == 2:
        os._exit(3)  # a worker killed mid-task
    return x


def refuse(x, report):
    raise ValueError(f"cannot take {x}")


def test_results_come_back_in_task_order_with_the_progress():
    events = []
    values, interrupted = run_parallel(square, [(1,), (2,), (3,), (4,)], 2, lambda i, e: events.append((i, e)))
    assert values == [1, 4, 9, 16] and not interrupted
    assert sorted(events) == [(i, ("started", i + 1)) for i in range(4)]


def test_an_exception_in_a_worker_is_raised_in_the_parent():
    with pytest.raises(ValueError, match="cannot take 1"):
        run_parallel(refuse, [(1,)], 2)


def test_a_worker_that_dies_without_a_result_is_an_error():
    with pytest.raises(RuntimeError, match="without handing its result over.*3"):
        run_parallel(crash_on_two, [(1,), (2,)], 2)


CRASH_WHILE_ANOTHER_RUNS = """
import os, time
from cosim.parallel import WorkerDied, run_parallel

def task(x, report):
    if x == 0:
        report("a small event")  # the parent is slow to take it (below), so ...
        report(bytes(5_000_000))  # ... this long write is still going on when ...
        time.sleep(0.3)
        os._exit(3)  # ... the worker is killed
    time.sleep(0.6)  # the other worker hands its result over after that
    return x

try:
    run_parallel(task, [(0,), (1,)], 2, lambda index, event: time.sleep(1.0))
except RuntimeError as error:
    print(error)
"""


def test_a_worker_killed_mid_write_does_not_hang_the_others():
    # (in a process of its own: were the run to hang, the test fails at the timeout)
    result = subprocess.run([sys.executable, "-c", CRASH_WHILE_ANOTHER_RUNS], capture_output=True,
                            text=True, timeout=120)
    assert "without handing its result over (exit codes 3, 0)" in result.stdout, result.stderr


def test_keep_going_returns_each_failure_in_its_slot_and_runs_the_rest():
    values, interrupted = run_parallel(crash_on_two, [(1,), (2,), (3,), (4,)], 2, keep_going=True)
    assert not interrupted and [values[0], values[2], values[3]] == [1, 3, 4]
    assert isinstance(values[1], WorkerDied) and "task 2" in str(values[1]) and "exit code 3" in str(values[1])
    values, _ = run_parallel(refuse, [(1,), (2,)], 1, keep_going=True)
    assert [str(v) for v in values] == ["cannot take 1", "cannot take 2"]


def segfault(x, report):
    if x == 1:
        import ctypes
        ctypes.string_at(0)  # a crash in native code
    return x


def test_a_worker_killed_by_a_signal_is_named_with_it():
    values, _ = run_parallel(segfault, [(1,), (2,)], 2, keep_going=True)
    assert values[1] == 2 and "killed by SIGSEGV" in str(values[0])


ORPHANED = """
import os, sys, time
from cosim.parallel import WorkerDied, run_parallel

def task(x, report):
    print(os.getpid(), flush=True)
    time.sleep(600)

run_parallel(task, [(0,), (1,)], 2)
"""


def test_workers_die_with_their_parent():
    """SIGKILL of the parent (nothing it could catch): both workers are gone within 5 s."""
    import signal
    import time

    parent = subprocess.Popen([sys.executable, "-c", ORPHANED], stdout=subprocess.PIPE, text=True)
    workers = []
    while len(workers) < 2:  # (a loaded machine once gave a blank line first: skip such lines)
        line = parent.stdout.readline()
        assert line, "the parent ended before both workers had started"
        if line.strip().isdigit():
            workers.append(int(line))
    parent.kill()
    parent.wait(30)
    deadline = time.monotonic() + 5
    while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    alive = [pid for pid in workers if _alive(pid)]
    for pid in alive:
        os.kill(pid, signal.SIGKILL)
    assert not alive


def _alive(pid: int) -> bool:
    """Running (not a zombie: an orphan's zombie is reaped by init)."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
