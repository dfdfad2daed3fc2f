"""The ripple measure (fit/ripple.py): the force's RMS above 50 Hz over each pulse period of
the fused trains, the predicted median over the measured. Checked against signals whose
ripple is known in closed form."""
import numpy as np
import pytest

from muscle_fmu.fit import ripple
from muscle_fmu.fit.trials import Trial

DT = 5e-4
TRAIN = [0.3 + 0.01 * k for k in range(40)]     # 100 Hz for 0.4 s


def _trial(onsets):
    """A trial whose gate marks 1 ms pulses at `onsets`."""
    steps = []
    for a in onsets:
        steps += [(a, 1.0), (a + 1e-3, 0.0)]
    return Trial(file="synthetic.csv", time=np.arange(0.0, 1.0, DT), data={}, settings={}, v_ext_steps=steps)


def _force(t, amplitude, hz):
    """A slow contraction (nothing above 10 Hz) with a sinusoidal ripple of `amplitude`."""
    slow = 10.0 * np.exp(-((t - 0.5) / 0.15) ** 2)
    return slow + amplitude * np.sin(2 * np.pi * hz * t)


def test_the_ratio_is_that_of_the_ripples_amplitudes():
    tr = _trial(TRAIN)
    t = tr.time
    r = ripple.ratio([tr], [{}], [t], [_force(t, 0.02, 100.0)], [_force(t, 0.08, 100.0)])
    assert r == pytest.approx(4.0, rel=0.01)
    # a smooth prediction has no ripple: the slow curve's content above 50 Hz is below 1e-3 of it
    assert ripple.ratio([tr], [{}], [t], [_force(t, 0.02, 100.0)], [_force(t, 0.0, 100.0)]) < 1e-3


def test_a_step_in_a_few_periods_does_not_move_it():
    """A 2 N drop (a quick release) inside the train fills a few periods with content above 50
    Hz; the median period is still the ripple's: within 5 % of the ratio without the step."""
    tr = _trial(TRAIN)
    t = tr.time
    step = np.where(t > 0.45, -2.0, 0.0)
    r = ripple.ratio([tr], [{}], [t], [_force(t, 0.02, 100.0) + step], [_force(t, 0.08, 100.0) + 0.5 * step])
    assert r == pytest.approx(4.0, rel=0.05)


def test_the_periods_are_the_trains_plateaus():
    """Two bursts of 100 Hz (given unsorted): each pulse's period from 50 ms after its burst's
    first pulse to the burst's last pulse."""
    first = [0.2 + 0.01 * k for k in range(8)]
    second = [0.5 + 0.01 * k for k in range(7)]
    spans = ripple.periods(second + first)
    assert spans == [pytest.approx(s) for s in [(0.25, 0.26), (0.26, 0.27), (0.55, 0.56)]]


def test_unfused_trains_have_no_ripple_to_measure():
    """At 35 Hz the twitches do not fuse: the ripple is the twitch itself, and nothing is measured."""
    tr = _trial([0.3 + k / 35.0 for k in range(10)])
    t = tr.time
    assert ripple.ratio([tr], [{}], [t], [_force(t, 0.02, 35.0)], [_force(t, 0.08, 35.0)]) is None
