"""identify --fatigue: which fatigue mechanism the trials support (docs/identification.md).

The fit without fatigue comes first. Where the trials have long trains (identify.LONG_TRAIN
pulses or more) and none of them ends below that fit (trust.fatigue_hint), they show no
fatigue, and no mechanism is fitted (unless a long train's baseline steps: a lost
resting tension also lowers the force through the train, so its end cannot tell).
Otherwise each mechanism (the SR store, the force capacity) is added and the whole set fitted by two local searches, in parallel on two
workers: from the data's start values (which suit a strong fade: f_max from the peak) and
from the optimum without fatigue (a weak sag), the drain starting from the first pulse or
the measured sag in both. A mechanism is supported when it lowers the cost by more than
chance would with its two parameters (the drop, in residual variances, above the
chi-square 0.999 quantile with 2 degrees of freedom, 13.8) and by at least 1 - SUPPORT of
it (so a model's own small misfit is not called fatigue); of those, the lower cost wins,
and if none is, the fit without fatigue stands (two supported mechanisms closer than
CHI2_1_999 residual variances are reported as not told apart). The result says what was
chosen, with every candidate's cost and R2; the verdict names a recovery time constant the trials do
not determine (one train shows the drain more than the recovery), and where a long train
has a step baseline and the best fit not chosen moves a parameter by more than CONFOUND
standard errors, it says that the trials do not tell fatigue from the lost resting tension,
with both values.
"""
from __future__ import annotations

import dataclasses
from typing import Callable

from muscle_fmu.fit import trust
from muscle_fmu.fit.baseline import STEPPED
from muscle_fmu.fit.initial import MECHANISMS
from muscle_fmu.fit.significance import CHI2, residual_variance
from muscle_fmu.model.equations import ModelError

SUPPORT = 0.99         # a mechanism must bring the cost below this fraction of no fatigue's
CHI2_2_999 = CHI2[2]   # and lower it by this many residual variances (chi-square, 2 dof, p = 0.001)
CHI2_1_999 = CHI2[1]   # two mechanisms whose costs differ by fewer are not told apart (1 dof, p = 0.001)
CONFOUND = 2.0         # standard errors a parameter moves with an unsupported mechanism: named


@dataclasses.dataclass
class Choice:
    chosen: str = "none"                                  # none | store | capacity
    cost: dict[str, float] = dataclasses.field(default_factory=dict)
    r2: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    errors: dict[str, str] = dataclasses.field(default_factory=dict)   # a candidate that could not be fitted
    skipped: str = ""                                     # why no mechanism was tried
    confounded: dict[str, float] = dataclasses.field(default_factory=dict)   # parameter -> its value in
    #                                     the best fit not chosen, where it moved (_confounded)
    confounded_with: str = ""                             # ... that fit's mechanism (none | store | capacity)
    tied: str = ""                                        # a supported mechanism the trials do not tell
    #                                     from the chosen one (_tie)

    def text(self) -> str:
        if self.skipped:
            return f"fatigue mechanism chosen: none ({self.skipped})"
        parts = [f"{n}: cost {self.cost[n] / self.cost['none']:.3f} of no fatigue's, R2 "
                 + " ".join(f"{r:.4f}" for r in self.r2[n]) for n in self.cost if n != "none"]
        parts += [f"{n}: not fitted ({e})" for n, e in self.errors.items()]
        none = " ".join(f"{r:.4f}" for r in self.r2["none"])
        rule = f"a significant drop of the cost, to below {SUPPORT:g} of the fit without fatigue, R2 {none}"
        why = f"none supported ({rule})" if self.chosen == "none" else f"supported: {rule}"
        tie = f"; not told apart from the {self.tied}" if self.tied else ""
        return f"fatigue mechanism chosen: {self.chosen} ({why}{tie}); " + "; ".join(parts)


def choose(trials, library: bytes, config, fit: Callable):
    """The fit with the mechanism the trials support; `fit(trials, library, config)` fits one."""
    base = fit(trials, library, dataclasses.replace(config, fatigue=None))
    choice = Choice(cost={"none": base.cost}, r2={"none": list(base.r2)})
    results, seconds, runs = {"none": base}, base.seconds, base.model_runs
    if base.stopped:                 # the budget ran out: no time for the mechanisms
        choice.skipped = f"no mechanism fitted: {base.stopped}"
        base.fatigue = choice
        return base
    if base.long_trains and not base.tiring and not _stepped_train(base):
        choice.skipped = (f"no mechanism fitted: none of the {base.long_trains} long train(s) ends below the fit "
                          "without fatigue")
        base.fatigue = choice
        return base
    for name in MECHANISMS:
        try:
            res = fit(trials, library, _refine(config, base, name))
        except ModelError as e:
            choice.errors[name] = str(e)
            continue
        results[name], seconds, runs = res, seconds + res.seconds, runs + res.model_runs
        choice.cost[name], choice.r2[name] = res.cost, list(res.r2)
    supported = [n for n in results if n != "none" and _supported(base, results[n])]
    choice.chosen = min(supported, key=lambda n: results[n].cost) if supported else "none"
    result = results[choice.chosen]
    result.seconds, result.model_runs, result.fatigue = seconds, runs, choice
    _tie(results, supported, choice)
    if result is base and len(results) > 1:
        _tried(base, choice)
    if len(results) > 1 and _stepped_train(base):
        _confounded(results, choice)
    if result is not base:           # the fit without fatigue has its comparison already
        result.ding = base.ding
        if base.ding:
            result.verdict.warnings += trust.against_baseline([tr.name for tr in trials], result.r2, base.ding.r2)
    return result


