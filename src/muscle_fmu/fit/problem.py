"""The joint residuals of a fit: every trial resampled, run through the batch library and
weighted so that each counts alike; the data's noise level and the tolerance it allows.

Each trial's baseline (the force the model does not make) is solved in closed form: an
offset that is the trial's resting tension (the mean before its first stimulus, less the
model's own rest) and may move from it only by a margin (OFFSET_SIGMAS noise levels, or
the user's), so that it can never absorb a contraction; with `baseline="drift"` also a
linear drift of the resting tension over the recording.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from muscle_fmu import parallel
from muscle_fmu.fit.entries import Entry
from muscle_fmu.fit.trials import Trial, first_stimulus, pulse_onsets, resample, stimulation
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import check_values

WEIGHTS = ("range", "noise", "none")
BASELINES = ("rest", "drift")
OFFSET_SIGMAS = 3.0      # noise levels an offset may move away from the resting tension
MIN_REST_SAMPLES = 4     # fewer samples before the stimulus: no resting tension to hold to
MIN_AFTER = 0.1          # s of recording after the first stimulus: a twitch's rise and most of its fall
MIN_RISE = 5.0           # noise levels the force must rise after the stimulus to be a contraction


@dataclass
class Baseline:
    """f = model + offset + drift (t - t_stim): offset [N] at the first stimulus, drift [N/s]."""
    offset: float
    drift: float = 0.0

    def curve(self, t: np.ndarray, t_stim: float) -> np.ndarray:
        return self.offset + self.drift * (t - t_stim)


def check_fittable(trial: Trial, settings: dict, t: np.ndarray, f: np.ndarray, t_stim: float) -> None:
    """Refuse, with the reason, a trial that no fit can use: no stimulus, too short a
    recording after it, or no contraction above the noise (its own settings first)."""
    try:
        check_values(trial.settings)
    except ModelError as e:
        raise ModelError(f"{trial.file}: {e}") from None
    if not pulse_onsets(trial, settings) and not any(v != 0.0 for _, v in trial.v_ext_steps):
        raise ModelError(f"{trial.file}: no stimulus (no pulse in its protocol, gate or voltage): nothing to fit")
    after = float(t[-1] - t_stim)
    if after < MIN_AFTER:
        raise ModelError(f"{trial.file}: the recording ends {after * 1e3:.3g} ms after the first stimulus; "
                         f"expected at least {MIN_AFTER * 1e3:g} ms (one twitch)")
    base, noise = rest_level(t, f, t_stim)
    rise = float(np.max(np.abs(f[t >= t_stim] - base)))
    if not rise > MIN_RISE * noise:
        raise ModelError(f"{trial.file}: the force moves at most {rise:.3g} N from its resting tension after the "
                         f"stimulus, within {MIN_RISE:g} noise levels ({noise:.3g} N): a flat trial, nothing to fit")


def rest_level(t: np.ndarray, f: np.ndarray, t_stim: float) -> tuple[float, float]:
    """The resting tension before the first stimulus and the noise of one sample."""
    pre = f[t < t_stim]
    if len(pre) < MIN_REST_SAMPLES:
        return float(f[0]), trial_noise(f)
    return float(pre.mean()), trial_noise(pre)


def solve_baseline(t: np.ndarray, r: np.ndarray, t_stim: float, margin: float, drift: bool) -> Baseline:
    """The baseline that best explains r = data - model, its offset held within `margin` of
    the pre-stimulus mean of r (the least squares optimum of a convex quadratic on an
    interval is the clipped free optimum)."""
    pre = t < t_stim
    held = int(pre.sum()) >= MIN_REST_SAMPLES
    s = t - t_stim
    if not drift:
        o = float(r.mean())
        return Baseline(float(np.clip(o, r[pre].mean() - margin, r[pre].mean() + margin)) if held else o)
    (o, d), *_ = np.linalg.lstsq(np.column_stack([np.ones_like(s), s]), r, rcond=None)
    if held:
        c = float(np.mean(r[pre] - d * s[pre]))
        if abs(o - c) > margin:
            o = float(np.clip(o, c - margin, c + margin))
            d = float(np.dot(s, r - o) / np.dot(s, s))
    return Baseline(float(o), float(d))


def trial_noise(f: np.ndarray) -> float:
    """The force noise of one trial, from the spread of successive differences (robust for
    smooth signals: MAD / 0.6745 / sqrt 2)."""
    d = np.diff(f)
    return float(np.median(np.abs(d - np.median(d)))) / 0.6745 / math.sqrt(2.0)


class Problem:
    """Residuals of all trials as a function of the scaled vector z. Picklable: it carries the
    batch library's bytes, so a worker process (or a Dask worker elsewhere) can run it."""

    def __init__(self, trials: list[Trial], params: dict, entries: list[Entry], library: bytes, dt: float,
                 baseline: str = "rest", offset_margin: float | None = None):
        if baseline not in BASELINES:
            raise ModelError(f"--baseline {baseline}: expected one of {', '.join(BASELINES)}")
        self.trials, self.params, self.entries, self.library = trials, params, entries, library
        self.data = [resample(tr, dt) for tr in trials]
        self.rtol = 0.0          # 0: the integrator's default accuracy
        self.runs = 0
        self.weights = [1.0] * len(trials)   # each trial's residuals are multiplied by its weight
        self.drift = baseline == "drift"
        self.stims = [first_stimulus(tr, {**params, **tr.settings}) for tr in trials]
        for tr, (t, f), s in zip(trials, self.data, self.stims):
            check_fittable(tr, {**params, **tr.settings}, t, f, s)
        self.margins = [offset_margin if offset_margin is not None else OFFSET_SIGMAS * rest_level(t, f, s)[1]
                        for (t, f), s in zip(self.data, self.stims)]

    def sse(self, z) -> float | None:
        """Summed squared residual, or None where the model refuses the parameters."""
        try:
            return float(np.sum(self.residuals(z)[0] ** 2))
        except ModelError:
            return None

    def values(self, z) -> tuple[dict, list[dict]]:
        shared, per = dict(self.params), [dict() for _ in self.trials]
        for e, zi in zip(self.entries, z):
            (shared if e.trial is None else per[e.trial])[e.name] = e.to_p(float(zi))
        return shared, per

    def predict(self, z) -> list[np.ndarray]:
        shared, per = self.values(z)
        out = []
        for tr, (t, _), own in zip(self.trials, self.data, per):
            settings, steps = stimulation(tr, {**shared, **tr.settings, **own})
            out.append(parallel.native_for(self.library).run(settings, t, steps, rtol=self.rtol))
            self.runs += 1
        return out

    def fitted(self, z, models: list[np.ndarray] | None = None) -> tuple[list[np.ndarray], list[Baseline]]:
        """Per trial the model's force (from `models`, or run at z) with its baseline, and the
        baselines."""
        fits, baselines = [], []
        for (t, f), m, s, margin in zip(self.data, models or self.predict(z), self.stims, self.margins):
            baselines.append(solve_baseline(t, f - m, s, margin, self.drift))
            fits.append(m + baselines[-1].curve(t, s))
        return fits, baselines

    def residuals(self, z) -> tuple[np.ndarray, list[Baseline]]:
        """Weighted force residuals with each trial's baseline removed, and the baselines (the
        weight is constant per trial, so it does not change the baseline)."""
        fits, baselines = self.fitted(z)
        return np.concatenate([w * (f - m) for (_, f), m, w in zip(self.data, fits, self.weights)]), baselines


