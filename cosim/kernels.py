"""Compiled kernels: a block's update as native code, for the master's native loop.

A block may offer, beside :meth:`~cosim.blocks.Block.update`, a :meth:`~cosim.blocks.Block.kernel`:
a :class:`Kernel` whose function, compiled by numba as a C callback of :data:`SIGNATURE`, the
master's native loop (:mod:`cosim.native_loop`) calls at the block's samples without
returning to Python::

    status = function(t, k, ports, sizes)

``ports[i]`` points at ``sizes[i]`` float64 values: first the block's inputs (in the order
of ``block.inputs``), then its outputs (``block.outputs``), then the kernel's ``arrays`` (its
parameters and state, which it updates in place). It must compute exactly what ``update``
computes (the same operations in the same order give the same bits) and return 0; or return
1 *before changing anything*, and the master calls ``update`` for that sample instead (for
what is rare or needs Python: a first sample, an event to log) and then asks the block for
its kernel again (``update`` may have replaced the arrays). The master asks for the kernel at
the start of every trial, after ``reset``. A block without one runs in Python as before.

Example: a gain (``ports`` 0: input e, 1: output u, 2: the gains)::

    def _gain(t, k, ports, sizes):
        e, u, gains = port(ports, sizes, 0), port(ports, sizes, 1), port(ports, sizes, 2)
        for i in range(u.size):
            u[i] = gains[i] * e[i]
        return 0

    GAIN = compiled_kernel(_gain)        # in the block: Kernel(GAIN, (self.k,))

A kernel works on raw memory (numba checks no bounds), and "the same operations" is
stricter than it looks: numba compiles ``x ** 2.0`` with a constant exponent to ``x * x``
and integer powers to products, where Python calls libm's ``pow`` (a last-bit difference
about once in 1000 samples for squares). Test a kernel against its ``update`` over many
inputs, as tests/test_native_loop.py does.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from llvmlite import ir
from numba import carray, cfunc, njit, types
from numba.extending import intrinsic

__all__ = ["SIGNATURE", "Kernel", "compiled_kernel", "port", "call_compiled"]

SIGNATURE = types.int64(types.float64, types.int64, types.CPointer(types.CPointer(types.float64)),
                        types.CPointer(types.int64))


class compiled_kernel:
    """A Python function of :data:`SIGNATURE`, compiled (once, cached on disk) when a master
    first needs it: importing a block costs no compilation."""

    def __init__(self, function):
        self.function = function
        self._compiled = None
        functools.update_wrapper(self, function)

    @property
    def address(self) -> int:
        """The C function's address (valid while this object lives)."""
        if self._compiled is None:
            try:
                self._compiled = cfunc(SIGNATURE, cache=True)(self.function)
            except RuntimeError:  # no file to cache by (a block unpickled from a block FMU)
                self._compiled = cfunc(SIGNATURE)(self.function)
        return self._compiled.address

    def __getstate__(self):  # (a block travels into a block FMU: it compiles there again)
        return {**self.__dict__, "_compiled": None}


@njit(inline="always")
def port(ports, sizes, i):
    """Port or array ``i`` of a kernel's arguments, as a 1-D array."""
    return carray(ports[i], (sizes[i],))


@intrinsic
def _call(typingctx, address, arg, res, iw, w):
    """int f(void **arg, void **res, long long *iw, double *w, int mem) at ``address``."""
    def codegen(context, builder, signature, args):
        pointer = ir.IntType(8).as_pointer()
        function_type = ir.FunctionType(ir.IntType(32), [pointer] * 4 + [ir.IntType(32)])
        function = builder.inttoptr(args[0], function_type.as_pointer())
        return builder.call(function, [builder.inttoptr(a, pointer) for a in args[1:]]
                            + [ir.Constant(ir.IntType(32), 0)])

    return types.int32(types.int64, types.int64, types.int64, types.int64, types.int64), codegen


@njit(inline="always")
def call_compiled(calls):
    """Evaluate a :class:`cosim.compiled.CompiledFunction` from a kernel: ``calls`` is its
    :meth:`~cosim.compiled.CompiledFunction.kernel_calls` (write its inputs into its input
    buffers first, read its outputs from its output buffers after); 0 if it succeeded."""
    c = calls.view(np.int64)
    return _call(c[0], c[1], c[2], c[3], c[4])


@dataclass(frozen=True)
class Kernel:
    """A block's compiled update: ``function`` (a :class:`compiled_kernel`) and the float64,
    C-contiguous 1-D arrays it works on after the ports (those it writes: the block's own
    state, not copies of it)."""

    function: compiled_kernel
    arrays: tuple[np.ndarray, ...] = ()

    def __post_init__(self):
        for i, a in enumerate(self.arrays):
            if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 1
                    and a.flags.c_contiguous):
                raise TypeError(f"kernel {self.function.__name__}: array {i} must be a C-contiguous "
                                f"1-D float64 array, not {getattr(a, 'dtype', type(a))} "
                                f"of shape {getattr(a, 'shape', '?')}")
