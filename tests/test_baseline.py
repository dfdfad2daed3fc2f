"""The baseline a contraction leaves (issue 24, fit/baseline.py): the pinned step solved
against an independent constrained optimiser, its bounds (it can never take a contraction),
the relaxed tail and its refusals, the auto choice, and the verdict's causes."""
import math
import re

import numpy as np
import pytest
from scipy.optimize import minimize, minimize_scalar

from muscle_fmu.fit import baseline as bl
from muscle_fmu.fit import trust

T = np.arange(3000) / 1e3
T_STIM, T_RELAX = 0.5, 0.8


def _twitch(t, onset=0.51, amp=1.0):
    """A twitch-shaped contraction: rise 30 ms, fall 60 ms."""
    s = np.clip(t - onset, 0.0, None)
    return amp * (np.exp(-s / 0.06) - np.exp(-s / 0.03)) / 0.25


def _loss(t, size, tau, onset=0.51):
    return -size * -np.expm1(-np.clip(t - onset, 0.0, None) / tau)


def _independent(spec, r, m, form, tau, delay=0.0):
    """The same problem by SLSQP on (o, D, d), the step from `delay` after the stimulus (g
    computed directly): min |r - b|^2 with mean b over the pre-stimulus
    samples = mean r there, mean b over the tail = the data's tail less the model's rest, and
    D, d of the change's sign (d = 0 for 'step')."""
    s = T - T_STIM
    g = -np.expm1(-np.clip(s - delay, 0.0, None) / tau)
    pre, tail = spec.pre, spec.tail.mask
    P, Tl = r[pre].mean(), spec.tail.level - m[pre].mean()
    sign = 1.0 if Tl >= P else -1.0
    scale = max(abs(Tl - P), 1e-3)

    def b(x):
        return x[0] + x[1] * g + x[2] * s

    cons = [{"type": "eq", "fun": lambda x: (b(x)[pre].mean() - P) / scale},
            {"type": "eq", "fun": lambda x: (b(x)[tail].mean() - Tl) / scale}]
    bounds = [(None, None), (0, None) if sign > 0 else (None, 0), (0, None) if sign > 0 else (None, 0)]
    if form == "step":
        bounds[2] = (0.0, 0.0)
    res = minimize(lambda x: np.sum((r - b(x)) ** 2) / scale ** 2, [P, Tl - P, 0.0], method="SLSQP",
                   bounds=bounds, constraints=cons, options={"ftol": 1e-15, "maxiter": 500})
    return float(np.sum((r - b(res.x)) ** 2)), res.x


@pytest.mark.parametrize("delay", [0.0, 0.0215, 0.1534])
@pytest.mark.parametrize("form", ["step", "step+drift"])
@pytest.mark.parametrize("case", range(4))
def test_pinned_step_equals_an_independent_constrained_solution(form, case, delay):
    """Residuals with a twitch the model misses partly, a loss, a slow fall and noise, the step
    starting `delay` after the stimulus (0, the published t_0, and off the sample grid): at a
    given tau the closed form has SLSQP's squared error within 1e-8 relative and its
    coefficients within 1e-5 N; with tau scanned, its error is within 1e-4 of the best over
    tau (scipy's bounded scalar search of the exact optimum). The delay is moved to it from
    another one first (a fit moves t_0), so nothing of the other delay may stay."""
    rng = np.random.default_rng(case)
    size, tau, slow = [(0.15, 0.2, 0.0), (0.45, 0.4, -0.01), (-0.1, 0.1, 0.005), (0.05, 0.3, -0.02)][case]
    m = 0.3 + _twitch(T)
    f = 0.3 + _twitch(T) + _loss(T, size, tau) + slow * np.clip(T - T_STIM, 0, None) \
        + 0.01 * rng.standard_normal(len(T))
    spec = bl.Spec(T, f, T_STIM, T_RELAX, 0.03, delay=0.05)
    assert spec.stepped
    r = f - 0.95 * m                      # the model a little off, as inside a fit
    spec.solve(r, m, form)
    spec.follow(delay)
    for tau_try in (0.05, tau, 1.0):
        b = spec.solve(r, m, form, tau_try)
        assert b.delay == delay
        want, x = _independent(spec, r, m, form, tau_try, delay)
        assert bl.sse(spec, r, b) == pytest.approx(want, rel=1e-8)
        assert [b.offset, b.step, b.drift] == pytest.approx(list(x), abs=1e-5)
    scanned = spec.solve(r, m, form)
    best = minimize_scalar(lambda lt: bl.sse(spec, r, spec.solve(r, m, form, math.exp(lt))),
                           bounds=np.log(bl.TAU_BOUNDS), method="bounded", options={"xatol": 1e-6})
    assert bl.TAU_BOUNDS[0] <= scanned.tau <= bl.TAU_BOUNDS[1]
    assert bl.sse(spec, r, scanned) <= best.fun * (1 + 1e-4)


