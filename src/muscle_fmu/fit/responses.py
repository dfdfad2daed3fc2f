"""Stimuli the muscle did not answer: a burst of pulses the stimulus channel marks while the
force stays at rest (GMe1 SSC PB02_2's third burst: 30 pulses, no contraction; a failed contact
or a nerve block), found by name so that identify and predict can say so and predict can give
its figures without such trials.

A burst is a run of pulse onsets with no gap longer than BURST_GAP between them. It is
unanswered where the model (the fit) rises by more than MODEL_RISE noise levels over the
burst's window (from its first onset plus t_0 to ANSWER_WINDOW after its last) and the
recorded force stays within FLAT noise levels of its level before the burst (a fit that is
merely too strong, with the force rising, is no unanswered stimulus).
"""
from __future__ import annotations

import numpy as np

from muscle_fmu.fit.baseline import trial_noise
from muscle_fmu.fit.trials import Trial, pulse_onsets

BURST_GAP = 0.05       # s between onsets that ends a burst
ANSWER_WINDOW = 0.1    # s after a burst's last onset (plus t_0) where its contraction is looked for
MODEL_RISE = 10.0      # noise levels the model must rise for a burst to count
FLAT = 5.0             # noise levels: a recorded rise below this is no answer


def bursts(onsets: list[float]) -> list[list[float]]:
    """The onsets grouped into bursts (BURST_GAP)."""
    out: list[list[float]] = []
    for t in sorted(onsets):
        if out and t - out[-1][-1] <= BURST_GAP:
            out[-1].append(t)
        else:
            out.append([t])
    return out


def of_trial(tr: Trial, settings: dict, t: np.ndarray, f: np.ndarray, model: np.ndarray) -> list[str]:
    """unanswered() for a trial under `settings` (its pulses, and t_0)."""
    return unanswered(tr.name, t, f, model, pulse_onsets(tr, settings), settings["t_0"])


def unanswered(name: str, t: np.ndarray, f: np.ndarray, model: np.ndarray, onsets: list[float],
               t_0: float) -> list[str]:
    """One sentence per burst of `onsets` that the recorded force `f` does not answer where the
    `model` (the fit, on the same times) does."""
    noise = trial_noise(f)
    groups = bursts(onsets)
    out = []
    for k, burst in enumerate(groups):
        start, end = burst[0] + t_0, burst[-1] + t_0 + ANSWER_WINDOW
        before = (t >= burst[0] - BURST_GAP) & (t < start)
        window = (t >= start) & (t <= end)
        if before.sum() < 2 or window.sum() < 2:
            continue
        rise_f = float(f[window].max() - np.median(f[before]))
        rise_m = float(model[window].max() - np.median(model[before]))
        if rise_m > MODEL_RISE * noise and rise_f < FLAT * noise:
            out.append(f"{name}: burst {k + 1} of {len(groups)} ({len(burst)} pulse{'s' if len(burst) > 1 else ''} "
                       f"from {burst[0]:.4g} s) is not answered: the stimulus channel marks it, the force rises "
                       f"{rise_f:.3g} N where the fit rises {rise_m:.3g} N (a stimulus the muscle did not get: a "
                       "failed contact or a nerve block; leave the trial out, or cut the burst from its stim column)")
    return out
