"""Low-level access to the FMU through fmpy, with the FMU's log captured."""
from __future__ import annotations

import os
import shutil
import sys
from ctypes import byref
from pathlib import Path

import fmpy
from fmpy import read_model_description
from fmpy.fmi2 import (FMU2Model, FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
from fmpy.logging import addLoggerProxy

from muscle_fmu.model.variables import VALUE_REFERENCE as VR


_ALIVE = []   # fmpy's logger proxy keeps one global pointer to the last logger registered,
              # which every FMU logging through the proxy calls: no Log may be freed


class Log:
    def __init__(self):
        _ALIVE.append(self)
        self.records = []
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self.callbacks))    # fmpy formats the printf-style message

    def _log(self, env, name, status, category, message):
        # some FMUs (pythonfmu's, for a Python exception) log with a NULL category
        self.records.append((status, (category or b"").decode(), (message or b"").decode()))

    def text(self) -> str:
        return "\n".join(m for _, _, m in self.records)

    def clear(self):
        self.records.clear()


def open_fmu(unzipped, kind="CS", name="m", log: Log | None = None, guid=None, logging_on=False):
    """An instantiated FMU2Slave (kind CS) or FMU2Model (kind ME); keeps its Log at .log."""
    md = read_model_description(unzipped)
    cls = FMU2Slave if kind == "CS" else FMU2Model
    fmu = cls(guid=guid or md.guid, unzipDirectory=unzipped, modelIdentifier="muscle", instanceName=name)
    fmu.log = log or Log()
    fmu.instantiate(callbacks=fmu.log.callbacks, loggingOn=logging_on)
    return fmu


def start(fmu, settings=None, t0=0.0):
    fmu.setupExperiment(startTime=t0)
    fmu.enterInitializationMode()
    for name, value in (settings or {}).items():
        fmu.setReal([VR[name]], [value])
    fmu.exitInitializationMode()


def get(fmu, *names):
    return fmu.getReal([VR[n] for n in names])


def steps(t_stop, h, t0=0.0):
    """(communication point, step size) of fixed steps t0 + k h up to t_stop."""
    n = int(round((t_stop - t0) / h))
    return [(t0 + k * h, (t0 + (k + 1) * h) - (t0 + k * h)) for k in range(n)]


def run_cs(fmu, t_stop, h, names=("f",), t0=0.0):
    """Fixed communication steps; returns rows of `names` after each step."""
    rows = []
    for t, dt in steps(t_stop, h, t0):
        fmu.doStep(t, dt)
        rows.append(get(fmu, *names))
    return rows


class Log3(Log):
    """The log of an FMI 3.0 instance (fmi3LogMessageCallback: no instance name, no varargs)."""

    def __init__(self):
        _ALIVE.append(self)
        self.records = []

    def message(self, env, status, category, message):
        self.records.append((status, (category or b"").decode(), (message or b"").decode()))


def open_fmu3(unzipped, kind="CS", name="m", log: Log3 | None = None, token=None, event_mode=False,
              early_return=False):
    """An instantiated fmpy FMU3Slave (kind CS) or FMU3Model (kind ME); keeps its Log3 at .log."""
    from fmpy.fmi3 import FMU3Model, FMU3Slave
    md = read_model_description(unzipped)
    cls = FMU3Slave if kind == "CS" else FMU3Model
    fmu = cls(guid=token or md.guid, unzipDirectory=unzipped, modelIdentifier="muscle", instanceName=name)
    fmu.log = log or Log3()
    if kind == "CS":
        fmu.instantiate(eventModeUsed=event_mode, earlyReturnAllowed=early_return, logMessage=fmu.log.message)
    else:
        fmu.instantiate(logMessage=fmu.log.message)
    return fmu


def start3(fmu, settings=None, t0=0.0, tolerance=None):
    fmu.enterInitializationMode(tolerance=tolerance, startTime=t0)
    for name, value in (settings or {}).items():
        fmu.setFloat64([VR[name]], [value])
    fmu.exitInitializationMode()


def rebuilt_with_fmpy(fmu, tmp_path):
    """The FMU extracted, its binaries removed and rebuilt from sources/ by fmpy's CMake
    build (pip's cmake on PATH); returns the extracted folder."""
    from fmpy.build import build_platform_binary
    unzipped = Path(fmpy.extract(str(fmu), unzipdir=str(tmp_path / "u")))
    shutil.rmtree(unzipped / "binaries")
    env_path = os.environ["PATH"]
    os.environ["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env_path
    try:
        (tmp_path / "b").mkdir()
        build_platform_binary(unzipped, build_dir=tmp_path / "b")
    finally:
        os.environ["PATH"] = env_path
    return unzipped


def model_exchange_on_reference(unzipped, name: str, rtol: float):
    """Protocol `name` through fmpy's CVode in Model Exchange at `rtol`, and its reference: the
    run's columns at the reference's times (every one of which the run must have), and the reference."""
    import numpy as np

    from muscle_fmu.fmu.run import simulate_fmu
    from muscle_fmu.model import reference_files
    from muscle_fmu.model.protocols import load_all
    from muscle_fmu.model.traces import Trace
    p = load_all()[name]
    ref = Trace.read_csv(reference_files.path_for(name))
    tr = simulate_fmu(unzipped, p.settings, p.stop_time, mode="ModelExchange", relative_tolerance=rtol)
    on_grid = np.isin(np.round(tr["time"], 9), np.round(ref.time, 9))
    assert on_grid.sum() == len(ref.time)
    return {c: np.asarray(tr[c])[on_grid] for c in tr.data}, ref
