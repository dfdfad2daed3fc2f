"""The model core in-process through the batch library (fmu_src/batch.c): one call per run.

For many short runs (identification, sensitivity, sweeps): the whole trial, with its
v_ext steps and all its sample times, is integrated in C from the integrator's dense
output; no Python per sample, no FMU instance to reset. The library lives beside the
FMU (`muscle-fmu build` writes build/muscle_batch.so next to build/muscle.fmu).
"""
from __future__ import annotations

import ctypes
from ctypes import POINTER, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

import numpy as np

from muscle_fmu.fmu.build import batch_library_beside
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve
from muscle_fmu.model.variables import VALUE_REFERENCE as VR

MESSAGE_SIZE = 512
_D, _U = POINTER(c_double), POINTER(c_uint)


def _load(path: Path):
    if not path.is_file():
        raise ModelError(f"no batch library at {path}: run `muscle-fmu build`")
    lib = ctypes.CDLL(str(path))
    lib.muscle_batch_new.restype = c_void_p
    lib.muscle_batch_free.argtypes = [c_void_p]
    lib.muscle_batch_run.restype = c_int
    lib.muscle_batch_run.argtypes = [c_void_p, _U, _D, c_size_t, _D, _D, c_size_t, _D, _D, c_size_t, _D, c_size_t,
                                     _U, c_size_t, c_double, _D, c_char_p, c_size_t]
    lib.muscle_batch_begin.restype = c_int
    lib.muscle_batch_begin.argtypes = [c_void_p, _U, _D, c_size_t, c_double, c_char_p, c_size_t]
    lib.muscle_batch_advance.restype = c_int
    lib.muscle_batch_advance.argtypes = [c_void_p, _U, _D, c_size_t, c_double, _U, c_size_t, _D, c_char_p, c_size_t]
    lib.muscle_batch_outputs.restype = c_int
    lib.muscle_batch_outputs.argtypes = [c_void_p, _U, c_size_t, _D]
    lib.muscle_batch_time.restype = c_double
    lib.muscle_batch_time.argtypes = [c_void_p]
    return lib


def _doubles(values) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64)


def _uints(values) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.uint32)


class NativeModel:
    def __init__(self, fmu: str | Path | None = None, rtol: float = 0.0, library: str | Path | None = None):
        """fmu: the FMU whose batch library (beside it) runs the model, or the library itself;
        rtol: the integrator's relative tolerance (0: the default, 1e-9)."""
        if (fmu is None) == (library is None):
            raise ModelError("NativeModel: give the FMU or its batch library")
        self.lib = _load(Path(library) if library else batch_library_beside(Path(fmu)))
        self.handle = self.lib.muscle_batch_new()
        if not self.handle:
            raise ModelError("muscle_batch_new: out of memory")
        self.rtol = rtol
        self.runs = 0
        self._message = ctypes.create_string_buffer(MESSAGE_SIZE)

    def run(self, settings: dict, times, v_ext_steps=(), outputs=("f",), rtol: float | None = None,
            length=None) -> np.ndarray:
        """Outputs at `times` (increasing, >= 0); v_ext steps [(t, volts)] hold from t on;
        length (times, x): the imposed end displacement, piecewise linear (mechanics = 1)."""
        resolve(settings)     # clear errors here, not a failure inside a fit
        names = list(settings)
        vr, values = _uints([VR[n] for n in names]), _doubles([settings[n] for n in names])
        steps = sorted((float(t), float(v)) for t, v in v_ext_steps)
        step_t, step_v = _doubles([t for t, _ in steps]), _doubles([v for _, v in steps])
        len_t, len_x = (_doubles(length[0]), _doubles(length[1])) if length is not None else (_doubles([]),) * 2
        if len(len_t) != len(len_x):
            raise ModelError(f"the imposed length has {len(len_t)} times and {len(len_x)} displacements")
        t_out, vr_out = _doubles(times), _uints([VR[o] for o in outputs])
        out = np.empty((len(t_out), len(outputs)))
        status = self.lib.muscle_batch_run(
            self.handle, _ptr(vr, _U), _ptr(values, _D), len(vr), _ptr(step_t, _D), _ptr(step_v, _D), len(steps),
            _ptr(len_t, _D), _ptr(len_x, _D), len(len_t), _ptr(t_out, _D), len(t_out), _ptr(vr_out, _U), len(vr_out), self.rtol if rtol is None else rtol,
            _ptr(out, _D), self._message, MESSAGE_SIZE)
        if status != 0:
            raise ModelError(f"the model failed: {self._message.value.decode(errors='replace')}")
        self.runs += 1
        return out[:, 0] if len(outputs) == 1 else out

    def close(self):
        if self.handle:
            self.lib.muscle_batch_free(self.handle)
            self.handle = None


class Stepper:
    """One step at a time through the batch library, for a host that closes a loop (a physics
    engine): begin(settings) from rest, then advance(h, x_in=..., v_in=...) returns the
    outputs at the step's end (the co-simulation contract: x_in + v_in (t - t_set))."""

    def __init__(self, model: NativeModel, inputs=("x_in", "v_in"), outputs=("f",)):
        self.model, self.lib, self.handle = model, model.lib, model.handle
        self.inputs, self.outputs = tuple(inputs), tuple(outputs)
        self._vr_in, self._vr_out = _uints([VR[n] for n in self.inputs]), _uints([VR[n] for n in self.outputs])
        self._in, self._out = np.zeros(len(self.inputs)), np.zeros(len(self.outputs))
        self._pin, self._pout = _ptr(self._in, _D), _ptr(self._out, _D)
        self._pvr_in, self._pvr_out = _ptr(self._vr_in, _U), _ptr(self._vr_out, _U)

    def begin(self, settings: dict, rtol: float = 0.0) -> np.ndarray:
        """Start from rest at t = 0: the outputs there."""
        resolve(settings)
        vr, values = _uints([VR[n] for n in settings]), _doubles(list(settings.values()))
        if self.lib.muscle_batch_begin(self.handle, _ptr(vr, _U), _ptr(values, _D), len(vr), rtol,
                                       self.model._message, MESSAGE_SIZE):
            raise ModelError(f"the model failed to start: {self.model._message.value.decode(errors='replace')}")
        self.lib.muscle_batch_outputs(self.handle, self._pvr_out, len(self._out), self._pout)
        return self._out

    def advance(self, h: float, *values: float) -> np.ndarray:
        """Set the inputs (in the order given at construction) and step by h: the outputs at
        the step's end (the same array each call: copy to keep)."""
        self._in[:] = values
        if self.lib.muscle_batch_advance(self.handle, self._pvr_in, self._pin, len(self._in), h, self._pvr_out,
                                         len(self._out), self._pout, self.model._message, MESSAGE_SIZE):
            t = self.lib.muscle_batch_time(self.handle)
            raise ModelError(f"the model failed at t = {t:.6g} s: {self.model._message.value.decode(errors='replace')}")
        return self._out

    @property
    def time(self) -> float:
        return self.lib.muscle_batch_time(self.handle)


def _ptr(a: np.ndarray, kind):
    return a.ctypes.data_as(kind)