def test_the_step_cannot_take_a_contraction():
    """The collapse the held baseline fixed (f_max 0.07 N for a 7.5 N tetanus, the offset taking
    3.2 N): with no model force at all, a step baseline equals the resting tension before the
    stimulus and the record's relaxed level over its tail (its means there, exactly), falls
    monotonically in between and overshoots the tail's mean by at most its own slope across
    the tail (10 % of the change here), so the whole contraction remains in the residual."""
    rest, loss = 0.4, 0.5
    on = (T > 0.51) & (T < 1.5)
    tetanus = np.where(on, 7.5 * (1 - np.exp(-(T - 0.51) / 0.05)), 0.0)
    tetanus += np.where(T >= 1.5, 7.5 * (1 - np.exp(-0.99 / 0.05)) * np.exp(-(T - 1.5) / 0.08), 0.0)
    f = rest + tetanus + _loss(T, loss, 0.3) + 0.02 * np.random.default_rng(3).standard_normal(len(T))
    spec = bl.Spec(T, f, T_STIM, 1.7, 0.06)
    zero = np.zeros_like(T)
    for form in ("step", "step+drift"):
        b = spec.solve(f, zero, form)
        curve = b.curve(T, T_STIM)
        tail = spec.tail.level
        assert tail == pytest.approx(rest - loss, abs=0.02)
        assert curve[spec.pre].mean() == pytest.approx(f[spec.pre].mean(), abs=1e-12)
        assert curve[spec.tail.mask].mean() == pytest.approx(tail, abs=1e-12)
        assert np.all(np.diff(curve) <= 1e-15), form
        change = f[spec.pre].mean() - tail
        assert curve[0] - curve[-1] <= 1.1 * change, form
        assert np.max(f - curve) > 7.0           # the contraction is still there to be fitted


def test_a_record_without_a_relaxed_tail_has_no_step_and_says_why():
    """Three ways to end: 0.05 s after the muscle may count as relaxed (too short), still
    falling by 12 % of the contraction over the last 0.3 s, far from rest (a contracture)."""
    f = 0.3 + _twitch(T)
    short = T < 0.85
    assert "a relaxed tail needs" in bl.Spec(T[short], f[short], T_STIM, T_RELAX, 0.03).tail.note
    falling = 0.3 + np.where(T > 0.51, np.clip(1.0 - 0.4 * (T - 0.51), 0.0, None), 0.0)
    assert "still changes by" in bl.Spec(T, falling, T_STIM, T_RELAX, 0.03).tail.note
    stuck = 0.3 + np.where(T > 0.51, 1.0, 0.0)
    spec = bl.Spec(T, stuck, T_STIM, T_RELAX, 0.03)
    assert "ends before the muscle relaxes" in spec.tail.note and spec.forms() == ("rest", "drift")
    with pytest.raises(ValueError, match="no step baseline without a relaxed tail"):
        spec.solve(stuck, stuck, "step")
    assert bl.choose(spec, stuck - 0.3, stuck)[0] == "rest"


