"""What a fit says about itself: standard errors and correlations of the fitted numbers
from the residual Jacobian at the optimum, and the verdict on the whole fit.

The verdict flags a trial the fit does not follow (R2 < 0.9), a parameter at a bound, a
parameter the data do not determine (standard error above its value, or correlated above
0.99 with another) and says what would determine it; a fit that explains less than half of
a trial's variance (R2 < 0.5) has failed, and the command says so with exit status 3.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from muscle_fmu.fit.baseline import rest_level
from muscle_fmu.model.equations import ModelError

R2_WARN = 0.9         # a trial below: flagged
R2_FAIL = 0.5         # a trial below: the fit failed, where more than FAIL_SHARE of the trials are
FAIL_SHARE = 0.1      # (one trial of up to ten; GMe1's 34 trials fit well but its shortest QR, R2 -0.65)
CORRELATED = 0.99     # |correlation| above: the pair is not separated by the data
STEP = 1e-4           # finite-difference step in the scaled coordinates

_MECHANICS = "a displacement trace (an x column) or trials at a second load k_l"
DATA_FOR = {
    "c_0": _MECHANICS, "k_s0": _MECHANICS, "a_mc1": _MECHANICS, "a_mc2": _MECHANICS, "a_ms": _MECHANICS,
    "k_p0": "a trial stretched by f_load", "f_max": "a fused tetanus (a higher frequency)",
    "a_c2": "a twitch beside a tetanus", "alpha": "a twitch (its relaxation)",
    "t_0": "a twitch (its onset)", "amplitude": "the stimulus amplitude (in the sidecar)",
    "k_sr": "a long train, or two trains with a rest between", "tau_sr": "two trains with a rest between",
}


def jacobian(problem, z) -> tuple[np.ndarray, np.ndarray]:
    """(residuals at z, their Jacobian in z), backward where a forward step is refused."""
    r0 = problem.residuals(z)[0]
    J = np.zeros((len(r0), len(z)))
    for k in range(len(z)):
        for step in (STEP, -STEP):
            dz = np.array(z, dtype=float)
            dz[k] += step
            try:
                J[:, k] = (problem.residuals(dz)[0] - r0) / step
                break
            except ModelError:
                continue
    return r0, J


def covariance(problem, z) -> tuple[np.ndarray, np.ndarray]:
    """Standard errors of z (inf along a direction the data do not constrain at all) and
    the correlation matrix (nan where undefined)."""
    r0, J = jacobian(problem, z)
    s2 = float(r0 @ r0) / max(len(r0) - len(z), 1)
    _, sv, vt = np.linalg.svd(J, full_matrices=False)
    null = sv <= 1e-8 * sv.max() if sv.size and sv.max() > 0 else np.ones(len(z), bool)
    cov = (vt[~null].T * (s2 / sv[~null] ** 2)) @ vt[~null]
    unconstrained = (np.abs(vt[null]) > 0.1).any(axis=0) if null.any() else np.zeros(len(z), bool)
    se = np.where(unconstrained, np.inf, np.sqrt(np.clip(np.diag(cov), 0.0, None)))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(np.sqrt(np.diag(cov)), np.sqrt(np.diag(cov)))
    corr[unconstrained, :] = corr[:, unconstrained] = np.nan
    return se, corr


@dataclass
class Verdict:
    status: str = "ok"                    # ok | failed
    reason: str = ""                      # why it failed, one line
    warnings: list[str] = field(default_factory=list)
    undetermined: list[str] = field(default_factory=list)   # labels the data do not determine


def _base(label: str) -> str:
    return label.split("[")[0]


def judge(labels: list[str], values: dict[str, float], stderr: dict[str, float], corr: np.ndarray,
          at_bound: list[str], trial_names: list[str], r2: list[float], causes: list[str] | None = None) -> Verdict:
    """`causes`: per trial what the residual shows (diagnose), named where a trial fails or warns."""
    v = Verdict()
    causes = causes or ["check its stimulation and units, or the start values (--set, --bounds)"] * len(r2)
    worst = min(range(len(r2)), key=lambda k: r2[k])
    lost = sum(r < R2_FAIL for r in r2)
    if lost > FAIL_SHARE * len(r2):
        v.status = "failed"
        others = f" (and {lost - 1} more trial{'s' if lost > 2 else ''} below {R2_FAIL})" if lost > 1 else ""
        v.reason = (f"the model does not follow {trial_names[worst]} (R2 {r2[worst]:.3f} < {R2_FAIL}){others}: "
                    f"{causes[worst]}")
    elif lost:
        v.warnings.append(f"{lost} of {len(r2)} trials below R2 {R2_FAIL} (at most a tenth of a joint fit's trials "
                          "before it fails): the fit stands on the others; each is named below")
    for name, r, cause in zip(trial_names, r2, causes):
        if r < R2_WARN:
            v.warnings.append(f"{name}: R2 {r:.3f} < {R2_WARN}: the fit does not follow this trial: {cause}")
    for label in at_bound:
        v.warnings.append(f"{label} = {values[label]:.4g} is at a bound: widen it with --bounds or hold it with --set")
    loose = [lb for lb in labels if not stderr[lb] <= abs(values[lb])]
    for label in loose:
        v.warnings.append(f"{label} = {values[label]:.4g} +- {stderr[label]:.3g}: the data do not determine it; "
                          f"hold it with --set {_base(label)}=VALUE, or add {DATA_FOR.get(_base(label), 'more data')}")
    pairs = [(i, j) for i in range(len(labels)) for j in range(i + 1, len(labels))
             if abs(corr[i, j]) > CORRELATED]
    for i, j in pairs:
        v.warnings.append(f"{labels[i]} and {labels[j]} are correlated ({corr[i, j]:+.4f}): the data fix only a "
                          f"combination; hold one with --set, or add {DATA_FOR.get(_base(labels[i]), 'more data')}")
    v.undetermined = list(loose)
    for i, j in pairs:               # of a correlated pair, the less determined one
        a, b = labels[i], labels[j]
        if a not in v.undetermined and b not in v.undetermined:
            v.undetermined.append(a if _relative(stderr, values, a) > _relative(stderr, values, b) else b)
    return v


STEP_LEFT = 0.05     # of the contraction: a mean residual over the record's end this large is a step
UNSEEN = 0.3         # of the contraction: a residual this large where the model is at rest is a contraction it misses
AT_REST = 0.05       # of the contraction: the model this near its rest is at rest


@dataclass
class Evidence:
    """One trial as the verdict reads it: data, fit (model + baseline), the model's own force
    (without the baseline), its baseline form, the relaxed tail's note ("" if it has one), the
    first and the last stimulus reaching the muscle [s]."""
    t: np.ndarray
    f: np.ndarray
    fit: np.ndarray
    model: np.ndarray
    form: str
    tail_note: str
    first: float
    last: float
    ratio: str = ""       # the amplitude ratio to another trial that the shared parameters cannot make
                          # (amplitude_ratios), "" if there is none


def level_before(t: np.ndarray, x: np.ndarray, first: float) -> float:
    """The level before the first stimulus (the first sample where there are too few)."""
    pre = t < first
    return float(x[pre].mean()) if pre.sum() >= 4 else float(x[0])


def diagnose(e: Evidence) -> str:
    """What the residual of a trial the fit does not follow shows, and what to do: a
    contraction the model does not see, a contraction of the model the data lack, a step left
    after the contraction, a record that ends before the muscle relaxes, or a shape the model
    cannot make (where)."""
    rest = level_before(e.t, e.f, e.first)
    amp = float(np.max(np.abs(e.f[e.t >= e.first] - rest))) or 1.0
    r = e.f - e.fit
    m_rest = level_before(e.t, e.model, e.first)
    idle = np.abs(e.model - m_rest) < AT_REST * amp
    # a contraction the model misses stands out from the residual's level both before the first
    # stimulus and after it (a lost resting tension only moves from one level to the other)
    after = e.t >= e.first
    levels = [float(np.median(r[idle & side])) if (idle & side).any() else 0.0 for side in (~after, after)]
    off = np.minimum(np.abs(r - levels[0]), np.abs(r - levels[1]))
    missed = idle & (off > UNSEEN * amp)
    if missed.any():
        at = float(e.t[np.argmax(np.where(missed, off, 0.0))])
        return (f"the data contract at t = {at:.3g} s where the model is at rest: a stimulus the model does not see; "
                "check the trial's stimulation (its gate, protocol or voltage, and the pulse amplitude against the "
                "threshold) and t_0")
    active = ~idle & (np.abs(e.f - rest) < AT_REST * amp) & (np.abs(r) > UNSEEN * amp)
    if active.any() or float(np.dot(e.f - rest, e.model - m_rest)) < 0.0:
        return _contracts_alone(e, rest, m_rest, amp)
    end = e.t >= e.t[-1] - max(0.1 * (e.t[-1] - e.first), 0.02)
    left = float(r[end].mean())
    if abs(left) > STEP_LEFT * amp and abs(left) > 3.0 * float(r[end].std()) / math.sqrt(max(end.sum(), 1)):
        where = "below" if left < 0 else "above"
        what = (f"a step left after the contraction: the record ends {abs(left):.3g} N ({100 * abs(left) / amp:.0f} % "
                f"of its contraction) {where} the fit")
        if e.tail_note:
            return f"{what}, and {e.tail_note}; record longer after the last stimulus, so the baseline can follow it"
        if e.form in ("rest", "drift"):
            return f"{what}: the muscle loses (or gains) resting tension; fit with --baseline auto or step"
        return f"{what}: the baseline cannot follow it; check the record's end"
    if e.tail_note and ("before the muscle relaxes" in e.tail_note or "still changes" in e.tail_note):
        return f"the record ends before the muscle relaxes ({e.tail_note}): record longer after the last stimulus"
    phases = {"rise": (e.t >= e.first) & (e.t < e.t[np.argmax(np.abs(e.f - rest))]),
              "train and peak": (e.t >= e.t[np.argmax(np.abs(e.f - rest))]) & (e.t <= max(e.last, e.first)),
              "relaxation": e.t > max(e.last, e.t[np.argmax(np.abs(e.f - rest))])}
    rms = {k: float(np.sqrt(np.mean(r[mask] ** 2))) for k, mask in phases.items() if mask.sum() >= 3}
    worst = max(rms, key=rms.get) if rms else "whole record"
    return (f"a shape the model cannot make: its largest misfit is in the {worst} ({rms.get(worst, 0.0):.3g} N RMS, "
            f"{100 * rms.get(worst, 0.0) / amp:.0f} % of the contraction); a fading train: try --fatigue; a twitch "
            "much smaller than the tetanus: fit Ca_th too (--fit auto,Ca_th)")


LAG_OFF = 0.005      # s: the data's onset this far from the model's is a timing error (and 3 samples)
DEPART_NOISE = 5.0   # noise levels (the data's, before the stimulus) a force must leave its rest by ...
DEPART = 0.01        # ... and this fraction of the data's contraction: where its onset is taken


def _onset(t: np.ndarray, x: np.ndarray, after: float, level: float) -> float | None:
    """When |x| first reaches `level` after `after` (None if it never does)."""
    hit = np.nonzero((t >= after) & (np.abs(x) >= level))[0]
    return float(t[hit[0]]) if len(hit) else None


def _contracts_alone(e: Evidence, rest: float, m_rest: float, amp: float) -> str:
    """The model contracts where the data do not: each cause named only once tested. The sign
    and units where data and model are anti-correlated; the timing where their onsets differ
    by more than LAG_OFF; an amplitude ratio to another trial the shared parameters cannot make
    (e.ratio); otherwise the size of the model's contraction against the data's."""
    after = e.t >= e.first
    d, m = e.f[after] - rest, e.model[after] - m_rest
    corr = float(np.corrcoef(d, m)[0, 1]) if d.std() > 0 and m.std() > 0 else 0.0
    if corr < 0.0:
        return (f"the data fall where the model rises (correlation {corr:+.2f} after the stimulus): check the "
                "force's sign and units")
    # the onsets where each force leaves its rest by one level: a timing error moves that; a slow
    # rise does not (at 20 % of its own peak GMe1's slow QR10 read as a +77 ms lag)
    level = max(DEPART_NOISE * rest_level(e.t, e.f, e.first)[1], DEPART * amp)
    t_data, t_model = _onset(e.t, e.f - rest, e.first, level), _onset(e.t, e.model - m_rest, e.first, level)
    step = float(np.median(np.diff(e.t))) if len(e.t) > 1 else 0.0
    if t_data is not None and t_model is not None and abs(t_data - t_model) > max(LAG_OFF, 3.0 * step):
        return (f"the data's contraction starts {1e3 * (t_data - t_model):+.3g} ms from the model's (at "
                f"{t_data:.4g} s against {t_model:.4g} s): check the stimulation's timing (its gate or protocol) "
                "and t_0")
    if e.ratio:
        return e.ratio
    size = float(np.max(np.abs(m))) / amp
    return (f"the model's contraction is {size:.3g} times the data's on this trial, with its timing and sign: "
            "the stimulation it is given is stronger than the muscle's (check the pulse amplitude and width)")


RATIO_OFF = 3.0      # a trial's data-to-model contraction ratio this far from the others' is one they cannot make


def amplitude_ratios(names: list[str], data: list[np.ndarray], models: list[np.ndarray],
                     rests: list[tuple[float, float]]) -> list[str]:
    """Per trial, where its contraction against the largest trial's is RATIO_OFF times smaller
    (or larger) than the model's with the shared parameters: the trials' amplitude ratio that
    those parameters cannot make, named with both ratios and the remedy; "" elsewhere."""
    size_d = [float(np.max(np.abs(f - r))) for f, (r, _) in zip(data, rests)]
    size_m = [float(np.max(np.abs(m - r))) for m, (_, r) in zip(models, rests)]
    if len(names) < 2:
        return [""] * len(names)
    ref = int(np.argmax(size_d))
    out = []
    for k, name in enumerate(names):
        if k == ref or not size_m[k] > 0.0 or not size_m[ref] > 0.0:
            out.append("")
            continue
        want, made = size_d[k] / size_d[ref], size_m[k] / size_m[ref]
        if max(want / made, made / want) < RATIO_OFF:
            out.append("")
            continue
        out.append(f"{name}'s contraction ({size_d[k]:.3g} N from rest) is {100 * want:.3g} % of {names[ref]}'s "
                   f"({size_d[ref]:.3g} N), where the shared parameters make {100 * made:.3g} %: an amplitude ratio "
                   "between these trials that one set of parameters cannot make (a submaximal stimulation of one, or "
                   "a preparation that changed between them); fit the trial alone, give its amplitude (its sidecar's "
                   f"\"amplitude\", or --per-trial amplitude), or record {name} at {names[ref]}'s stimulation")
    return out


def _relative(stderr, values, label) -> float:
    return stderr[label] / abs(values[label]) if values[label] else math.inf


def against_baseline(names: list[str], r2: list[float], baseline: list[float], what: str = "fits") -> list[str]:
    """Where the paper's model does worse than the Ding 2003 baseline on the same trial."""
    return [f"{n}: the paper's model {what} it worse than the Ding 2003 baseline (R2 {a:.4f} < {b:.4f})"
            for n, a, b in zip(names, r2, baseline) if a < b]


