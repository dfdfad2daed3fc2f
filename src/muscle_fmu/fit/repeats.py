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

from muscle_fmu.fit.problem import score, solve_baseline
from muscle_fmu.fit.trials import Trial, pulse_onsets

DIGITS = 5       # pulse times compared to 10 us


def signature(trial: Trial, settings: dict) -> tuple | None:
    onsets = pulse_onsets(trial, settings)
    if not onsets:
        return None
    relative = tuple(round(t - onsets[0], DIGITS) for t in onsets)
    steps = tuple(round(v, 6) for _, v in trial.v_ext_steps) if trial.v_ext_steps else ()
    return relative, round(settings.get("amplitude", 0.0), 6), round(settings.get("pulse_width", 0.0), 7), steps


def repeat_r2(t: np.ndarray, f: np.ndarray, s: float, margin: float, drift: bool,
              t_r: np.ndarray, f_r: np.ndarray, s_r: float) -> float:
    """R2 of the recording (t_r, f_r) with its first stimulus at s_r as a prediction of
    (t, f) with its first stimulus at s, over the times both cover."""
    shifted = t - s + s_r
    keep = (shifted >= t_r[0]) & (shifted <= t_r[-1])
    if keep.sum() < 10:
        return float("nan")
    tk, fk = t[keep], f[keep]
    guess = np.interp(shifted[keep], t_r, f_r)
    b = solve_baseline(tk, fk - guess, s, margin, drift)
    return score(fk, guess + b.curve(tk, s))[1]


def best_repeats(signatures: list, data: list, stims: list[float], margins: list[float], drift: bool
                 ) -> list[tuple[int, float] | None]:
    """Per trial: (index of the repeat, its R2), the best of those with the same signature."""
    out = []
    for i, sig in enumerate(signatures):
        found = None
        for j, other in enumerate(signatures):
            if j == i or sig is None or other != sig:
                continue
            r2 = repeat_r2(*data[i], stims[i], margins[i], drift, *data[j], stims[j])
            if np.isfinite(r2) and (found is None or r2 > found[1]):
                found = (j, r2)
        out.append(found)
    return out
