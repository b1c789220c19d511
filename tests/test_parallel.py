"""Worker processes (cosim.parallel): results in task order, progress, errors and crashes
reported in the parent."""

import os

import pytest

from cosim.parallel import run_parallel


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