SAG_HINT = 0.002      # the data below the fit at the end of a train by this much of its range: tiring
TIRES = "the muscle tires; try --fatigue (the SR store or the force capacity)"   # mechanism.py rewrites it
SAG_WINDOW = 0.1      # s, the end of the train looked at (at most a quarter of the train)


def fatigue_hint(names: list[str], times, measured, predicted, trains) -> list[tuple[str, str]]:
    """(trial, message) where the force ends a long train (`trains`: (start, end) or None)
    below a fit without fatigue (by SAG_HINT of the trial's range over the train's last
    SAG_WINDOW or quarter, and by more than 3 standard errors of that mean): a muscle that
    tires, which --fatigue can follow."""
    out = []
    for name, t, f, m, train in zip(names, times, measured, predicted, trains):
        if train is None:
            continue
        start, end = train
        late = (t > end - min(SAG_WINDOW, 0.25 * (end - start))) & (t <= end)
        if late.sum() < 5:
            continue
        r = f[late] - m[late]
        short, span = -float(r.mean()), float(np.ptp(f))
        if short > SAG_HINT * span and short > 3.0 * float(r.std()) / math.sqrt(late.sum()):
            out.append((name, f"{name}: the force ends the train {100 * short / span:.1f} % of its range below the fit: "
                       + TIRES))
    return out

