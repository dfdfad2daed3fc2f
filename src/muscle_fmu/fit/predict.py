"""`muscle-fmu predict`: a fit run on recordings it was not fitted to (cross-validation).

The parameters come from FIT.json (or .ssv); each trial brings its stimulation and
settings exactly as for `identify` (columns, gate, sidecar). Per trial the baseline is
solved as `identify` solves it (problem.py: the offset held to the resting tension, and
with baseline "drift" a linear drift); nothing else is fitted. Every run is at the
integrator's default accuracy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from muscle_fmu import parallel
from muscle_fmu.fit import ding, trust
from muscle_fmu.fit.problem import Problem, solve_baseline
from muscle_fmu.fit.trials import Trial
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve


@dataclass
class Prediction:
    trial: Trial
    time: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray      # offset included
    offset: float
    rmse: float
    r2: float
    drift: float = 0.0
    ding_r2: float | None = None      # the Ding 2003 baseline's, where the fit carries it

    def as_json(self) -> dict:
        return {"file": self.trial.file, "rmse": self.rmse, "r2": self.r2, "offset": self.offset,
                "drift": self.drift, "ding2003_r2": self.ding_r2}


def predict(parameters: dict, trials: list[Trial], fmu, base: dict | None = None, dt: float = 5e-4,
            baseline: str = "rest", offset_margin: float | None = None, ding_parameters: dict | None = None
            ) -> list[Prediction]:
    shared = {**parameters, **(base or {})}
    for tr in trials:
        settings = {**shared, **tr.settings}
        if "stim" in tr.data and not tr.amplitude_known and "amplitude" not in settings:
            raise ModelError(f"{tr.file}: a stim gate gives the pulse times, not their amplitude: put "
                             "\"amplitude\" in its sidecar JSON or give --set amplitude=VOLTS")
        resolve(settings)
    problem = Problem(trials, shared, [], parallel.library_bytes(fmu), dt, baseline, offset_margin)
    out = []
    for tr, (t, f), m, s, margin in zip(trials, problem.data, problem.predict([]), problem.stims, problem.margins):
        b = solve_baseline(t, f - m, s, margin, problem.drift)
        fit = m + b.curve(t, s)
        sse = float(np.sum((f - fit) ** 2))
        out.append(Prediction(tr, t, f, fit, b.offset, math.sqrt(sse / len(f)),
                              1.0 - sse / float(np.sum((f - f.mean()) ** 2)), b.drift))
    if ding_parameters:
        for p, r2 in zip(out, ding.predict(problem, ding_parameters).r2):
            p.ding_r2 = r2
    return out


def table(preds: list[Prediction]) -> str:
    lines = [f"{p.trial.name:24s} RMSE {p.rmse:.4g} N  R2 {p.r2:.4f}"
             + (f" (Ding 2003: {p.ding_r2:.4f})" if p.ding_r2 is not None else "") + f"  offset {p.offset:.4g} N"
             for p in preds]
    with_ding = [p for p in preds if p.ding_r2 is not None]
    lines += [f"warning: {w}" for w in trust.against_baseline([p.trial.name for p in with_ding],
                                                              [p.r2 for p in with_ding],
                                                              [p.ding_r2 for p in with_ding], "predicts")]
    return "\n".join(lines)


def plot(preds: list[Prediction], path) -> None:
    from muscle_fmu.fit import report
    report.plot_traces([(p.trial.name, p.time, p.measured, p.predicted, f"predicted (R2 {p.r2:.3f})")
                        for p in preds], path)
