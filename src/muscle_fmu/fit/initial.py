"""Start values from the data, before the search: the electrical stage from recorded
current, the dead time from the measured onset lag, and the SR store's k_sr from the
first pulse (its table default, 0, means "off" and has no scale)."""
from __future__ import annotations

import copy

import numpy as np
from scipy.optimize import least_squares

from muscle_fmu import parallel
from muscle_fmu.fit.entries import make_entry
from muscle_fmu.fit.problem import Problem
from muscle_fmu.fit.trials import Trial, first_stimulus, stimulation
from muscle_fmu.model import equations as eq
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.stimulus import Charge

ELECTRICAL = ["R_in", "C", "R_ex"]
FATIGUE = ["k_sr", "tau_sr"]     # --fatigue: the SR store of the extension (docs/model.md, section 4)
FATIGUE_FIRST_PULSE = 0.1        # k_sr starts where the first pulse uses a tenth of the store


def fit_electrical(trials: list[Trial], params: dict) -> dict[str, float]:
    """R_in, C, R_ex from recorded voltage and current (paper, Fig. 6)."""
    use = [tr for tr in trials if "v" in tr.data and "i" in tr.data]
    if not use:
        return {}
    x0 = np.log([params[n] for n in ELECTRICAL])

    def resid(x):
        p = {**params, **dict(zip(ELECTRICAL, np.exp(x)))}
        out = []
        for tr in use:
            charge = Charge.build(p, tr.v_ext_steps)
            model = np.array([eq.current(charge.q(t), charge.voltage(t), p) for t in tr.time])
            out.append((tr.data["i"] - model) / max(np.abs(tr.data["i"]).max(), 1e-30))
        return np.concatenate(out)

    sol = least_squares(resid, x0, x_scale=1.0, xtol=1e-12, ftol=1e-12)
    return dict(zip(ELECTRICAL, map(float, np.exp(sol.x))))


def onset_level(t: np.ndarray, f: np.ndarray, before: float) -> float:
    """Fraction of the rise at which to time the onset: 10 %, or higher if the noise
    before the stimulus (5 sigma) needs it."""
    pre = f[t < before]
    rise = f.max() - (pre.mean() if len(pre) > 3 else f[0])
    noise = pre.std() if len(pre) > 3 else 0.0
    return min(0.5, max(0.1, 5.0 * noise / rise)) if rise > 0.0 else 0.1


def _crossing(t, f, before, y):
    above = np.nonzero((f > y) & (t >= before))[0]
    if not len(above):
        return None
    k = above[0]
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (t[k] - t[k - 1]) * (y - f[k - 1]) / (f[k] - f[k - 1]))


def onset(t: np.ndarray, f: np.ndarray, before: float, level: float) -> float | None:
    """Force onset after `before`: the line through the crossings of `level` and 2 x `level`
    of the rise, extrapolated back to the baseline (less dependent on the rise's speed
    than a threshold crossing)."""
    pre = f[t < before]
    base = pre.mean() if len(pre) > 3 else f[0]
    rise = f.max() - base
    if rise <= 0.0:
        return None
    t1, t2 = (_crossing(t, f, before, base + k * level * rise) for k in (1, 2))
    if t1 is None or t2 is None:
        return None
    return max(before, 2.0 * t1 - t2)


def dead_time_from_lag(problem: Problem) -> float | None:
    """t_0 = measured onset lag - the model's own lag with t_0 = 0 (median over trials)."""
    probe = copy.copy(problem)            # same trials and resampled data, no dead time
    probe.params = {**problem.params, "t_0": 0.0}
    probe.entries = [e for e in problem.entries if e.name != "t_0"]
    model = probe.predict(np.zeros(len(probe.entries)))
    lags = []
    for tr, (t, f), m in zip(problem.trials, problem.data, model):
        s = first_stimulus(tr, {**problem.params, **tr.settings})
        level = onset_level(t, f, s)     # the same level for data and model: no bias from noise
        a, b = onset(t, f, s, level), onset(t, m, s, level)
        if a is not None and b is not None:
            lags.append(a - b)
    return float(np.median(lags)) if lags else None


def first_release(problem: Problem) -> float:
    """Calcium released by the first pulse of the first trial at the start values, with
    the extension off: the peak of Ca within 3 ms of the delayed first onset."""
    shared, per = problem.values(np.zeros(len(problem.entries)))
    trial = problem.trials[0]
    settings, steps = stimulation(trial, {**shared, **trial.settings, **per[0], "k_sr": 0.0})
    t_on = first_stimulus(trial, settings) + settings["t_0"]
    t = t_on + np.linspace(0.0, 3e-3, 301)
    ca = parallel.native_for(problem.library).run(settings, t, steps, outputs=("Ca",))
    return float(np.max(ca))


def add_fatigue(problem: Problem, bounds: dict, names=FATIGUE) -> None:
    """Append the store's parameters (k_sr, tau_sr) to the fitted set. k_sr's table default, 0,
    is "off" and has no scale to search from: unless --set gives one, it starts where the
    first pulse draws FATIGUE_FIRST_PULSE of the store."""
    have = {e.name for e in problem.entries}
    for name in names:
        if name in have:
            continue
        start = problem.params[name]
        if name == "k_sr" and not start > 0.0:
            release = first_release(problem)
            if not release > 0.0:
                raise ModelError("--fatigue: the first pulse releases no calcium at the start values, "
                                 "so the store has nothing to fit; raise amplitude or give k_sr with --set")
            start = FATIGUE_FIRST_PULSE / release
        problem.entries.append(make_entry(name, None, start, bounds))
        problem.params[name] = start
