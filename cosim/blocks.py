"""The block protocol: Python controller blocks the co-simulation master samples.

A block declares named input and output ports with their sizes, a sample time (a multiple
of the master's base step), whether its outputs depend on its inputs at the same instant
(direct feedthrough), keeps its own state, and exposes :meth:`Block.reset` for a new trial.
The master calls :meth:`Block.update` once per sample with the current input values and
holds the returned outputs until the next sample. Blocks never touch FMUs, so they can be
tested alone. Ports carry floats unless ``input_types`` / ``output_types`` say otherwise
("int", "bool", "string", "binary"; :mod:`cosim.port_types`). A block may also offer a
compiled form of its update (:meth:`Block.kernel`, :mod:`cosim.kernels`), which the master's
native loop calls instead, and a batched one for lockstep runs (:meth:`Block.batched`).

Example
-------
>>> import numpy as np
>>> class Gain(Block):
...     def __init__(self, k, n):
...         super().__init__(inputs={"e": n}, outputs={"u": n}, sample_time=0.001)
...         self.k = k
...     def update(self, t, inputs):
...         return {"u": self.k * inputs["e"]}
>>> Gain(2.0, 3).update(0.0, {"e": np.ones(3)})["u"]
array([2., 2., 2.])
"""

from __future__ import annotations

import operator
from typing import TYPE_CHECKING, Mapping

import numpy as np

from .port_types import KINDS, VALUE_TYPES, canonical_type, dtype_of, empty, kind_of

if TYPE_CHECKING:
    from .kernels import Kernel

__all__ = ["Block", "BatchedBlock", "PDController", "Constant", "Signal", "Table", "Sum"]


class Block:
    """Base class of controller blocks. Subclasses implement :meth:`update` (and :meth:`reset`)."""

    def __init__(self, inputs: Mapping[str, int], outputs: Mapping[str, int],
                 sample_time: float, feedthrough: bool = True,
                 input_types: Mapping[str, str] | None = None,
                 output_types: Mapping[str, str] | None = None):
        if not sample_time > 0:
            raise ValueError(f"{type(self).__name__}: sample time must be positive, not {sample_time}")
        self.inputs = self._sizes(inputs, "input")
        self.outputs = self._sizes(outputs, "output")
        self.input_types = self._types(inputs, input_types or {}, "input")
        self.output_types = self._types(outputs, output_types or {}, "output")
        self.sample_time = float(sample_time)
        self.feedthrough = feedthrough
        """True if the outputs at a sample depend on the inputs at that same sample."""

    def _sizes(self, ports, kind) -> dict[str, int]:
        """Port sizes as ints: any integer (numpy's too), not a bool, a float or zero."""
        sizes = {}
        for name, size in ports.items():
            try:
                sizes[name] = operator.index(size)
            except TypeError:
                sizes[name] = 0
            if isinstance(size, (bool, np.bool_)) or sizes[name] <= 0:
                raise ValueError(f"{type(self).__name__}: {kind} port {name!r} needs a positive "
                                 f"integer size, not {size!r}")
        return sizes

    def _types(self, ports, types, direction) -> dict[str, str]:
        for name, spec in types.items():
            if name not in ports or spec not in (*KINDS, *VALUE_TYPES):
                raise ValueError(f"{type(self).__name__}: {direction} type {name!r}: {spec!r} "
                                 f"(ports: {', '.join(ports)}; kinds: {', '.join(KINDS)}, or "
                                 "an FMI type)")
        return {name: types.get(name, "float") for name in ports}

    def reset(self) -> None:
        """Prepare for a new trial (clear per-trial state; learning blocks keep what they
        learnt). Called before every trial, the first one too."""

    def end_trial(self, trial: int) -> None:
        """Called after trial number ``trial`` (0, 1, ...) has ended, also one that ended
        early, with the block as the trial left it: where a learning block learns."""

    def update(self, t: float, inputs: Mapping[str, np.ndarray]) -> Mapping[str, np.ndarray]:
        """Outputs at sample time ``t`` from the inputs at ``t`` (if feedthrough) and the state."""
        raise NotImplementedError

    def initial_outputs(self) -> dict[str, np.ndarray]:
        """Outputs before the first sample (zeros, False or empty by default)."""
        return {name: empty(size, canonical_type(self.output_types[name]))
                for name, size in self.outputs.items()}

    def kernel(self) -> "Kernel | None":
        """The compiled form of :meth:`update` for the master's native loop
        (:mod:`cosim.kernels`), asked for at the start of every trial; None (the default):
        the block runs in Python."""
        return None

    def batched(self, blocks: list["Block"]) -> "BatchedBlock | None":
        """A :class:`BatchedBlock` that updates ``blocks`` (this one first: the same place in
        wirings run in lockstep, :mod:`cosim.lockstep`) together, or None if it cannot (then
        they are updated one by one). None unless a subclass offers one."""
        return None


