"""Several Co-Simulation plants set, stepped and read in one call, by a small C loop.

For a light FMU the Python around each FMI call (and ctypes' own cost per call) is as large
as the FMU's work: study A's patient FMU steps in about 1 us, and its plant adapter's get,
set and step cost about 7 us more. :class:`PlantBatch` hands a list of open plants to a C
loop (``native/fmi_batch.c``) that makes the same FMI calls, in the same order, on the same
buffers, for all of them in one ctypes call; what is computed does not change. The loop
stops at the first call that fails (discard or worse, a requested termination, an output
that is NaN or Inf) and the plant then raises its own error, naming the plant, variable and
time; :attr:`PlantBatch.failed` says which plant of the batch it was.

The loop is compiled once by gcc into the per-user cache (as :mod:`cosim.compiled` does). A
Model Exchange plant, or one with ports that are not Real, cannot be batched
(:func:`batchable`); nor can any plant where no C compiler is found: the masters then make
the calls one plant at a time, as before.
"""

from __future__ import annotations

import ctypes
import functools

from .compiled import native_library
from .plant import Plant

__all__ = ["PlantBatch", "batchable"]

_CALLS = ("set", "step", "get", "not finite")  # enum Call in fmi_batch.c


class _PlantCalls(ctypes.Structure):
    """``Plant`` in fmi_batch.c."""
    _fields_ = [("instance", ctypes.c_void_p), ("version", ctypes.c_int), ("write", ctypes.c_int),
                ("get", ctypes.c_void_p), ("set", ctypes.c_void_p), ("step", ctypes.c_void_p),
                ("in_refs", ctypes.c_void_p), ("out_refs", ctypes.c_void_p),
                ("n_in", ctypes.c_size_t), ("n_out", ctypes.c_size_t),
                ("v_in", ctypes.c_size_t), ("v_out", ctypes.c_size_t),
                ("in_values", ctypes.c_void_p), ("out_values", ctypes.c_void_p),
                ("event", ctypes.c_void_p), ("terminate", ctypes.c_void_p), ("early", ctypes.c_void_p),
                ("last_time", ctypes.c_void_p)]


@functools.cache
def _library():
    """The compiled loop, or None without a C compiler."""
    library = native_library("fmi_batch")
    if library is None:
        return None
    for name, args in (("batch_step", [ctypes.c_double, ctypes.c_double]), ("batch_read", [ctypes.c_int])):
        function = getattr(library, name)
        function.restype = ctypes.c_long
        function.argtypes = [ctypes.c_long, ctypes.c_void_p, *args, ctypes.c_void_p, ctypes.c_void_p]
    return library


def batchable(plants: list[Plant]) -> bool:
    """Whether these (open) plants can be batched: all Co-Simulation with Real ports only,
    and the C loop is available."""
    return all(p.fmi_calls is not None for p in plants) and _library() is not None


class PlantBatch:
    """``plants`` (open, :func:`batchable`) set, stepped and read in one C call each;
    ``write[i]``: :meth:`step` sets plant i's inputs before stepping it."""

    def __init__(self, plants: list[Plant], write: list[bool]):
        self.plants = list(plants)
        self.failed: int | None = None
        self._calls = (_PlantCalls * len(plants))(
            *(_PlantCalls(write=int(w), **p.fmi_calls) for p, w in zip(plants, write)))
        self._what, self._status = ctypes.c_int(), ctypes.c_int()
        self._flags = (ctypes.addressof(self._what), ctypes.addressof(self._status))
        arguments = (len(plants), ctypes.addressof(self._calls))
        self._step = functools.partial(_library().batch_step, *arguments)
        self._read = functools.partial(_library().batch_read, *arguments)

    def step(self, t: float, h: float) -> None:
        """Set the inputs (where ``write``) and step every plant from ``t`` by ``h``."""
        i = self._step(t, h, *self._flags)
        if i >= 0:
            self.raise_failure(i, t)

    def read(self, t: float, write: bool = False) -> None:
        """Set every plant's inputs (if ``write``), then get its outputs, checked finite."""
        i = self._read(int(write), *self._flags)
        if i >= 0:
            self.raise_failure(i, t)

    def raise_failure(self, i: int, t: float):
        """Have plant ``i`` raise its own error for the call the loop stopped at (also the
        native loop's, cosim.native_loop, which shares this batch's flags)."""
        self.failed = i
        call, status = _CALLS[self._what.value], self._status.value
        if call == "step":
            self.plants[i].check_step(status, t)
        else:
            self.plants[i].check_read(call, status, t)
        raise AssertionError(f"fmi_batch reported plant {i}'s {call} as failed, but it did not")
