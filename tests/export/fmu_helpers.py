"""Driving an exported FMU with FMPy: one instance stepped by hand, the messages it logs."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)

CC = next((shutil.which(c) for c in ("gcc", "cc", "clang") if shutil.which(c)), None)
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (gcc, cc or clang) on PATH: "
                                                 "the FMU has no binary to run here")


class Instance:
    """One Co-Simulation instance of an FMU, stepped sample by sample as a master would:
    set the inputs of t_k, doStep(t_k, Ts), read u (and faults)."""

    def __init__(self, path, folder=None, *, start=None):
        self.md = read_model_description(str(path))
        self.refs = {v.name: v.valueReference for v in self.md.modelVariables}
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.ts = float(self.md.defaultExperiment.stepSize)
        self.messages = []
        self._callbacks = fmi2CallbackFunctions()  # kept: the FMU holds the pointers
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path), folder),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName="controller")
        self.fmu.instantiate(callbacks=self._callbacks)
        for name, value in (start or {}).items():
            self.fmu.setReal([self.refs[name]], [value])
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.k = 0

    def _log(self, env, name, status, category, message):
        self.messages.append(message.decode())

    def get(self, name):
        if name == "faults":
            return self.fmu.getInteger([self.refs[name]])[0]
        return self.fmu.getReal([self.refs[name]])[0]

    def set(self, name, value):
        self.fmu.setReal([self.refs[name]], [float(value)])

    def step(self, reading):
        self.fmu.setReal([self.refs[n] for n in self.inputs], [float(v) for v in reading])
        self.fmu.doStep(currentCommunicationPoint=self.k * self.ts,
                        communicationStepSize=self.ts)
        self.k += 1
        return self.get("u")

    def drive(self, readings):
        return np.array([self.step(r) for r in readings])

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
