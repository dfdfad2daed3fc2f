"""The joint residuals of a fit: every trial resampled, run through the batch library and
weighted so that each counts alike; the data's noise level and the tolerance it allows."""
from __future__ import annotations

import math

import numpy as np

from muscle_fmu import parallel
from muscle_fmu.fit.entries import Entry
from muscle_fmu.fit.trials import Trial, resample, stimulation
from muscle_fmu.model.equations import ModelError

WEIGHTS = ("range", "noise", "none")


def trial_noise(f: np.ndarray) -> float:
    """The force noise of one trial, from the spread of successive differences (robust for
    smooth signals: MAD / 0.6745 / sqrt 2)."""
    d = np.diff(f)
    return float(np.median(np.abs(d - np.median(d)))) / 0.6745 / math.sqrt(2.0)


class Problem:
    """Residuals of all trials as a function of the scaled vector z. Picklable: it carries the
    batch library's bytes, so a worker process (or a Dask worker elsewhere) can run it."""

    def __init__(self, trials: list[Trial], params: dict, entries: list[Entry], library: bytes, dt: float):
        self.trials, self.params, self.entries, self.library = trials, params, entries, library
        self.data = [resample(tr, dt) for tr in trials]
        self.rtol = 0.0          # 0: the integrator's default accuracy
        self.runs = 0
        self.weights = [1.0] * len(trials)   # each trial's residuals are multiplied by its weight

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

    def residuals(self, z) -> tuple[np.ndarray, list[float]]:
        """Weighted force residuals with each trial's offset (mean residual) removed, and the
        offsets (the weight is constant per trial, so the offset is the plain mean)."""
        res, offsets = [], []
        for (t, f), model, w in zip(self.data, self.predict(z), self.weights):
            r = f - model
            offsets.append(float(r.mean()))
            res.append(w * (r - offsets[-1]))
        return np.concatenate(res), offsets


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
