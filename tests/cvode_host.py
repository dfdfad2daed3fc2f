"""A Model Exchange host built on fmpy's own CVode wrapper (fmpy.sundials), with two
event policies:

- "fmusim": the algorithm of the Modelica Association's fmusim (Reference-FMUs):
  BDF, CVode in normal mode (no stop time) up to the next output point or event
  time, re-initialised after an event only when the FMU reports
  valuesOfContinuousStatesChanged or nominalsOfContinuousStatesChanged;
- "fmpy": the same loop, re-initialised after every event (what fmpy.simulate_fmu does).

It counts CVode's internal steps and right-hand-side evaluations.
"""
from __future__ import annotations

from ctypes import POINTER, byref, c_int, c_long, c_void_p

import numpy as np
from fmpy import read_model_description
from fmpy.sundials import CVodeSolver
from fmpy.sundials.libraries import sundials_cvode

from fmu_util import open_fmu
from muscle_fmu.model.params import resolve
from muscle_fmu.model.traces import COLUMNS, Trace
from muscle_fmu.model.variables import VALUE_REFERENCE as VR

_steps = sundials_cvode.CVodeGetNumSteps
_steps.argtypes, _steps.restype = [c_void_p, POINTER(c_long)], c_int
_rhs = sundials_cvode.CVodeGetNumRhsEvals
_rhs.argtypes, _rhs.restype = [c_void_p, POINTER(c_long)], c_int


class _NoInput:
    def apply(self, *args, **kwargs):
        pass


def _counter(solver, fn) -> int:
    n = c_long()
    fn(solver.cvode_mem, byref(n))
    return n.value


def simulate_me(unzipped, settings: dict, t_stop: float, rtol: float, policy: str = "fmusim",
                output_interval: float = 1e-4, v_ext_steps=()):
    """Returns (Trace at the output points, {'steps', 'rhs', 'resets', 'log'})."""
    if policy not in ("fmusim", "fmpy"):
        raise ValueError(f"policy '{policy}'; expected 'fmusim' or 'fmpy'")
    resolve(settings)
    md = read_model_description(unzipped)
    nx, nz = md.numberOfContinuousStates, md.numberOfEventIndicators
    fmu = open_fmu(unzipped, "ME")
    fmu.setupExperiment(tolerance=rtol, startTime=0.0)
    fmu.enterInitializationMode()
    for name, value in settings.items():
        fmu.setReal([VR[name]], [float(value)])
    fmu.exitInitializationMode()
    info = _event_iteration(fmu)
    fmu.enterContinuousTimeMode()
    solver = CVodeSolver(nx=nx, nz=nz, get_x=fmu.getContinuousStates, set_x=fmu.setContinuousStates,
                         get_dx=fmu.getDerivatives, get_z=fmu.getEventIndicators,
                         get_nominals=fmu.getNominalsOfContinuousStates, set_time=fmu.setTime,
                         input=_NoInput(), startTime=0.0, relativeTolerance=rtol, maxNumSteps=100000)
    pending = sorted((float(t), float(v)) for t, v in v_ext_steps)
    out_vr = [VR[c] for c in COLUMNS[1:]]
    rows, resets, n_out, t = [[0.0, *fmu.getReal(out_vr)]], 0, 1, 0.0
    steps = rhs = 0
    while t < t_stop * (1 - 1e-12):
        t_out = min(n_out * output_interval, t_stop)
        t_next = min(t_out, info[1] if info[0] else np.inf, pending[0][0] if pending else np.inf)
        state_event, _, t = solver.step(t, t_next)
        fmu.setTime(t)
        step_event, _ = fmu.completedIntegratorStep()
        time_event = (info[0] and np.isclose(t, info[1], rtol=0, atol=1e-13)) or (
            pending and np.isclose(t, pending[0][0], rtol=0, atol=1e-13))
        if state_event or step_event or time_event:
            fmu.enterEventMode()
            while pending and pending[0][0] <= t + 1e-13:
                fmu.setReal([VR["v_ext"]], [pending.pop(0)[1]])
            info = _event_iteration(fmu)
            fmu.enterContinuousTimeMode()
            if policy == "fmpy" or info[2]:
                steps += _counter(solver, _steps)    # CVodeReInit zeroes the counters
                rhs += _counter(solver, _rhs)
                solver.reset(t)
                resets += 1
        if np.isclose(t, t_out, rtol=0, atol=1e-13):
            rows.append([t, *fmu.getReal(out_vr)])
            n_out += 1
    steps += _counter(solver, _steps)
    rhs += _counter(solver, _rhs)
    fmu.terminate()
    fmu.freeInstance()
    table = np.array(rows)
    return Trace({c: table[:, k] for k, c in enumerate(COLUMNS)}), {"steps": steps, "rhs": rhs,
                                                                    "resets": resets, "log": fmu.log.text()}


def _event_iteration(fmu):
    """fmi2NewDiscreteStates until converged: (next time defined, next time, restart needed)."""
    restart = False
    while True:
        (needed, terminate, nominals, values, defined, t_next) = fmu.newDiscreteStates()
        restart |= bool(nominals or values)
        if not needed:
            return bool(defined), t_next, restart
