"""A Model Exchange host built on fmpy's own CVode wrapper (fmpy.sundials), with two
event policies:

- "fmusim": the algorithm of the Modelica Association's fmusim (Reference-FMUs):
  BDF, CVode in normal mode (no stop time) up to the next output point or event
  time, re-initialised after an event only when the FMU reports
  valuesOfContinuousStatesChanged or nominalsOfContinuousStatesChanged;
- "fmpy": the same loop, re-initialised after every event (what fmpy.simulate_fmu does).

It counts CVode's internal steps, right-hand-side evaluations and Jacobian evaluations.
With jacobian=True it gives CVode the FMU's analytic Jacobian d der(states)/d states
(fmi2GetDirectionalDerivative) instead of CVode's difference quotient, which costs one
right-hand side per Jacobian (counted as 'lin_rhs').
"""
from __future__ import annotations

from ctypes import CFUNCTYPE, POINTER, byref, c_double, c_int, c_long, c_void_p, cast

import numpy as np
from fmpy import read_model_description
from fmpy.sundials import CVodeSolver
from fmpy.sundials.libraries import sundials_cvode, sundials_sunmatrixdense
from fmpy.sundials.nvector_serial import NV_DATA_S, N_Vector

from fmu_util import open_fmu
from muscle_fmu.model.params import resolve
from muscle_fmu.model.traces import COLUMNS, Trace
from muscle_fmu.model.variables import STATE_NAMES, VALUE_REFERENCE as VR

_steps = sundials_cvode.CVodeGetNumSteps
_steps.argtypes, _steps.restype = [c_void_p, POINTER(c_long)], c_int
_rhs = sundials_cvode.CVodeGetNumRhsEvals
_rhs.argtypes, _rhs.restype = [c_void_p, POINTER(c_long)], c_int


# CVLsJacFn(t, y, fy, Jac, user_data, tmp1, tmp2, tmp3)
_JacFn = CFUNCTYPE(c_int, c_double, c_void_p, c_void_p, c_void_p, c_void_p, c_void_p, c_void_p, c_void_p)
_set_jac = sundials_cvode.CVodeSetJacFn
_set_jac.argtypes, _set_jac.restype = [c_void_p, _JacFn], c_int
_matrix_data = sundials_sunmatrixdense.SUNDenseMatrix_Data
_matrix_data.argtypes, _matrix_data.restype = [c_void_p], POINTER(c_double)
_jac_evals = sundials_cvode.CVodeGetNumJacEvals
_jac_evals.argtypes, _jac_evals.restype = [c_void_p, POINTER(c_long)], c_int
_lin_rhs = sundials_cvode.CVodeGetNumLinRhsEvals
_lin_rhs.argtypes, _lin_rhs.restype = [c_void_p, POINTER(c_long)], c_int
_COUNTERS = {"steps": _steps, "rhs": _rhs, "jac": _jac_evals, "lin_rhs": _lin_rhs}


def _analytic_jacobian(fmu, nx: int):
    """CVode's Jacobian callback over the FMU's directional derivatives: d der(state_i) / d
    state_j, column by column (CVode's dense matrix is column-major)."""
    ders = [VR[f"der({n})"] for n in STATE_NAMES]
    states = [VR[n] for n in STATE_NAMES]

    def jac(t, y, fy, matrix, user_data, tmp1, tmp2, tmp3):
        fmu.setTime(t)
        fmu.setContinuousStates(NV_DATA_S(cast(y, N_Vector)), nx)
        data = _matrix_data(matrix)
        for j, known in enumerate(states):
            column = fmu.getDirectionalDerivative(ders, [known], [1.0])
            for i in range(nx):
                data[i + j * nx] = column[i]
        return 0
    return _JacFn(jac)


class _NoInput:
    def apply(self, *args, **kwargs):
        pass


def _counter(solver, fn) -> int:
    n = c_long()
    fn(solver.cvode_mem, byref(n))
    return n.value


def simulate_me(unzipped, settings: dict, t_stop: float, rtol: float, policy: str = "fmusim",
                output_interval: float = 1e-4, v_ext_steps=(), jacobian: bool = False):
    """Returns (Trace at the output points, {'steps', 'rhs', 'jac', 'lin_rhs', 'resets', 'log'})."""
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
    if jacobian:
        solver.jac_ = _analytic_jacobian(fmu, nx)      # kept alive with the solver
        assert _set_jac(solver.cvode_mem, solver.jac_) == 0
    pending = sorted((float(t), float(v)) for t, v in v_ext_steps)
    out_vr = [VR[c] for c in COLUMNS[1:]]
    rows, resets, n_out, t = [[0.0, *fmu.getReal(out_vr)]], 0, 1, 0.0
    counts = dict.fromkeys(_COUNTERS, 0)

    def harvest():       # CVodeReInit zeroes CVode's counters, the linear solver's at its next step
        for key, fn in _COUNTERS.items():
            counts[key] += _counter(solver, fn)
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
                harvest()
                solver.reset(t)
                resets += 1
        if np.isclose(t, t_out, rtol=0, atol=1e-13):
            rows.append([t, *fmu.getReal(out_vr)])
            n_out += 1
    harvest()
    fmu.terminate()
    fmu.freeInstance()
    table = np.array(rows)
    return Trace({c: table[:, k] for k, c in enumerate(COLUMNS)}), {**counts, "resets": resets,
                                                                    "log": fmu.log.text()}


def _event_iteration(fmu):
    """fmi2NewDiscreteStates until converged: (next time defined, next time, restart needed)."""
    restart = False
    while True:
        (needed, terminate, nominals, values, defined, t_next) = fmu.newDiscreteStates()
        restart |= bool(nominals or values)
        if not needed:
            return bool(defined), t_next, restart