class BatchedBlock:
    """Several instances of a block updated as one, for :mod:`cosim.lockstep`.

    ``update(t, inputs)`` gets each input port as an array of shape (instances, size), read
    only, and returns each output port so. It must compute for each row exactly what that
    instance's own :meth:`Block.update` would (the same numpy operations, element by
    element). The lockstep resets each instance, then calls :meth:`begin`; after the trial
    :meth:`end`, which leaves every instance as if it had run alone."""

    def __init__(self, blocks: list[Block]):
        self.blocks = list(blocks)

    def begin(self) -> None:
        """Gather the instances' state for a trial (after their :meth:`Block.reset`)."""

    def update(self, t: float, inputs: Mapping[str, np.ndarray]) -> Mapping[str, np.ndarray]:
        raise NotImplementedError

    def end(self) -> None:
        """Hand each instance its state back."""


def same_type(blocks: list[Block]) -> bool:
    """All of one class (the usual condition for a batched version)."""
    return all(type(b) is type(blocks[0]) for b in blocks)


class PDController(Block):
    """``u = Kp (r - y) + Kd (r_dot - y_dot)``: joint-space PD with optional feed-forward ``u_ff``."""

    def __init__(self, kp, kd, sample_time: float, n: int | None = None):
        kp, kd = np.atleast_1d(np.asarray(kp, float)), np.atleast_1d(np.asarray(kd, float))
        n = n or max(kp.size, kd.size)
        super().__init__(inputs={"r": n, "r_dot": n, "y": n, "y_dot": n},
                         outputs={"u": n}, sample_time=sample_time)
        self.kp = np.broadcast_to(kp, (n,)).copy()
        self.kd = np.broadcast_to(kd, (n,)).copy()

    def update(self, t, inputs):
        return {"u": self.kp * (inputs["r"] - inputs["y"]) + self.kd * (inputs["r_dot"] - inputs["y_dot"])}

    def kernel(self):
        from .block_kernels import PD, Kernel

        return Kernel(PD, (self.kp, self.kd))

    def batched(self, blocks):
        return _PDControllers(blocks) if same_type(blocks) else None


class _PDControllers(BatchedBlock):
    def __init__(self, blocks):
        super().__init__(blocks)
        self.kp, self.kd = np.stack([b.kp for b in blocks]), np.stack([b.kd for b in blocks])

    def update(self, t, inputs):
        return PDController.update(self, t, inputs)


class Constant(Block):
    """A constant output."""

    def __init__(self, value, sample_time: float):
        value = np.atleast_1d(np.asarray(value, float))
        super().__init__(inputs={}, outputs={"y": value.size}, sample_time=sample_time,
                         feedthrough=False)
        self.value = value

    def update(self, t, inputs):
        return {"y": self.value}

    def initial_outputs(self):
        return {"y": self.value.copy()}

    def kernel(self):
        from .block_kernels import CONSTANT, Kernel

        return Kernel(CONSTANT, (np.ascontiguousarray(self.value),))

    def batched(self, blocks):
        return _Constants(blocks) if same_type(blocks) else None


class _Constants(BatchedBlock):
    def __init__(self, blocks):
        super().__init__(blocks)
        self.values = np.stack([b.value for b in blocks])

    def update(self, t, inputs):
        return {"y": self.values}


class Signal(Block):
    """A time signal ``y = f(t)`` (for references and test inputs); ``f`` returns an array."""

    def __init__(self, function, size: int, sample_time: float, name: str = "y"):
        super().__init__(inputs={}, outputs={name: size}, sample_time=sample_time, feedthrough=False)
        self.function = function
        self.name = name

    def update(self, t, inputs):
        return {self.name: np.asarray(self.function(t), float)}

    def initial_outputs(self):
        return {self.name: np.asarray(self.function(0.0), float)}


