"""The FMU's shared library in-process, one instance reset between runs.

For many short runs (identification, sensitivity): no re-extraction, no new
instance per run; fmi2Reset brings the instance back to its defaults.
"""
from __future__ import annotations

import tempfile
from ctypes import byref, c_double, c_uint
from pathlib import Path

import fmpy
import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
from fmpy.logging import addLoggerProxy

from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve
from muscle_fmu.model.variables import VALUE_REFERENCE as VR


def _callbacks(owner):
    """Keep the FMU's last log message (for the error) instead of printing it."""
    def log(env, name, status, category, message):
        owner.last_message = message.decode(errors="replace")

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))
    return cb


class NativeModel:
    def __init__(self, fmu: str | Path):
        self._tmp = tempfile.TemporaryDirectory(prefix="muscle-native-")
        unzipped = fmpy.extract(str(fmu), unzipdir=self._tmp.name)
        md = fmpy.read_model_description(unzipped)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="muscle",
                             instanceName="native")
        self.last_message = ""
        self.callbacks = _callbacks(self)
        self.fmu.instantiate(callbacks=self.callbacks)
        self.runs = 0

    def run(self, settings: dict, times: np.ndarray, v_ext_steps=(), outputs=("f",)) -> np.ndarray:
        """Outputs at `times` (increasing, > 0); v_ext steps [(t, volts)] cut the steps exactly."""
        resolve(settings)     # clear errors here, not an fmi2Error inside a fit
        f = self.fmu
        f.reset()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        names = list(settings)
        if names:
            f.setReal([VR[n] for n in names], [float(settings[n]) for n in names])
        f.exitInitializationMode()
        cuts = sorted({float(t) for t, _ in v_ext_steps})
        level = dict((float(t), float(v)) for t, v in v_ext_steps)
        points = np.union1d(np.asarray(times, dtype=float), cuts)
        keep = np.isin(points, times)
        vr_out = (c_uint * len(outputs))(*[VR[o] for o in outputs])
        vr_v = (c_uint * 1)(VR["v_ext"])
        buf = (c_double * len(outputs))()
        out = np.empty((len(times), len(outputs)))
        t, row = 0.0, 0
        try:
            for k, tp in enumerate(points):
                if t in level:
                    f.fmi2SetReal(f.component, vr_v, 1, (c_double * 1)(level[t]))
                if tp > t:
                    f.fmi2DoStep(f.component, t, tp - t, 1)
                    t = tp
                if keep[k]:
                    f.fmi2GetReal(f.component, vr_out, len(outputs), buf)
                    out[row] = buf[:]
                    row += 1
        except FMICallException:           # the next run resets the instance
            raise ModelError(f"the FMU failed at t = {t:g} s: {self.last_message}") from None
        self.runs += 1
        if not np.isfinite(out).all():
            raise ModelError("the FMU returned a non-finite output")
        return out[:, 0] if len(outputs) == 1 else out

    def close(self):
        self.fmu.freeInstance()
        self._tmp.cleanup()
