"""Start values from the data, before the search: the electrical stage from recorded
current, the dead time from the measured onset lag, and the fatigue mechanisms' drains
(k_sr of the SR store from the first pulse, k_fc of the force capacity from the sag of the
train; their table default, 0, means "off" and has no scale)."""
from __future__ import annotations

import copy

import numpy as np
from scipy.optimize import least_squares

from muscle_fmu import parallel
from muscle_fmu.fit.baseline import rest_level
from muscle_fmu.fit.entries import make_entry
from muscle_fmu.fit.lengths import steady
from muscle_fmu.fit.problem import Problem
from muscle_fmu.fit.trials import Trial, first_stimulus, pulse_onsets, stimulation
from muscle_fmu.model import equations as eq
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.stimulus import Charge

ELECTRICAL = ["R_in", "C", "R_ex"]
# --fatigue: the two mechanisms (docs/model.md, sections 4 and 5), by name
MECHANISMS = {"store": ["k_sr", "tau_sr"], "capacity": ["k_fc", "tau_fc"]}
FATIGUE = MECHANISMS["store"] + MECHANISMS["capacity"]
FATIGUE_FIRST_PULSE = 0.1        # k_sr starts where the first pulse uses a tenth of the store
SAG_FLOOR = 0.01                 # k_fc starts at a sag of at least 1 % over the train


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
    """t_0 = measured onset lag - the model's own lag with t_0 = 0 (median over trials, those
    held at their length where there are any: a moving length's force changes before the
    contraction does, and a stretch-shortening cycle's onset read there put the median at 0)."""
    probe = copy.copy(problem)            # same trials and resampled data, no dead time
    probe.params = {**problem.params, "t_0": 0.0}
    probe.entries = [e for e in problem.entries if e.name != "t_0"]
    model = probe.predict(np.zeros(len(probe.entries)))
    lags = []
    held = [steady(tr) for tr in problem.trials]
    for tr, (t, f), m, use in zip(problem.trials, problem.data, model, held):
        if any(held) and not use:
            continue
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
    ca = parallel.native_for(problem.library).run(settings, t, steps, outputs=("Ca",), length=trial.length)
    return float(np.max(ca))


def add_fatigue(problem: Problem, bounds: dict, names=MECHANISMS["store"]) -> None:
    """Append a mechanism's parameters to the fitted set. A drain's table default, 0, is "off"
    and has no scale to search from: unless --set gives one, k_sr starts where the first
    pulse draws FATIGUE_FIRST_PULSE of the store, and k_fc where the pulses of the longest
    train take the capacity down by the sag measured on it (at least SAG_FLOOR)."""
    have = {e.name for e in problem.entries}
    for name in names:
        if name in have:
            continue
        start = problem.params[name]
        if name in ("k_sr", "k_fc") and not start > 0.0:
            release = first_release(problem)
            if not release > 0.0:
                raise ModelError(f"--fatigue: the first pulse releases no calcium at the start values, "
                                 f"so {name} has nothing to fit; raise amplitude or give {name} with --set")
            if name == "k_sr":
                start = FATIGUE_FIRST_PULSE / release
            else:
                pulses, sag = longest_train(problem)
                start = max(sag, SAG_FLOOR) / (pulses * release)
        problem.entries.append(make_entry(name, None, start, bounds))
        problem.params[name] = start


def longest_train(problem: Problem) -> tuple[int, float]:
    """(pulses, sag) of the trial with the most pulses: the sag is the fraction of the force's
    rise above the resting tension lost between its peak and the end of the train (both
    smoothed over about 10 ms)."""
    best = (1, 0.0)
    for trial, (t, f), stim in zip(problem.trials, problem.data, problem.stims):
        settings = {**problem.params, **trial.settings}
        onsets = pulse_onsets(trial, settings)
        if len(onsets) <= best[0]:
            continue
        width = max(int(round(0.01 / max(float(np.median(np.diff(t))), 1e-9))), 1)
        during = (t >= onsets[0]) & (t <= onsets[-1] + settings["t_0"])
        if during.sum() < 2 * width:
            continue
        rise = np.convolve(f, np.ones(width) / width, mode="same")[during] - rest_level(t, f, stim)[0]
        peak = float(rise[width:-width].max()) if during.sum() > 3 * width else float(rise.max())
        sag = (peak - float(rise[-2 * width:-width].mean())) / peak if peak > 0.0 else 0.0
        best = (len(onsets), max(sag, 0.0))
    return best
