"""When identify fits the force depression (k_fd, tau_fd; docs/model.md, section 9), and
where it starts.

The depression grows with the contractile element's shortening work while the muscle is
active and decays with tau_fd. A trial whose muscle is stimulated in two or more separate
shortening phases (a stretch-shortening cycle's bursts, a work loop's cycles) shows both:
the work of one phase's shortening and how much of its effect is left at the next.
Isometric, quick-release and step-ramp trials do not separate it from the force-length and
the viscosity: on rat GMe1, fitted from those alone, it took k_fd 26.4 1/J and predicted the
cycles worse (4.96 % against 3.73 %); with every 4th cycle in the fit it took 13.7 +- 0.1 1/J
and predicted the other cycles better (2.66 % against 3.07 %); GMe2, held out of the choice,
12.2 +- 0.1 1/J and 2.17 % against 2.62 % (docs/identification.md). So it is fitted only where such a trial is among the
fitted ones, and held off otherwise, and the note says which trial to record.
"""
from __future__ import annotations

import numpy as np

from muscle_fmu.fit.baseline import rest_level
from muscle_fmu.fit.lengths import steady
from muscle_fmu.fit.responses import BURST_GAP
from muscle_fmu.fit.trials import Trial, pulse_onsets

NAMES = ["k_fd", "tau_fd"]
START_DEPRESSION = 1.0    # the start: one phase's measured work would depress the force by this much
SHORTENING = 5e-4         # m: a shortening phase counts from this much shortening on


def shortening_phases(tr: Trial) -> list[tuple[float, float]]:
    """The intervals between the imposed length's knots where it shortens (x = -L rises) by
    more than SHORTENING without turning."""
    t, x = tr.length
    rising = np.diff(x) > 0.0
    phases, k = [], 0
    while k < len(rising):
        if not rising[k]:
            k += 1
            continue
        j = k
        while j < len(rising) and rising[j]:
            j += 1
        if x[j] - x[k] > SHORTENING:
            phases.append((float(t[k]), float(t[j])))
        k = j
    return phases


def active_shortening(tr: Trial, settings: dict) -> list[tuple[float, float]]:
    """The shortening phases the muscle is active in: a pulse in the phase or in the BURST_GAP
    before it (a twitch's force lasts that long; workloopR's 2-pulse loop stimulates just
    before each shortening)."""
    onsets = np.array(pulse_onsets(tr, settings))
    return [(a, b) for a, b in shortening_phases(tr) if ((onsets >= a - BURST_GAP) & (onsets < b)).any()]


def active_phases(tr: Trial, settings: dict) -> int:
    """How many of the shortening phases the muscle is active in."""
    return len(active_shortening(tr, settings))


def cycles(trials: list[Trial], params: dict) -> list[str]:
    """The trials whose muscle is stimulated in two or more separate shortening phases (a
    stretch-shortening cycle's bursts, a work loop's cycles), not a single ramp or release."""
    return [tr.name for tr in trials
            if tr.length is not None and not steady(tr) and active_phases(tr, {**params, **tr.settings}) >= 2]


def choose(trials: list[Trial], params: dict) -> tuple[list[str], list[str]]:
    """(names fitted, notes): k_fd and tau_fd where a fitted trial is stimulated in two or more
    shortening phases, else none (the depression stays off)."""
    shown = cycles(trials, params)
    if shown:
        return list(NAMES), [f"chosen: the force depression (k_fd, tau_fd): {len(shown)} trial(s) are stimulated "
                             "in two or more shortening phases, which show its growth with the shortening work "
                             "and its decay"]
    return [], ["held: the force depression off (k_fd = 0): no trial is stimulated in two or more shortening "
                "phases; "
                "fitted from isometric, quick-release and step-ramp trials alone it predicted the rats' cycles "
                "worse. Record stretch-shortening cycles (or work loops) and fit some of them with the rest "
                "(docs/identification.md)"]


def phase_work(tr: Trial, settings: dict) -> float:
    """The largest measured work of one active shortening phase [J]: its peak force above the
    rest before the first pulse, times the phase's shortening."""
    t, x = tr.length
    phases, f, onsets = active_shortening(tr, settings), tr.data["f"], pulse_onsets(tr, settings)
    if not phases:
        return 0.0
    rest = rest_level(tr.time, f, float(onsets[0]))[0]
    largest = 0.0
    for a, b in phases:
        inside = (tr.time >= a) & (tr.time <= b)
        if inside.any():
            largest = max(largest, float(f[inside].max() - rest) * float(np.interp(b, t, x) - np.interp(a, t, x)))
    return largest


def starts(trials: list[Trial], params: dict, names: set[str]) -> dict[str, float]:
    """k_fd's start where it is fitted: START_DEPRESSION over the largest work of one active
    shortening phase of the cycles, or (fitted without one, by --fit) of the trials whose
    length moves; tau_fd keeps the table's 0.2 s."""
    if "k_fd" not in names:
        return {}
    shown = set(cycles(trials, params))
    moving = [tr for tr in trials if tr.length is not None and not steady(tr)]
    pool = [tr for tr in moving if tr.name in shown] or moving
    work = max((phase_work(tr, {**params, **tr.settings}) for tr in pool), default=0.0)
    return {"k_fd": START_DEPRESSION / work} if work > 0.0 else {}
