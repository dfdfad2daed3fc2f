"""identify --fatigue: which fatigue mechanism the trials support (docs/identification.md).

The fit without fatigue comes first; each mechanism (the SR store, the force capacity) is
then added to it and the whole set refined from its optimum with one local search. A
mechanism is supported when it brings the cost below SUPPORT of the fit without fatigue;
of those, the lower cost wins, and if none is, the fit without fatigue stands. A recovery
time constant the trials do not determine (one train shows the drain, not the recovery)
is held at the table's value and the winner refitted. The result says what was chosen,
with every candidate's cost and R2.
"""
from __future__ import annotations

import dataclasses
from typing import Callable

from muscle_fmu.fit import trust
from muscle_fmu.fit.initial import MECHANISMS
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.variables import BY_NAME

SUPPORT = 0.9          # a mechanism must bring the cost below this fraction of no fatigue's
RECOVERY = {"store": "tau_sr", "capacity": "tau_fc"}


@dataclasses.dataclass
class Choice:
    chosen: str = "none"                                  # none | store | capacity
    cost: dict[str, float] = dataclasses.field(default_factory=dict)
    r2: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    errors: dict[str, str] = dataclasses.field(default_factory=dict)   # a candidate that could not be fitted
    held: dict[str, float] = dataclasses.field(default_factory=dict)   # a recovery held at the table's value

    def text(self) -> str:
        parts = [f"{n}: cost {self.cost[n] / self.cost['none']:.3f} of no fatigue's, R2 "
                 + " ".join(f"{r:.4f}" for r in self.r2[n]) for n in self.cost if n != "none"]
        parts += [f"{n}: not fitted ({e})" for n, e in self.errors.items()]
        held = "".join(f"; {n} held at {v:g} {BY_NAME[n].unit} (the trials do not determine the recovery)"
                       for n, v in self.held.items())
        return (f"fatigue mechanism chosen: {self.chosen} (supported: cost below {SUPPORT:g} of the fit without "
                f"fatigue, R2 " + " ".join(f"{r:.4f}" for r in self.r2["none"]) + "); " + "; ".join(parts) + held)


def choose(trials, library: bytes, config, fit: Callable):
    """The fit with the mechanism the trials support; `fit(trials, library, config)` fits one."""
    base = fit(trials, library, dataclasses.replace(config, fatigue=None))
    choice = Choice(cost={"none": base.cost}, r2={"none": list(base.r2)})
    results, seconds, runs = {"none": base}, base.seconds, base.model_runs
    for name in MECHANISMS:
        try:
            res = fit(trials, library, _refine(config, base, name))
        except ModelError as e:
            choice.errors[name] = str(e)
            continue
        results[name], seconds, runs = res, seconds + res.seconds, runs + res.model_runs
        choice.cost[name], choice.r2[name] = res.cost, list(res.r2)
    supported = [n for n in results if n != "none" and results[n].cost < SUPPORT * base.cost]
    choice.chosen = min(supported, key=lambda n: results[n].cost) if supported else "none"
    result = results[choice.chosen]
    tau = RECOVERY.get(choice.chosen)
    if tau in result.verdict.undetermined:
        choice.held[tau] = BY_NAME[tau].start
        drain = [n for n in MECHANISMS[choice.chosen] if n != tau]
        cfg = dataclasses.replace(_refine(config, result, choice.chosen), fatigue=None)
        result = fit(trials, library, dataclasses.replace(cfg, base={**cfg.base, tau: BY_NAME[tau].start},
                                                          fitted=[n for n in cfg.fitted if n != tau] + drain))
        seconds, runs = seconds + result.seconds, runs + result.model_runs
    result.seconds, result.model_runs, result.fatigue = seconds, runs, choice
    result.ding = base.ding
    if base.ding:
        result.verdict.warnings += trust.against_baseline([tr.name for tr in trials], result.r2, base.ding.r2)
    return result


def _refine(config, start_from, mechanism: str):
    """The config of one local search from another fit's optimum, with `mechanism` added."""
    start = {n: start_from.parameters[n] for n in start_from.fitted if n in start_from.parameters}
    return dataclasses.replace(config, fatigue=mechanism, start={**config.start, **start}, screen=0, starts=1,
                               ding=False, auto=False)
