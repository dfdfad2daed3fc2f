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


def _ptr(a: np.ndarray, kind):
    return a.ctypes.data_as(kind)
