"""A warm start from another fit (`identify --warm-start FIT.json`): the command's own fit, and
one local search from the other fit's optimum with the other fit's form (its fitted names, and
any the command names to fit that it lacks); the result is the one the significance rule
prefers. With `--starts 0` the warm search runs alone: a refit from a previous fit, in the time
of one local search.

Why: a fit of one set of trials can end in a basin a fit of another set of the same muscle
reaches and it does not. On workloopR the three loops fitted with their work (--work-weight 1)
end at cost 89.0 from identify's own start, at 85.7 from the optimum of a force fit of all five
recordings, and the second predicts the held-out repeat wl_04 within the muscle's own repeat on
6 of its 6 cycles against 5 (docs/identification.md). Which start wins is decided by the
fitted trials' cost alone, never by a held-out figure.

The rule: the two forms' parameter counts are compared. Of equal counts the lower cost wins. Of
unequal counts the larger form wins only where it brings the cost below SUPPORT of the other's
and by more residual variances than the chi-square 0.999 quantile of the extra count (the rule
every optional part of a fit passes, significance.py); otherwise the smaller form is kept.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from scipy.stats import chi2

from muscle_fmu.fit import param_files
from muscle_fmu.fit.significance import residual_variance
from muscle_fmu.model.equations import ModelError

SUPPORT = 0.99      # the larger form must bring the cost below this fraction of the smaller's


@dataclasses.dataclass
class Start:
    """Another fit's optimum: every parameter's value and the shared names it fitted."""
    source: str
    values: dict[str, float]
    names: list[str]


@dataclasses.dataclass
class Choice:
    source: str
    chosen: str                                   # "own" | "warm"
    cost: dict[str, float] = dataclasses.field(default_factory=dict)
    count: dict[str, int] = dataclasses.field(default_factory=dict)   # fitted numbers of each form
    margin: float = 0.0                           # residual variances the larger form had to gain
    error: str = ""                               # why the warm fit could not be made
    alone: bool = False                           # --starts 0: the warm search alone, no own fit

    def text(self) -> str:
        if self.alone:
            return (f"warm start: the search from {self.source} alone (--starts 0: no own fit to compare), "
                    f"cost {self.cost['warm']:.6g} with {self.count['warm']} numbers")
        if self.error:
            return f"warm start from {self.source}: not used (its fit failed: {self.error}); the own fit kept"
        which = {"own": "the command's own fit", "warm": f"the search from {self.source}"}[self.chosen]
        rule = ("the lower cost wins" if self.count["own"] == self.count["warm"] else
                f"the form with more numbers wins where it lowers the cost below {SUPPORT:g} of the other's "
                f"and by more than {self.margin:.4g} residual variances")
        return (f"warm start: {which} kept (cost {self.cost['warm']:.6g} from {self.source} with "
                f"{self.count['warm']} numbers, {self.cost['own']:.6g} from the command's own start with "
                f"{self.count['own']}; {rule})")


def read(path: str | Path) -> Start:
    """A FIT.json's parameters (checked as every parameter file is) and its shared fitted names."""
    path = Path(path)
    if path.suffix != ".json":
        raise ModelError(f"--warm-start {path}: expected a FIT.json written by identify --out (its fitted names)")
    try:
        values = param_files.read(path)
        fitted = json.loads(path.read_text(encoding="utf-8"))["fitted"]
    except ModelError as e:
        raise ModelError(f"--warm-start {e}") from None
    except (KeyError, TypeError) as e:
        raise ModelError(f"--warm-start {path}: expected a FIT.json with \"fitted\" (identify --out): {e}") from None
    # the shared names only: per-trial labels (amplitude[trial]) belong to the start's own trials
    names = [str(n) for n in fitted if "[" not in str(n)] if isinstance(fitted, list) else []
    missing = [n for n in names if n not in values]
    if not names or missing:
        raise ModelError(f"--warm-start {path}: expected shared fitted names with values; "
                         + (f"no value for {', '.join(missing)}" if missing else "none fitted"))
    return Start(str(path), values, names)


def margin(extra: int) -> float:
    """Residual variances a form with `extra` more numbers must gain: chi-square's 0.999 quantile."""
    return float(chi2.ppf(0.999, extra))


def prefer(own, warm) -> tuple[str, float]:
    """("own" | "warm", the margin applied) by the rule above, from two fits' costs and counts."""
    n_own, n_warm = len(own.fitted), len(warm.fitted)
    if n_own == n_warm:
        return ("warm" if warm.cost < own.cost else "own"), 0.0
    small, large = ("own", "warm") if n_own < n_warm else ("warm", "own")
    res = {"own": own, "warm": warm}
    need = margin(abs(n_warm - n_own))
    gain = res[small].cost - res[large].cost
    wins = res[large].cost < SUPPORT * res[small].cost and gain > need * residual_variance(res[large])
    return (large if wins else small), need


def names_for(config, start: Start) -> list[str]:
    """The warm search's fitted names: the start's, and those the command names to fit that the
    start did not (at the start's value, or the command's base or the table's default)."""
    return list(start.names) + [n for n in config.fitted if n not in start.names]


def config_for(config, start: Start, own=None):
    """The warm search: the start's form with the command's fitted names added, one local search
    from its values (with an own fit, its per-trial values and baseline forms for the same trials),
    no stage chosen again."""
    names = names_for(config, start)
    values = {**{k: v for k, v in config.base.items() if k in names}, **start.values}
    base = {k: v for k, v in config.base.items() if k not in names}
    return dataclasses.replace(config, warm=None, fitted=names, base=base, start=values,
                               start_per_trial=list(own.per_trial) if own else [], starts=0, screen=0, retry={},
                               auto=False, fatigue=None, activation="off", buffer="off", slow_buffer="off",
                               potentiation="off",
                               baseline_forms=(list(own.baseline_forms) or None) if own else config.baseline_forms)


def choose(trials, library: bytes, config, own_fit, plain_fit):
    """The own fit (own_fit: the command's recipe) and the warm search (plain_fit), the preferred kept;
    with config.starts 0 the warm search alone (a refit from a previous fit)."""
    start = config.warm
    if config.starts == 0:
        warm = plain_fit(trials, library, config_for(config, start))
        warm.warm = Choice(start.source, "warm", {"warm": warm.cost}, {"warm": len(warm.fitted)}, alone=True)
        return warm
    own = own_fit(trials, library, dataclasses.replace(config, warm=None))
    if own.stopped:
        own.warm = Choice(start.source, "own", error="the budget ended in the own fit")
        return own
    try:
        warm = plain_fit(trials, library, config_for(config, start, own))
    except ModelError as e:
        own.warm = Choice(start.source, "own", error=str(e))
        own.verdict.warnings.append(own.warm.text())
        return own
    chosen, need = prefer(own, warm)
    kept = warm if chosen == "warm" else own
    kept.warm = Choice(start.source, chosen, {"own": own.cost, "warm": warm.cost},
                       {"own": len(own.fitted), "warm": len(warm.fitted)}, need)
    kept.seconds, kept.model_runs = own.seconds + warm.seconds, own.model_runs + warm.model_runs
    return kept