def test_a_preparation_that_drifts_on_its_own_still_has_a_relaxed_tail():
    """A 0.05 N twitch on a preparation that drifts at -0.02 N/s over the whole record: the
    drift alone moves the last 0.3 s by 6 mN (12 % of the twitch) and the end 50 % of it away
    from the rest, yet the force before the stimulus drifts alike, so the tail counts as
    relaxed (its level the data's own mean there), auto takes step+drift and its drift comes
    out within 3 % of the truth. The same fall starting only with the contraction is not
    the preparation's: there is no relaxed tail."""
    rng = np.random.default_rng(7)
    m = 0.3 + _twitch(T, amp=0.05)
    noise = 0.002 * rng.standard_normal(len(T))
    f = m - 0.02 * (T - T_STIM) + noise
    spec = bl.Spec(T, f, T_STIM, T_RELAX, 0.006)
    assert spec.stepped, spec.tail.note
    assert spec.tail.level == pytest.approx(f[T >= T[-1] - bl.TAIL_MAX].mean(), abs=1e-15)
    form, _ = bl.choose(spec, f - m, m)
    assert form == "step+drift"
    assert spec.solve(f - m, m, form).drift == pytest.approx(-0.02, rel=0.03)
    late = m - 0.02 * np.clip(T - 0.51, 0.0, None) + noise
    assert "still changes by" in bl.Spec(T, late, T_STIM, T_RELAX, 0.006).tail.note


@pytest.mark.parametrize("size", [0.0, 0.02, 0.15, 0.45])
def test_auto_takes_the_step_only_where_the_data_show_it(size):
    """At the true model, 1 % noise on a 1 N twitch, five noise draws each: without a loss auto
    keeps the resting tension (a false step at most once in five; the test's level is 0.001);
    a loss of 2, 15 and 45 % of the twitch (2 noise levels and more, over 2.5 s of samples)
    is always taken as a step."""
    hits = []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        m = 0.3 + _twitch(T)
        f = m + _loss(T, size, 0.25) + 0.01 * rng.standard_normal(len(T))
        spec = bl.Spec(T, f, T_STIM, T_RELAX, 0.03)
        hits.append(bl.choose(spec, f - m, m)[0])
    if size == 0.0:
        assert hits.count("rest") >= 4, hits
    else:
        assert all(h in bl.STEPPED for h in hits), hits


def _evidence(f, fit, model, form="rest", note="", first=T_STIM, last=T_STIM):
    return trust.Evidence(T, f, fit, model, form, note, first, last)


def test_the_verdict_names_what_the_residual_shows():
    """One residual per kind of failure, each named with what to do: a stimulus the model does
    not see (a second twitch at 1.5 s), the force's sign flipped, a step left after the
    contraction under a held baseline (advice: --baseline auto) and where the record has no
    relaxed tail (advice: record longer), a record that ends contracted, and a shape misfit."""
    rng = np.random.default_rng(0)
    noise = 0.005 * rng.standard_normal(len(T))
    m = 0.3 + _twitch(T)
    unseen = m + _twitch(T, onset=1.5) + noise
    assert "a stimulus the model does not see" in trust.diagnose(_evidence(unseen, m, m))
    assert "1.5" in trust.diagnose(_evidence(unseen, m, m))
    flipped = 0.3 - _twitch(T) + noise
    assert "check the force's sign and units" in trust.diagnose(_evidence(flipped, m + 0 * T, m))
    lossy = m + _loss(T, 0.3, 0.2) + noise
    held = np.full_like(T, m[0]) + (m - m[0]) + (lossy - m)[T < T_STIM].mean()
    said = trust.diagnose(_evidence(lossy, held, m))
    assert "a step left after the contraction" in said and "fit with --baseline auto or step" in said
    pct = 100 * 0.3 / np.abs(lossy - 0.3)[T >= T_STIM].max()       # the loss against the contraction's size
    assert "below the fit" in said and f"({pct:.0f} % of its contraction)" in said
    said = trust.diagnose(_evidence(lossy, held, m, note="the record ends 0.04 s after ..."))
    assert "record longer after the last stimulus" in said
    rise = np.where(T > 0.51, -np.expm1(-(T - 0.51) / 0.02), 0.0)
    stuck = 0.3 + rise + noise                                      # a contracture: it never relaxes
    stuck_fit = 0.3 + rise * np.exp(-np.clip(T - 1.0, 0.0, None) / 0.05)   # the model relaxes after 1 s
    note = bl.Spec(T, stuck, T_STIM, 1.2, 0.03).tail.note
    said = trust.diagnose(_evidence(stuck, stuck_fit, stuck_fit, note=note, last=1.0))
    assert "ends before the muscle relaxes" in said and "record longer after the last stimulus" in said
    s = np.clip(T - 0.51, 0.0, None)
    slow = 0.3 + 2.5 * s / 0.04 * np.exp(-s / 0.04) + noise      # a slower, later twitch than the model's
    said = trust.diagnose(_evidence(slow, m, m))
    assert said.startswith("a shape the model cannot make") and "try --fatigue" in said


