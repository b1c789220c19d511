"""A master's trial in one native loop: the plants' FMI calls and the blocks' compiled kernels.

The master's Python loop costs a few microseconds per component and step around work that is
often smaller (study A's five blocks do about 13 us of arithmetic a step; the master around
them spends as much again). When the plants can be batched (:mod:`cosim.fmi_batch`) the
master hands the trial to ``native/trial_loop.c``: the same steps, in the same order, on the
same buffers, with each block's :mod:`compiled kernel <cosim.kernels>` called in place of
``update``; what is computed does not change. Whatever the loop does not do itself it hands
back to Python (:class:`Stop`), which does it exactly as the Python loop does and resumes the
loop there: a block without a kernel (or whose kernel asks for Python), an FMI call that
fails, a block output that is not finite. So errors, messages and results are those of the
Python loop.
"""

from __future__ import annotations

import ctypes
import enum
import functools

import numpy as np

from .compiled import build_library
from .fmi_batch import PlantBatch, _library as _batch_library
from .paths import cache_dir, package_path

__all__ = ["Stop", "NativeLoop", "available"]


class Stop(enum.IntEnum):
    """Why ``loop_run`` returned (enum Stop in trial_loop.c)."""
    DONE = 0
    RUN_IN_PYTHON = 1
    READ_FAILED = 2
    NOT_FINITE = 3
    STEP_FAILED = 4


class _Copy(ctypes.Structure):
    _fields_ = [("destination", ctypes.c_void_p), ("source", ctypes.c_void_p), ("size", ctypes.c_long),
                ("scaled", ctypes.c_int), ("factor", ctypes.c_double), ("offset", ctypes.c_double)]


class _Action(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("ratio", ctypes.c_long), ("copies", ctypes.c_void_p),
                ("n_copies", ctypes.c_long), ("plant", ctypes.c_void_p), ("write", ctypes.c_int),
                ("what", ctypes.c_void_p), ("status", ctypes.c_void_p), ("kernel", ctypes.c_void_p),
                ("ports", ctypes.c_void_p), ("sizes", ctypes.c_void_p)]


class _Record(ctypes.Structure):
    _fields_ = [("destination", ctypes.c_void_p), ("source", ctypes.c_void_p), ("bytes", ctypes.c_long)]


class _Loop(ctypes.Structure):
    _fields_ = [("n_actions", ctypes.c_long), ("actions", ctypes.c_void_p), ("times", ctypes.c_void_p),
                ("steps", ctypes.c_long), ("h", ctypes.c_double), ("floats", ctypes.c_void_p),
                ("n_floats", ctypes.c_long), ("n_records", ctypes.c_long), ("records", ctypes.c_void_p),
                ("copies", ctypes.c_void_p), ("n_copies", ctypes.c_long), ("n_plants", ctypes.c_long),
                ("plants", ctypes.c_void_p), ("what", ctypes.c_void_p), ("status", ctypes.c_void_p),
                ("failed", ctypes.c_long)]


_KINDS = {"read": 0, "kernel": 1, "python": 2}


@functools.cache
def _library():
    """trial_loop.c compiled after fmi_batch.c, or None without a C compiler."""
    if _batch_library() is None:
        return None
    source = "\n".join(package_path("cosim", "native", name).read_text()
                       for name in ("fmi_batch.c", "trial_loop.c"))
    library = ctypes.CDLL(str(build_library("trial_loop", source, cache_dir() / "compiled")))
    library.loop_run.restype = ctypes.c_long
    library.loop_run.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_long]
    return library


def available() -> bool:
    return _library() is not None


def _copies(links) -> ctypes.Array:
    """(destination, source, scale) connections as the C loop's Copy array."""
    return (_Copy * len(links))(*(
        _Copy(destination.ctypes.data, source.ctypes.data, destination.size, scale is not None,
              *(scale or (1.0, 0.0)))
        for destination, source, scale in links))


class NativeLoop:
    """One trial's loop. ``actions``: in evaluation order, dicts with ``kind`` ("read",
    "kernel" or "python"), ``ratio``, ``copies`` [(destination, source, scale)] and, for a
    read, ``batch`` (a :class:`PlantBatch` of one plant) and ``write``; for a kernel, the
    ``block`` and its ``ports`` (arrays: its inputs and outputs). ``records``: [(array of
    rows, buffer)]; ``step_copies`` and ``plants`` (a :class:`PlantBatch`): what is carried
    and stepped at each step."""

    def __init__(self, actions, times: np.ndarray, h: float, floats: np.ndarray, records,
                 step_copies, plants: PlantBatch):
        self._keep = [times, floats, records]  # (everything C points at stays alive)
        self.actions = actions
        self._actions = (_Action * len(actions))()
        for i, spec in enumerate(actions):
            self._describe(i, spec)
        self.plants = plants
        self._records = (_Record * len(records))(*(
            _Record(rows.ctypes.data, buffer.ctypes.data, buffer.nbytes) for rows, buffer in records))
        self._step_copies = _copies(step_copies)
        what, status = plants._flags
        self._loop = _Loop(len(actions), ctypes.addressof(self._actions), times.ctypes.data,
                           len(times) - 1, h, floats.ctypes.data, floats.size, len(records),
                           ctypes.addressof(self._records), ctypes.addressof(self._step_copies),
                           len(step_copies), len(plants.plants), ctypes.addressof(plants._calls),
                           what, status, -1)
        self._k, self._action = ctypes.c_long(), ctypes.c_long()
        self._run = functools.partial(_library().loop_run, ctypes.addressof(self._loop),
                                      ctypes.addressof(self._k), ctypes.addressof(self._action))

    def _describe(self, i: int, spec: dict) -> None:
        a = self._actions[i]
        copies = _copies(spec["copies"])
        spec["_alive"] = [copies]  # (what the C structures point at)
        a.kind, a.ratio = _KINDS[spec["kind"]], spec["ratio"]
        a.copies, a.n_copies = ctypes.addressof(copies), len(copies)
        if spec["kind"] == "read":
            batch = spec["batch"]
            a.plant, a.write = ctypes.addressof(batch._calls), int(spec["write"])
            a.what, a.status = batch._flags
        elif spec["kind"] == "kernel":
            self.fetch_kernel(i)

    def fetch_kernel(self, i: int) -> None:
        """(Re)read action ``i``'s kernel from its block (at the start, and after the block
        ran in Python)."""
        spec, a = self.actions[i], self._actions[i]
        kernel = spec["block"].kernel()
        if kernel is None:  # (it has none now: it runs in Python from here on)
            spec["kind"], a.kind = "python", _KINDS["python"]
            return
        arrays = [*spec["ports"], *kernel.arrays]
        ports = (ctypes.c_void_p * len(arrays))(*(x.ctypes.data for x in arrays))
        sizes = (ctypes.c_int64 * len(arrays))(*(x.size for x in arrays))
        spec["_alive"][1:] = [kernel, arrays, ports, sizes]
        a.kernel, a.ports, a.sizes = kernel.function.address, ctypes.addressof(ports), ctypes.addressof(sizes)

    def run(self, k: int, action: int, stop: int) -> tuple[Stop, int, int]:
        """Run from ``action`` of point ``k`` to point ``stop`` (not included): why it stopped,
        and where (the point, and the action; ``len(actions)``: the blocks' finite check)."""
        self._k.value, self._action.value = k, action
        why = self._run(stop)
        return Stop(why), self._k.value, self._action.value

    @property
    def failed_plant(self) -> int:
        """The plant of the batch whose step failed (after Stop.STEP_FAILED)."""
        return self._loop.failed