def _tried(base, choice: Choice) -> None:
    """The fit without fatigue kept after the mechanisms were fitted: its hints that a train
    ends below it (trust.fatigue_hint) no longer send the user to --fatigue, which has just
    run; they say what it found (GMe1's QR + SR + ISOM: 8 trials end 2-7 % low, the store
    reached a cost of 1.000 of none's)."""
    costs = ", ".join(f"the {n} {choice.cost[n] / choice.cost['none']:.3f}" for n in choice.cost if n != "none")
    found = (f"not a fatigue the mechanisms carry: fitted, they reached a cost of {costs} of the fit without "
             "fatigue (docs/identification.md)")
    base.verdict.warnings = [w.replace(trust.TIRES, found) for w in base.verdict.warnings]


def _tie(results: dict, supported: list[str], choice: Choice) -> None:
    """Where both mechanisms are supported and their costs differ by less than CHI2_1_999
    residual variances, the lower cost is chance: say that the trials do not tell them apart,
    with both costs (a slight sag on one train: synthetic muscle m05, which has the capacity,
    gave the store 0.988989 and the capacity 0.988998 of no fatigue's cost)."""
    others = [n for n in supported if n != choice.chosen]
    if not others:
        return
    chosen, other = results[choice.chosen], results[others[0]]
    if (other.cost - chosen.cost) / residual_variance(chosen) >= CHI2_1_999:
        return
    choice.tied = others[0]
    chosen.verdict.warnings.append(
        f"these trials do not tell the fatigue mechanisms apart: the {others[0]} reaches a cost "
        f"{other.cost / chosen.cost:.5f} of the {choice.chosen}'s, within {CHI2_1_999:g} residual variances; "
        f"the {choice.chosen} is kept for its lower cost, and either may be the muscle's")


def _stepped_train(base) -> bool:
    """Whether a long train has a step baseline: a lost resting tension then also lowers the
    force through the train, as fatigue does."""
    return any(f in STEPPED and long for f, long in zip(base.baseline_forms, base.long))


def _confounded(results: dict, choice: Choice) -> None:
    """Where a long train has a step baseline, the chosen fit (with or without fatigue) and the
    best other one may differ by less than the choice's test yet move a parameter by more
    than CONFOUND standard errors of the chosen fit: then the trials do not tell fatigue from
    the lost resting tension; record the other fit's values and warn (parameters the chosen
    fit determines only)."""
    chosen = results[choice.chosen]
    name = min((n for n in results if n != choice.chosen), key=lambda n: results[n].cost)
    other = results[name]
    determined = [n for n in chosen.fitted if n in chosen.parameters and n not in chosen.verdict.undetermined
                  and chosen.stderr[n] <= abs(chosen.parameters[n])]
    moved = {n: other.parameters[n] for n in determined
             if abs(other.parameters[n] - chosen.parameters[n]) > CONFOUND * chosen.stderr[n]}
    if not moved:
        return
    choice.confounded, choice.confounded_with = moved, name
    values = ", ".join(f"{n} {v:.4g} ({100 * (v / chosen.parameters[n] - 1):+.1f} %)" for n, v in moved.items())
    how = "without fatigue" if name == "none" else f"with --fatigue {name}"
    chosen.verdict.warnings.append(
        f"fatigue and the lost resting tension are not told apart by these trials: {how} (cost "
        f"{other.cost / chosen.cost:.3f} of the chosen fit's) {values}; the truth may lie between; a second "
        "train after a rest separates them")


NESTED_DRAIN = 1e-3     # the drain's start for the nested search, relative to its own fit's


def nested(trials, library: bytes, config, fit: Callable):
    """An explicit mechanism (--fatigue store | capacity) contains the model without fatigue
    (its drain at 0), so its fit must not be worse: its own fit, and a local search that
    starts at the optimum without fatigue (per-trial values too) with the drain a thousandth
    of the own fit's, where the cost is that of no fatigue; the lower cost is kept. With
    nothing else fitted (--fit none), the own fit alone. Every fit takes the baseline forms
    the fit without fatigue chose, so their costs compare."""
    if config.fitted == [] and not config.per_trial:
        return fit(trials, library, config)
    base = fit(trials, library, dataclasses.replace(config, fatigue=None, ding=False))
    if base.stopped:                 # the budget ran out: the fit without fatigue is what there is
        return base
    own = fit(trials, library, dataclasses.replace(config, baseline_forms=base.baseline_forms))
    drain, recovery = MECHANISMS[config.fatigue]
    near = _refine(config, base, config.fatigue)
    # from the optimum alone (starts 0): the own fit has run the search from the data's start
    # already, with the same baseline forms, so that second search would repeat it to the bit
    near = dataclasses.replace(near, starts=0, start={**near.start, drain: NESTED_DRAIN * own.parameters[drain],
                                                      recovery: own.parameters[recovery]})
    refined = fit(trials, library, near)
    best = own if own.cost <= refined.cost else refined
    best.seconds = own.seconds + base.seconds + refined.seconds
    best.model_runs = own.model_runs + base.model_runs + refined.model_runs
    if best is refined and own.ding:
        best.ding = own.ding
        best.verdict.warnings += trust.against_baseline([tr.name for tr in trials], best.r2, own.ding.r2)
    return best


def _supported(base, res) -> bool:
    return res.cost < SUPPORT * base.cost and (base.cost - res.cost) > CHI2_2_999 * residual_variance(res)


def _refine(config, base, mechanism: str):
    """The config of the two local searches with `mechanism` added."""
    optimum = {n: base.parameters[n] for n in base.fitted if n in base.parameters}
    return dataclasses.replace(config, fatigue=mechanism, start=optimum, start_per_trial=list(base.per_trial),
                               screen=0, starts=1, ding=False, auto=False, baseline_forms=base.baseline_forms)