def test_the_verdict_names_a_cause_only_once_it_is_tested():
    """The model contracts where the data barely do, three ways, each with its own cause and
    none of the others': anti-correlated (the sign), the data's contraction 30 ms after the
    model's (the timing, with the lag), and a twitch 1.1 % of the tetanus where the shared
    parameters make 12 % (the amplitude ratio, naming both trials and both ratios)."""
    rng = np.random.default_rng(1)
    noise = 0.002 * rng.standard_normal(len(T))
    m = 0.3 + _twitch(T)
    flipped = trust.diagnose(_evidence(0.3 - _twitch(T) + noise, m, m))
    assert "sign and units" in flipped and "timing" not in flipped
    late = trust.diagnose(_evidence(0.3 + _twitch(T, onset=0.54) + noise, m, m))
    assert "timing" in late and "+30 ms" in late and "sign" not in late
    # a slow rise from the model's onset (GMe1's QR10 at its shortest length): not the timing
    relax = np.exp(-np.clip(T - 0.91, 0.0, None) / 0.05)
    train = 0.3 + 0.5 * -np.expm1(-np.clip(T - 0.51, 0.0, None) / 0.01) * relax      # the model's: fast
    s = np.clip(T - 0.51, 0.0, None)      # the data's: 6 % in 10 ms, then a 0.4 s ramp, as GMe1's QR10
    ramp = 0.3 + (0.03 * -np.expm1(-s / 0.003) + 0.47 * np.clip(s / 0.4, 0.0, 1.0)) * relax
    slow = trust.diagnose(_evidence(ramp + noise, train, train))
    assert "timing" not in slow and "its largest misfit is in the rise" in slow
    # the frog: a tetanus of 7.5 N fitted, its twitch 0.086 N where the model makes 0.9 N
    tet_data, tet_model = 0.3 + _twitch(T, amp=7.5), 0.3 + _twitch(T, amp=7.5)
    tw_data, tw_model = 0.3 + _twitch(T, amp=0.086) + noise, 0.3 + _twitch(T, amp=0.9)
    rests = [(0.3, 0.3), (0.3, 0.3)]
    ratios = trust.amplitude_ratios(["twitch", "tetanus"], [tw_data, tet_data], [tw_model, tet_model], rests)
    assert ratios[1] == ""
    assert "twitch's contraction" in ratios[0] and "of tetanus's" in ratios[0]
    want, made = (float(x) for x in re.findall(r"([\d.]+) %", ratios[0])[:2])
    assert want == pytest.approx(100 * 0.086 / 7.5, abs=0.1)     # the noise's 2 mN at the twitch's peak
    assert made == pytest.approx(100 * 0.9 / 7.5, rel=1e-3) and "fit the trial alone" in ratios[0]
    said = trust.diagnose(trust.Evidence(T, tw_data, tw_model, tw_model, "rest", "", T_STIM, T_STIM, ratios[0]))
    assert said == ratios[0]
    # the same pair at the ratio the parameters make: no such cause
    assert trust.amplitude_ratios(["twitch", "tetanus"], [tw_model, tet_data], [tw_model, tet_model], rests) == ["", ""]


def test_a_joint_fit_fails_when_more_than_a_tenth_of_its_trials_are_lost():
    """One trial below R2 0.5 fails a pair; in a joint fit of 12 it is named and the fit stands;
    two of 12 fail it, and the reason counts the other."""
    def verdict(r2):
        names = [f"t{k}" for k in range(len(r2))]
        return trust.judge([], {}, {}, np.zeros((0, 0)), [], names, r2)
    assert verdict([0.99, 0.3]).status == "failed"
    one = verdict([0.99] * 11 + [-0.6])
    assert one.status == "ok" and any(w.startswith("1 of 12 trials below R2 0.5") for w in one.warnings)
    assert any(w.startswith("t11: R2 -0.600") for w in one.warnings)
    two = verdict([0.99] * 10 + [-0.6, 0.2])
    assert two.status == "failed" and "t10" in two.reason and "(and 1 more trial below 0.5)" in two.reason
