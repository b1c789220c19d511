"""A thin, version-neutral driver over fmpy's FMU2Slave / FMU3Slave, for the FMU tests."""

from __future__ import annotations

import atexit
import shutil

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                       fmi2LastSuccessfulTime)
from fmpy.fmi3 import FMU3Slave

__all__ = ["Driver", "FMICallException"]

_EXTRACTED: list[str] = []  # removed when the test process ends (the binaries stay loaded till then)
atexit.register(lambda: [shutil.rmtree(folder, ignore_errors=True) for folder in _EXTRACTED])


class Driver:
    """One loaded FMU binary and (at most) one instance of it; messages go to ``self.log``."""

    def __init__(self, path, unzip_dir=None, name="instance"):
        self.md = read_model_description(path)
        self.version = int(self.md.fmiVersion[0])
        if unzip_dir is None:
            unzip_dir = extract(path)
            _EXTRACTED.append(unzip_dir)
        self.unzip_dir = unzip_dir
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        cls = FMU2Slave if self.version == 2 else FMU3Slave
        id_ = self.md.coSimulation.modelIdentifier
        self.fmu = cls(guid=self.md.guid, unzipDirectory=self.unzip_dir, modelIdentifier=id_,
                       instanceName=name)
        self._callbacks = None

    # -------------------------------------------------------------------- life cycle
    def instantiate(self, logging=False):
        if self.version == 2:
            def logger(env, name, status, category, message):
                self.log.append((status, message.decode()))

            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(logger)
            callbacks.allocateMemory = defaultCallbacks.allocateMemory
            callbacks.freeMemory = defaultCallbacks.freeMemory
            self._callbacks = callbacks  # keep the ctypes callbacks alive
            self.fmu.instantiate(callbacks=callbacks, loggingOn=logging)
        else:
            def log_message(env, status, category, message):
                self.log.append((status, message.decode()))

            self.fmu.instantiate(loggingOn=logging, logMessage=log_message)
        return self

    def initialize(self, tolerance=None, start=0.0, values=None):
        if self.version == 2:
            self.fmu.setupExperiment(tolerance=tolerance, startTime=start)
            self.fmu.enterInitializationMode()
            if values:
                self.set(values)
            self.fmu.exitInitializationMode()
        else:
            self.fmu.enterInitializationMode(tolerance=tolerance, startTime=start)
            if values:
                self.set(values)
            self.fmu.exitInitializationMode()
        return self

    def reset(self):
        self.fmu.reset()

    def free(self):
        self.fmu.freeInstance()

    # ---------------------------------------------------------------------- values
    def set(self, values: dict):
        reals = {k: v for k, v in values.items() if self.type[k] in ("Real", "Float64")}
        ints = {k: v for k, v in values.items() if k not in reals}
        if reals:
            self.set_real([self.vr[k] for k in reals], list(reals.values()))
        if ints:
            vrs, vals = [self.vr[k] for k in ints], [int(v) for v in ints.values()]
            (self.fmu.setInteger if self.version == 2 else self.fmu.setInt32)(vrs, vals)

    def set_real(self, vrs, values):
        (self.fmu.setReal if self.version == 2 else self.fmu.setFloat64)(vrs, values)

    def get_real(self, vrs):
        return (self.fmu.getReal if self.version == 2 else self.fmu.getFloat64)(vrs)

    def get(self, names):
        return self.get_real([self.vr[n] for n in names])

    # ------------------------------------------------------------------------ steps
    def step(self, t, h):
        self.fmu.doStep(t, h)

    def last_successful_time(self):
        if self.version == 2:
            return self.fmu.getRealStatus(fmi2LastSuccessfulTime)
        raise NotImplementedError("FMI 3 returns it from doStep")

    def state(self):
        return self.fmu.getFMUstate() if self.version == 2 else self.fmu.getFMUState()

    def restore(self, state):
        (self.fmu.setFMUstate if self.version == 2 else self.fmu.setFMUState)(state)

    def serialize(self, state):
        return (self.fmu.serializeFMUstate if self.version == 2 else self.fmu.serializeFMUState)(state)

    def deserialize(self, data):
        return (self.fmu.deSerializeFMUstate if self.version == 2 else self.fmu.deserializeFMUState)(data)

    def free_state(self, state):
        (self.fmu.freeFMUstate if self.version == 2 else self.fmu.freeFMUState)(state)