def score(f: np.ndarray, fit: np.ndarray) -> tuple[float, float]:
    """(RMSE [N], R2) of a fitted or predicted force against the recorded one."""
    sse = float(np.sum((f - fit) ** 2))
    return math.sqrt(sse / len(f)), 1.0 - sse / float(np.sum((f - f.mean()) ** 2))


def noise_level(problem: Problem) -> float:
    """The smallest force noise over the trials (trial_noise)."""
    return min(trial_noise(f) for _, f in problem.data)


def trial_weights(problem: Problem, how: str) -> list[float]:
    """Weights that make every trial count alike in a joint fit: 1/(force range) ("range": a
    twitch of 50 mN weighs as much as a 2.6 N tetanus), 1/(noise level) ("noise"), or 1
    ("none": the summed squared error in N^2, where the largest force dominates). Scaled so
    that the mean weight is 1."""
    if how not in WEIGHTS:
        raise ModelError(f"--weights {how}: expected one of {', '.join(WEIGHTS)}")
    if how == "none":
        return [1.0] * len(problem.data)
    scales = [float(np.ptp(f)) if how == "range" else trial_noise(f) for _, f in problem.data]
    if not all(s > 0.0 for s in scales):
        raise ModelError(f"--weights {how}: a trial has no force {'range' if how == 'range' else 'noise'} "
                         "to weigh it by; use --weights none")
    w = [1.0 / s for s in scales]
    mean = sum(w) / len(w)
    return [x / mean for x in w]


def fit_tolerance(problem: Problem) -> float:
    """The integrator's tolerance during the fit: model error (~10 rtol x the force range)
    a hundredth of the noise, held to [1e-9, 1e-6]."""
    span = max(float(np.ptp(f)) for _, f in problem.data) or 1.0
    return float(min(1e-6, max(1e-9, 1e-3 * noise_level(problem) / span)))
