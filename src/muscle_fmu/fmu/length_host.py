"""A Model Exchange host for the imposed length, on fmpy's CVode wrapper (fmpy.sundials).

fmpy.simulate_fmu holds an input between its solver calls (its right-hand side does not
apply the input table): the FMU's state x_ce - x_in integrates v_in, so that costs only the
held x_in's reach into x and the length-dependent terms (4.6e-6 N on a 20 mm/s ramp with a
2e4 N/m tendon; with x_ce as the state it was 4.5e-3 N). A simulator that connects a
continuous input (Modelica tools, Simulink) sets it at every evaluation; this host does the same: x_in
interpolated at every right-hand side, v_in its slope, the integrator stopping at every
knot (v_in steps there; x_in only kinks, so it is not restarted). It stops there by CVode's stop
time: fmpy's step (CV_NORMAL) integrates past its target and interpolates back, so without it the
right-hand side was evaluated past a knot on the slope before it, and the FMU saw x_in move by more
than v_in explains (its warning of a length step, on every imposed protocol and a rat's cycle).
FMI 2.0 and 3.0; v_ext steps are time events.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np
from fmpy import read_model_description
from fmpy.sundials import CVodeSolver
from fmpy.sundials.libraries import sundials_cvode
from fmpy.sundials.sundials_types import sunrealtype

from muscle_fmu.model.params import resolve
from muscle_fmu.model.reference import Length
from muscle_fmu.model.traces import COLUMNS, Trace
from muscle_fmu.model.variables import VALUE_REFERENCE as VR


_SET_STOP_TIME = sundials_cvode.CVodeSetStopTime     # not wrapped by fmpy.sundials
_SET_STOP_TIME.argtypes = [ctypes.c_void_p, sunrealtype]
_SET_STOP_TIME.restype = ctypes.c_int


def stop_at(solver: CVodeSolver, t: float) -> None:
    """CVode returns at t without stepping past it (reset after each return, so set per step)."""
    if _SET_STOP_TIME(solver.cvode_mem, t) != 0:
        raise RuntimeError(f"CVodeSetStopTime({t!r}) failed")


class _NoInput:
    def apply(self, *args, **kwargs):
        pass


class _Fmu:
    """The calls this host makes, over fmpy's FMU2Model or FMU3Model."""

    def __init__(self, unzipped: str, settings: dict, rtol: float):
        md = read_model_description(unzipped)
        self.three = md.fmiVersion.startswith("3")
        if self.three:
            from fmpy.fmi3 import FMU3Model
            f = FMU3Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.modelExchange.modelIdentifier,
                          instanceName="length_host")
            f.instantiate()
            f.enterInitializationMode(tolerance=rtol, startTime=0.0)
        else:
            from fmpy.fmi2 import FMU2Model
            f = FMU2Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.modelExchange.modelIdentifier,
                          instanceName="length_host")
            f.instantiate()
            f.setupExperiment(tolerance=rtol, startTime=0.0)
            f.enterInitializationMode()
        self.f, self.nx, self.nz = f, md.numberOfContinuousStates, md.numberOfEventIndicators
        for name, value in settings.items():
            self.set(name, value)
        f.exitInitializationMode()

    def set(self, name: str, value: float) -> None:
        (self.f.setFloat64 if self.three else self.f.setReal)([VR[name]], [float(value)])

    def get(self, names) -> list[float]:
        return (self.f.getFloat64 if self.three else self.f.getReal)([VR[n] for n in names])

    def events(self) -> float:
        """The event iteration; the next time event (or inf)."""
        while True:
            r = self.f.updateDiscreteStates() if self.three else self.f.newDiscreteStates()
            if not r[0]:
                return r[5] if r[4] else math.inf

    def derivatives(self, dx, nx):
        return (self.f.getContinuousStateDerivatives if self.three else self.f.getDerivatives)(dx, nx)

    def completed(self) -> bool:
        return bool(self.f.completedIntegratorStep()[0])   # (enter event mode, terminate) in both versions


def simulate_length(unzipped: str, settings: dict, t_stop: float, rtol: float, length, v_ext_steps=(),
                    output_interval: float = 1e-4) -> Trace:
    """ME with CVode (BDF) at rtol; length knots (t, x_in) applied at every evaluation."""
    resolve(settings)
    path = Length(*length)
    fmu = _Fmu(unzipped, {**settings, "x_in": float(path.x[0]), "v_in": 0.0}, rtol)
    f = fmu.f

    step_end = [math.inf]     # the knot or event the solver's current step stops at

    def apply(t: float, after: bool = True) -> None:
        x, v = path.at(t, after)
        fmu.set("x_in", x)
        fmu.set("v_in", v)

    def set_time(t):
        """The solver's evaluations: at the knot its step ends on, the slope before it (the step's
        own segment; the slope after is set once the step is done)."""
        f.setTime(t)
        apply(t, after=t < step_end[0])

    nxt = fmu.events()
    f.enterContinuousTimeMode()
    solver = CVodeSolver(nx=fmu.nx, nz=fmu.nz, get_x=f.getContinuousStates, set_x=f.setContinuousStates,
                         get_dx=fmu.derivatives, get_z=f.getEventIndicators,
                         get_nominals=f.getNominalsOfContinuousStates, set_time=set_time,
                         input=_NoInput(), startTime=0.0, relativeTolerance=rtol, maxNumSteps=100000)
    pending = sorted((float(t), float(v)) for t, v in v_ext_steps)
    knots = [float(t) for t in path.t if 0.0 < t < t_stop]
    rows, n_out, t = [[0.0, *fmu.get(COLUMNS[1:])]], 1, 0.0
    while t < t_stop * (1 - 1e-12):
        t_out = min(n_out * output_interval, t_stop)
        t_knot = next((k for k in knots if k > t + 1e-13), math.inf)
        t_ext = pending[0][0] if pending else math.inf
        t_next = min(t_out, nxt, t_knot, t_ext)
        step_end[0] = min(nxt, t_knot, t_ext, t_stop)
        stop_at(solver, step_end[0])      # not past a knot or an event; the outputs interpolate
        state_event, _, t = solver.step(t, t_next)
        set_time(t)
        step_event = fmu.completed()
        due = [abs(t - e) <= 1e-13 for e in (nxt, t_knot, t_ext)]
        if due[1]:
            apply(t + 1e-15)      # the slope after the knot; the integrator goes on (a kink of x_in only)
        if state_event or step_event or due[0] or due[2]:
            f.enterEventMode()
            apply(t + 1e-15)
            while pending and pending[0][0] <= t + 1e-13:
                fmu.set("v_ext", pending.pop(0)[1])
            nxt = fmu.events()
            f.enterContinuousTimeMode()
            solver.reset(t)
        if abs(t - t_out) <= 1e-13:
            rows.append([t, *fmu.get(COLUMNS[1:])])
            n_out += 1
    f.terminate()
    f.freeInstance()
    table = np.array(rows)
    return Trace({c: table[:, k] for k, c in enumerate(COLUMNS)})