class Table(Block):
    """Values from a table at sample time ``t``.

    ``interpolation="hold"``: the row with the largest time <= ``t``. ``"linear"``: linear
    between rows, as the FMI cross-check rules read an input CSV (a repeated time is a step:
    from that time on, the later row applies). Before the first row and after the last, the
    end values are held. A table of another ``kind`` than "float" (int, bool, string,
    binary) is held: there is nothing to interpolate between."""

    def __init__(self, times, values, sample_time: float, name: str = "y",
                 interpolation: str = "hold", kind: str = "float"):
        """``kind``: a port kind or an FMI type (e.g. "UInt64"), as block ports take."""
        times = np.asarray(times, float)
        values = np.asarray(values, dtype=dtype_of(canonical_type(kind))).reshape(len(times), -1)
        if times.ndim != 1 or len(times) == 0 or np.any(np.diff(times) < 0):
            raise ValueError("table times must be a non-empty, non-decreasing 1-D array")
        if interpolation not in ("hold", "linear") or (interpolation == "linear" and kind_of(kind) != "float"):
            raise ValueError(f"interpolation must be 'hold' or (for floats) 'linear', not "
                             f"{interpolation!r} for a {kind} table")
        super().__init__(inputs={}, outputs={name: values.shape[1]}, sample_time=sample_time,
                         feedthrough=False, output_types={name: kind})
        self.times, self.values, self.name = times, values, name
        self._times = times.tolist()  # (Python floats: cheaper to index every sample)
        self.interpolation = interpolation
        self._row = 0  # where the last sample was: time only moves forward within a trial

    def _row_at(self, t: float) -> int:
        """The last row with time <= t (within round-off); 0 before the first."""
        t_eps = t + 1e-12 * max(1.0, abs(t))
        row, times, last = self._row, self._times, len(self._times) - 1
        if times[row] > t_eps:  # time went back (a new trial): search from the start
            row = 0
        while row < last and times[row + 1] <= t_eps:
            row += 1
        self._row = row
        return row

    def _interval(self, t: float) -> tuple[int, float | None]:
        """The row at ``t`` and, if between it and the next (linear), the next one's weight."""
        row, times = self._row_at(t), self._times
        if self.interpolation == "hold" or row + 1 >= len(times) or t <= times[row]:
            return row, None
        t0, t1 = times[row], times[row + 1]
        return row, (t - t0) / (t1 - t0)  # t1 > t0: equal times would have moved row past them

    def update(self, t, inputs):
        return {self.name: _interpolated(self.values, *self._interval(t))}

    def kernel(self):
        """(Float tables.)"""
        from .block_kernels import TABLE, Kernel

        if self.values.dtype != np.float64:
            return None
        state = np.array([self._row, self.interpolation == "linear"], dtype=float)
        values = np.ascontiguousarray(self.values).reshape(-1)
        return Kernel(TABLE, (np.ascontiguousarray(self.times), values, state))

    def batched(self, blocks):
        """Tables of one class, name, interpolation and times (their values may differ)."""
        same = same_type(blocks) and all(
            (b.name, b.interpolation) == (self.name, self.interpolation) and b.values.dtype == self.values.dtype
            and np.array_equal(b.times, self.times) for b in blocks)
        return _Tables(blocks) if same else None


def _interpolated(values: np.ndarray, row: int, w: float | None) -> np.ndarray:
    return values[row] if w is None else (1 - w) * values[row] + w * values[row + 1]


class _Tables(BatchedBlock):
    def __init__(self, blocks):
        super().__init__(blocks)
        self.values = np.stack([b.values for b in blocks], axis=1)  # (rows, instances, size)

    def update(self, t, inputs):
        first = self.blocks[0]
        return {first.name: _interpolated(self.values, *first._interval(t))}

    def end(self):
        for b in self.blocks:
            b._row = self.blocks[0]._row


class Sum(Block):
    """y = a + b (e.g. gravity compensation plus a controller's torque); ``signs=(1, -1)``
    gives the difference a - b."""

    def __init__(self, size: int, sample_time: float, signs=(1.0, 1.0)):
        super().__init__(inputs={"a": size, "b": size}, outputs={"y": size}, sample_time=sample_time)
        self.signs = tuple(float(s) for s in signs)

    def update(self, t, inputs):
        if self.signs == (1.0, 1.0):  # (the usual cases in one numpy call: the same numbers)
            return {"y": inputs["a"] + inputs["b"]}
        if self.signs == (1.0, -1.0):
            return {"y": inputs["a"] - inputs["b"]}
        return {"y": self.signs[0] * inputs["a"] + self.signs[1] * inputs["b"]}

    def kernel(self):
        from .block_kernels import SUM, Kernel

        return Kernel(SUM, (np.array(self.signs),))

    def batched(self, blocks):
        return _Sums(blocks) if same_type(blocks) and all(b.signs == self.signs for b in blocks) else None


class _Sums(BatchedBlock):
    def update(self, t, inputs):
        return Sum.update(self.blocks[0], t, inputs)
