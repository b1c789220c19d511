"""A rehab-cosim controller block run as an FMI 2.0 Co-Simulation FMU.

This file is the pythonfmu slave that :mod:`cosim.block_fmu` puts into every block FMU it
builds, next to ``block.json`` (ports, sample time) and ``block.pkl`` (the block, its code
and its state, pickled by cloudpickle, which is carried in the FMU as well). It does not
import rehab-cosim: the FMU runs under any FMI 2.0 master with numpy and whatever the
block's own code imports (``block.json`` lists them).

Semantics, the same as ``cosim.master.Master(algorithm="jacobi")``: the outputs before the
first step are the block's initial outputs; ``doStep(t, h)`` samples the block at
``t + h`` when that is a multiple of its sample time, with the inputs set before the step.
"""

import atexit
import ctypes
import json
import os
import pickle
import sys
import threading

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String

_VARIABLE = {"float": Real, "int": Integer, "bool": Boolean, "string": String}
_DTYPE = {"float": float, "int": np.int64, "bool": bool, "string": object}
_PYTHON = {"float": float, "int": int, "bool": bool, "string": str}


class RehabCosimBlock(Fmi2Slave):
    """The pickled block behind FMI 2.0 scalar variables (``block.json`` names them), all
    discrete: a block's outputs change at its samples only."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        with open(os.path.join(self.resources, "block.json")) as f:
            self.spec = json.load(f)
        self.modelName = self.spec["model_identifier"]
        self.description = self.spec["description"]
        with open(os.path.join(self.resources, "block.pkl"), "rb") as f:
            self.block = pickle.load(f)
        self.start_time = 0.0
        self.inputs, self.outputs = {}, {}  # port -> its values
        for direction, causality in (("inputs", Fmi2Causality.input), ("outputs", Fmi2Causality.output)):
            for port, spec in self.spec[direction].items():
                kind = spec["kind"]
                values = np.zeros(len(spec["names"]), dtype=_DTYPE[kind])
                if kind == "string":
                    values[:] = ""
                getattr(self, direction)[port] = values
                for i, name in enumerate(spec["names"]):
                    self.register_variable(_VARIABLE[kind](
                        name, causality=causality, variability=Fmi2Variability.discrete,
                        getter=self._getter(values, i, _PYTHON[kind]), setter=self._setter(values, i)))
        self._initial_outputs()  # (the master resets the block before its first step)
        _release_python_state_at_exit(self.resources, self.spec["model_identifier"])

    @staticmethod
    def _getter(values, i, python_type):
        return lambda: python_type(values[i])

    @staticmethod
    def _setter(values, i):
        def setter(value):
            values[i] = value
        return setter

    def _initial_outputs(self):
        for port, value in self.block.initial_outputs().items():
            self.outputs[port][:] = value

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        """A new run: the block's reset, once, as rehab-cosim's master does at a trial start."""
        self.start_time = float(start_time)
        self.block.reset()
        self._initial_outputs()

    def do_step(self, current_time, step_size):
        samples = (current_time + step_size - self.start_time) / self.block.sample_time
        n = round(samples)
        if abs(samples - n) > 1e-9 * max(1.0, n):
            return True  # between samples the outputs hold
        inputs = {port: values.copy() for port, values in self.inputs.items()}
        outputs = self.block.update(self.start_time + n * self.block.sample_time, inputs)
        for port, values in self.outputs.items():
            values[:] = outputs[port]
        return True


def _release_python_state_at_exit(resources, identifier):
    """Work around a use-after-free in pythonfmu 0.7's native library at process exit.

    The library keeps its interpreter state in a static ``std::shared_ptr``. At ``exit()``
    the C++ runtime destroys that object first; then the library's ELF destructor assigns
    ``nullptr`` to it, releasing the freed control block a second time: "corrupted
    double-linked list" at exit in FMPy and libcosim (valgrind: invalid read in
    ``finalizePythonInterpreter``). Calling that function ourselves while Python shuts down
    leaves the pointer empty, and both later steps do nothing. Only when Python is the host
    (its shutdown runs on the process's main thread); in a C host pythonfmu shuts Python
    down itself from inside that destructor."""
    binary = os.path.join(os.path.dirname(resources), "binaries", "linux64", identifier + ".so")
    if not sys.platform.startswith("linux") or not os.path.exists(binary):
        return
    try:
        library = ctypes.CDLL(binary, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)  # the loaded copy
        release = library.finalizePythonInterpreter
    except (OSError, AttributeError):
        return  # not pythonfmu's library as we know it
    done = globals().setdefault("_RELEASED_AT_EXIT", set())  # (this file runs once per instance)
    if binary not in done:
        done.add(binary)
        atexit.register(lambda: threading.get_native_id() == os.getpid() and release())
