"""The ceiling beside each prediction. A muscle does not repeat itself exactly: the same
stimulation minutes later gives another trace, as the muscle potentiates or tires. Where
another recording in the same `predict` call has the same stimulation (the same pulses
relative to the first, amplitude and width), it serves as a "prediction" of the trial:
aligned at the first stimulus, its baseline solved as the model's is (problem.py). Its R2
is what no fixed-parameter model can beat by much; a prediction as good as the repeat is
the honest goal.
"""
from __future__ import annotations

import numpy as np

from muscle_fmu.fit.baseline import Spec
from muscle_fmu.fit.problem import score
from muscle_fmu.fit.trials import Trial, pulse_onsets

DIGITS = 5       # pulse times compared to 10 us


def signature(trial: Trial, settings: dict) -> tuple | None:
    onsets = pulse_onsets(trial, settings)
    if not onsets:
        return None
    relative = tuple(round(t - onsets[0], DIGITS) for t in onsets)
    steps = tuple(round(v, 6) for _, v in trial.v_ext_steps) if trial.v_ext_steps else ()
    return relative, round(settings.get("amplitude", 0.0), 6), round(settings.get("pulse_width", 0.0), 7), steps


def repeat_r2(spec: Spec, form: str, tau: float | None, t_r: np.ndarray, f_r: np.ndarray, s_r: float) -> float:
    """R2 of the recording (t_r, f_r) with its first stimulus at s_r as a prediction of the
    trial of `spec` (its baseline of `form`), over the times both cover."""
    shifted = spec.t - spec.t_stim + s_r
    keep = (shifted >= t_r[0]) & (shifted <= t_r[-1])
    if keep.sum() < 10:
        return float("nan")
    part = spec.restricted(keep)
    guess = np.interp(shifted[keep], t_r, f_r)
    if form in ("step", "step+drift") and not part.stepped:
        form = "drift" if form == "step+drift" else "rest"    # the repeat does not cover the tail
    b = part.solve(part.f - guess, guess, form, tau)
    return score(part.f, guess + b.curve(part.t, part.t_stim))[1]


def best_repeats(signatures: list, problem) -> list[tuple[int, float] | None]:
    """Per trial of `problem`: (index of the repeat, its R2), the best of those with the same
    signature, each baseline of the trial's own form."""
    out = []
    for i, sig in enumerate(signatures):
        found = None
        for j, other in enumerate(signatures):
            if j == i or sig is None or other != sig:
                continue
            r2 = repeat_r2(problem.specs[i], problem.forms[i], problem.taus[i], *problem.data[j], problem.stims[j])
            if np.isfinite(r2) and (found is None or r2 > found[1]):
                found = (j, r2)
        out.append(found)
    return out
