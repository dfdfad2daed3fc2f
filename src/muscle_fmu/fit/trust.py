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

from muscle_fmu.model.equations import ModelError

R2_WARN = 0.9         # a trial below: flagged
R2_FAIL = 0.5         # a trial below: the fit failed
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
          at_bound: list[str], trial_names: list[str], r2: list[float]) -> Verdict:
    v = Verdict()
    worst = min(range(len(r2)), key=lambda k: r2[k])
    if r2[worst] < R2_FAIL:
        v.status = "failed"
        v.reason = (f"the model does not follow {trial_names[worst]} (R2 {r2[worst]:.3f} < {R2_FAIL}): "
                    "check its stimulation and units, or the start values (--set, --bounds)")
    for name, r in zip(trial_names, r2):
        if r < R2_WARN:
            v.warnings.append(f"{name}: R2 {r:.3f} < {R2_WARN}: the fit does not follow this trial")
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


def _relative(stderr, values, label) -> float:
    return stderr[label] / abs(values[label]) if values[label] else math.inf


def against_baseline(names: list[str], r2: list[float], baseline: list[float], what: str = "fits") -> list[str]:
    """Where the paper's model does worse than the Ding 2003 baseline on the same trial."""
    return [f"{n}: the paper's model {what} it worse than the Ding 2003 baseline (R2 {a:.4f} < {b:.4f})"
            for n, a, b in zip(names, r2, baseline) if a < b]


SAG_HINT = 0.002      # the data below the fit at the end of a train by this much of its range: tiring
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
                       "the muscle tires; try --fatigue (the SR store or the force capacity)"))
    return out

