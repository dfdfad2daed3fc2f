"""The muscle as a pythonfmu Co-Simulation FMU from the Python reference model
(build/muscle_py.fmu), for users who want to change the equations without a C compiler.

Its variables are the one table's (src/muscle_fmu/model/variables.py: the same names,
value references, units, defaults and descriptions, generated here, not retyped). Each
fmi2DoStep adds the pulse edges of [t, t + h) to the voltage history (amplitude,
pulse_width and v_ext as set before the step, as in the C FMU) and integrates calcium
and x_ce over the step with the reference solver's pieces (every delayed edge, threshold
crossing and sigmoid window a piece boundary). It needs muscle_fmu importable in the
host's Python.
"""
from __future__ import annotations

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability

from muscle_fmu.model import reference
from muscle_fmu.model.params import resolve
from muscle_fmu.model.stimulus import Charge
from muscle_fmu.model.variables import INPUTS, OUTPUTS, PARAMETERS
from muscle_fmu.control.controller_fmu import RealWithUnit, insert_unit_definitions


def _rest_outputs() -> dict[str, float]:
    p = resolve({})
    tr = reference.outputs_trace(p, [0.0], [0.0], [0.0], [reference.rest_state(p)])
    return {o.name: float(tr[o.name][0]) for o in OUTPUTS}


class MusclePy(Fmi2Slave):
    author = "muscle-fmu"
    description = "Skeletal-muscle contraction under electrical stimulation: the Python reference model"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        rest = _rest_outputs()
        for v in PARAMETERS + INPUTS:
            setattr(self, v.name, float(v.start))
            kind = dict(causality=Fmi2Causality.parameter,
                        variability=Fmi2Variability.tunable if v.variability == "tunable" else Fmi2Variability.fixed) \
                if v.causality == "parameter" else dict(causality=Fmi2Causality.input)
            self.register_variable(RealWithUnit(v.name, unit=v.unit, start=float(v.start), description=v.description,
                                                **kind))
        for v in OUTPUTS:
            setattr(self, v.name, rest[v.name])
            self.register_variable(RealWithUnit(v.name, unit=v.unit, start=rest[v.name], initial=Fmi2Initial.exact,
                                                causality=Fmi2Causality.output, description=v.description))

    def to_xml(self, model_options=dict()):
        from muscle_fmu.fmu.model_description import UNITS
        used = sorted({v.unit for v in PARAMETERS + INPUTS + OUTPUTS})
        units = {u: {**UNITS[u][0], **({"factor": UNITS[u][1]} if UNITS[u][1] != 1.0 else {})} for u in used}
        return insert_unit_definitions(super().to_xml(model_options), units)

    def exit_initialization_mode(self):
        self.p = resolve({v.name: getattr(self, v.name) for v in PARAMETERS + INPUTS})
        self.y = reference.rest_state(self.p)
        self.history = []                 # (time, electrode voltage from then on)
        self.next_onset = self.p["train_start"] if self.p["frequency"] > 0.0 else np.inf
        self.onset_count = 0
        self.pulse_end, self.pulse_amp, self.v_ext_now = -np.inf, 0.0, self.p["v_ext"]
        self._set_outputs(0.0, 0.0, 0.0)             # at rest, for the parameters set

    def _set_outputs(self, t, q, v):
        tr = reference.outputs_trace(self.p, [t], [q], [v], [self.y])
        for var in OUTPUTS:
            setattr(self, var.name, float(tr[var.name][0]))

    def _voltage(self, t) -> float:
        on = self.pulse_end > t
        return (self.pulse_amp if on else 0.0) + self.v_ext_now

    def _edges(self, t, h):
        """Pulse edges in [t, t + h) with the inputs as set now; v_ext from t on."""
        p = {**self.p, **{v.name: getattr(self, v.name) for v in PARAMETERS + INPUTS}}
        if self.v_ext != self.v_ext_now:
            self.v_ext_now = self.v_ext
            self.history.append((t, self._voltage(t)))
        end = p["train_start"] + p["train_duration"]
        while True:
            t_next = min(self.next_onset, self.pulse_end if self.pulse_end >= t else np.inf)
            if not t_next < t + h:
                return
            if t_next == self.pulse_end:
                self.pulse_end = -np.inf
            else:
                if p["frequency"] <= 0.0 or not self.next_onset < end:
                    self.next_onset = np.inf
                    continue
                self.pulse_amp, self.pulse_end = p["amplitude"], self.next_onset + p["pulse_width"]
                self.onset_count += 1
                self.next_onset = p["train_start"] + self.onset_count / p["frequency"]
            self.history.append((t_next, self._voltage(t_next)))

    def do_step(self, current_time, step_size):
        t, h = current_time, step_size
        self._edges(t, h)
        p = self.p
        charge = Charge.build(p, self.history)
        pts = [x for x in reference.breakpoints(p, charge, t + h) if t < x < t + h]
        pts = [t, *pts, t + h]
        rhs = reference.rhs_factory(p, charge)
        atol = reference.tolerances(p)
        out = np.empty((1, len(self.y)))
        for a, b in zip(pts[:-1], pts[1:]):
            self.y = reference.integrate_piece(rhs, a, b, self.y, np.array([t + h]), out, reference.RTOL,
                                               atol, "DOP853", reference._stretch_event(p))
        self._set_outputs(t + h, charge.q(t + h), charge.voltage(t + h))
        return True
