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
