"""The ripple: how much of each pulse a fused train's force still shows (issue 35).

A muscle stimulated faster than it relaxes fuses its twitches: at 100 Hz the rat's force is
smooth. The model's force follows each pulse's calcium through the damper alone, so it can
carry several times the measured ripple at the same mean force. The measure here: the force
above RIPPLE_HZ (a 4th-order Butterworth high-pass run forwards and backwards, so it shifts
nothing), its RMS over each pulse period of a train's plateau (a pulse's onset to the next
one's, within a burst (fit/responses.py) and faster than RIPPLE_HZ: slower trains are
unfused, their ripple is the twitch itself; from RISE after the train's first pulse: before
it the content above RIPPLE_HZ is the rise's curvature, the twitch's shape), and the median
period over the trials. The median, because a quick release or a ramp's corner puts a step's
content above RIPPLE_HZ into a few periods of a train (measured on rat GMe1: pooled over the
samples, the step-ramps' steps make the measured ripple 1.2x where the median period's is
6.7x, as the isometric trains' 5.1x). The ratio is the predicted median's over the
measured's.
"""
from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt

from muscle_fmu.fit.responses import bursts
from muscle_fmu.fit.trials import Trial, pulse_onsets

RIPPLE_HZ = 50.0     # Hz: the ripple is the force above this frequency
ORDER = 4            # the high-pass's order
RISE = 0.05          # s: a train's rise, left out (5 periods at 100 Hz; the rats' half-rise 26-44 ms)


def periods(onsets: list[float]) -> list[tuple[float, float]]:
    """Each pulse's period on a train's plateau (RISE or more after the burst's first pulse),
    for trains faster than RIPPLE_HZ: to the next pulse of its burst."""
    return [(a, b) for burst in bursts(onsets) for a, b in zip(burst, burst[1:])
            if 1.0 / (b - a) > RIPPLE_HZ and a - burst[0] >= RISE - 1e-9]


def high_passed(time: np.ndarray, force: np.ndarray) -> np.ndarray:
    """The force above RIPPLE_HZ (uniform sampling, faster than 2 RIPPLE_HZ)."""
    sos = butter(ORDER, RIPPLE_HZ, "highpass", fs=1.0 / float(np.median(np.diff(time))), output="sos")
    return sosfiltfilt(sos, force)


def period_rms(time: np.ndarray, force: np.ndarray, spans: list[tuple[float, float]]) -> list[float]:
    """The RMS of the force above RIPPLE_HZ over each span."""
    hp = high_passed(time, force)
    out = []
    for a, b in spans:
        w = (time >= a) & (time < b)
        if w.any():
            out.append(float(np.sqrt(np.mean(hp[w] ** 2))))
    return out


def ratio(trials: list[Trial], settings: list[dict], times: list[np.ndarray], measured: list[np.ndarray],
          predicted: list[np.ndarray]) -> float | None:
    """The predicted force's median-period ripple over the measured's, over the trials' fast
    trains; None where no trial has one (or the sampling cannot see RIPPLE_HZ)."""
    meas, pred = [], []
    for tr, s, t, m, p in zip(trials, settings, times, measured, predicted):
        if len(t) < 3 * (ORDER + 1) or 1.0 / float(np.median(np.diff(t))) <= 2.0 * RIPPLE_HZ:
            continue
        spans = periods(pulse_onsets(tr, s))
        meas += period_rms(t, m, spans)
        pred += period_rms(t, p, spans)
    if not meas or not np.median(meas) > 0.0:
        return None
    return float(np.median(pred) / np.median(meas))
def of_fit(trials: list[Trial], res) -> float | None:
    """ratio() of a FitResult (identify.FitResult: its times, measured and predicted force)."""
    settings = [{**res.parameters, **tr.settings, **own} for tr, own in zip(trials, res.per_trial)]
    return ratio(trials, settings, res.times, res.measured, res.predicted)
