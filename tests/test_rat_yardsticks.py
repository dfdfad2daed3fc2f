"""The yardsticks docs/make_rat_gm.py reports for issue 35 (the SSC's ripple and its per-burst
ratios), on signals whose answer is known by construction."""
import importlib.util
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "docs" / "make_rat_gm.py"


@pytest.fixture(scope="module")
def rat():
    spec = importlib.util.spec_from_file_location("make_rat_gm", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _pred(t, measured, predicted, onsets):
    steps = [s for o in onsets for s in ((o, 6.6), (o + 5e-3, 0.0))]
    return SimpleNamespace(time=t, measured=measured, predicted=predicted,
                           trial=SimpleNamespace(v_ext_steps=steps))


def test_the_ripple_is_the_ratio_of_the_100_hz_amplitudes(rat):
    """A 1 Hz ramp (removed by the 50 Hz high-pass) plus 100 Hz ripples of 2 mN and 9 mN:
    the ratio is 4.5 within 1 %, whatever the slow part."""
    t = np.arange(0.0, 2.0, 5e-4)
    slow = 3.0 * np.sin(2 * np.pi * 1.0 * t)
    onsets = [0.5 + 0.01 * k for k in range(100)]
    ripple = np.sin(2 * np.pi * 100.0 * t)
    pred = _pred(t, slow + 2e-3 * ripple, 1.2 * slow + 9e-3 * ripple, onsets)
    assert rat.ripple(pred, "SSC") == pytest.approx(4.5, rel=0.01)


def test_per_burst_ratios_are_measured_over_predicted_peaks_above_each_burst_s_rest(rat):
    """Two bursts 0.4 s apart; measured peaks 2.0 and 1.5 N above a 0.3 N rest, predicted
    2.0 and 2.0: ratios 1.0 and 0.75."""
    t = np.arange(0.0, 1.5, 5e-4)
    first, second = [0.3 + 0.01 * k for k in range(10)], [0.7 + 0.01 * k for k in range(10)]

    def bumps(heights):
        f = np.full(len(t), 0.3)
        for start, h in zip((0.3, 0.7), heights):
            w = (t >= start) & (t < start + 0.2)
            f[w] += h * np.sin(np.pi * (t[w] - start) / 0.2)
        return f
    pred = _pred(t, bumps((2.0, 1.5)), bumps((2.0, 2.0)), first + second)
    assert rat.burst_ratios(pred) == pytest.approx([1.0, 0.75], rel=1e-3)


def test_the_drag_at_rest_is_the_misfit_outside_the_bursts_and_their_relaxation(rat):
    """A burst at 0.3-0.39 s and one at 0.8-0.89 s: the prediction is 1 N off from each burst's
    first pulse to 0.1 s after its last (the muscle still relaxing) and 50 mN off elsewhere; the
    yardstick sees only the 50 mN (the record's last 50 ms are left out too, where it is 2 N off)."""
    t = np.arange(0.0, 1.5, 5e-4)
    onsets = [0.3 + 0.01 * k for k in range(10)] + [0.8 + 0.01 * k for k in range(10)]
    measured = 0.1 + 0.01 * np.sin(2 * np.pi * 3.0 * t)
    off = np.full(len(t), 0.05)
    off[((t >= 0.3) & (t <= 0.49)) | ((t >= 0.8) & (t <= 0.99))] = 1.0
    off[t > t[-1] - 0.05] = 2.0
    pred = _pred(t, measured, measured + off, onsets)
    pred.trial.time = t
    assert rat.rest_misfit(pred) == pytest.approx(0.05, rel=1e-12)


def test_the_relaxation_is_peak_to_half_of_the_active_force(rat):
    """Four pulses from 0.3 s on a 0.2 N rest; the force rises to 2.2 N and then decays
    exponentially to the rest with 10 ms (measured) and 20 ms (predicted): peak to half is
    tau ln 2, 6.93 and 13.86 ms, within one sample (0.1 ms)."""
    t = np.arange(0.0, 0.8, 1e-4)
    onsets = [0.3 + 0.01 * k for k in range(4)]

    def force(tau):
        f = np.full(len(t), 0.2)
        rise, after = (t >= 0.3) & (t < 0.35), t >= 0.35
        f[rise] += 2.0 * (t[rise] - 0.3) / 0.05
        f[after] += 2.0 * np.exp(-(t[after] - 0.35) / tau)
        return f
    pulses, measured, predicted = rat.relaxation(_pred(t, force(0.010), force(0.020), onsets))
    assert pulses == 4
    assert measured == pytest.approx(1e3 * 0.010 * np.log(2.0), abs=0.1)
    assert predicted == pytest.approx(1e3 * 0.020 * np.log(2.0), abs=0.1)
