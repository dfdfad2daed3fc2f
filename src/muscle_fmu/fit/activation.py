"""The activation stage in a fit (docs/model.md, section 7): its start, its bounds, and
`identify --activation auto`, which fits it only where the trials ask for it.

tau_act's table default, 0, means "off" and has no scale; a fit that moves it starts at
START, a lag within the range measured on muscle twitches (a few ms to tens of ms), and
searches it in log scale between the core's shortest lag and BOUND_HI.

--activation auto: the fit without the stage comes first; then one local search from its
optimum (per-trial values and baseline forms too) with tau_act added at START. The stage is
kept when it lowers the cost by more than chance would with its one parameter (the drop, in
residual variances, above the chi-square 0.999 quantile with 1 degree of freedom, 10.83) and
to below SUPPORT of the cost without it, as --fatigue auto decides (fit/mechanism.py).
"""
from __future__ import annotations

import dataclasses
from typing import Callable

from muscle_fmu.fit.significance import CHI2, residual_variance
from muscle_fmu.model.equations import ModelError

NAMES = ["tau_act"]
START = 0.01          # s
BOUND_LO = 1e-4       # s: fmu_src/model.h TAU_ACT_MIN, the shortest lag the core takes
BOUND_HI = 1.0        # s: slower than any twitch's rise
CHOICES = ("off", "on", "auto")
SUPPORT = 0.99        # the stage must bring the cost below this fraction of the fit without it
CHI2_1_999 = CHI2[1]  # and lower it by this many residual variances (chi-square, 1 dof, p = 0.001)


def starts(params: dict, movable: set[str]) -> dict[str, float]:
    """tau_act's start where it is fitted and off (0) in the settings."""
    if "tau_act" in movable and not params.get("tau_act", 0.0) > 0.0:
        return {"tau_act": START}
    return {}


@dataclasses.dataclass
class Choice:
    chosen: str = "off"                 # off | on
    cost: dict[str, float] = dataclasses.field(default_factory=dict)
    r2: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    tau_act: float = 0.0                # the fitted lag (where it was fitted)
    error: str = ""                     # why the fit with the stage could not be made
    skipped: str = ""

    def text(self) -> str:
        if self.skipped:
            return f"activation stage: off ({self.skipped})"
        if self.error:
            return f"activation stage: off (its fit failed: {self.error})"
        rule = (f"kept where it lowers the cost to below {SUPPORT:g} of the fit without it and by more "
                f"than {CHI2_1_999:g} residual variances")
        ratio = self.cost["on"] / self.cost["off"]
        return (f"activation stage: {self.chosen} (tau_act {1e3 * self.tau_act:.3g} ms: cost {ratio:.4f} of the "
                f"fit without it, R2 " + " ".join(f"{r:.4f}" for r in self.r2["on"]) + " against "
                + " ".join(f"{r:.4f}" for r in self.r2["off"]) + f"; {rule})")


def supported(off, on) -> bool:
    return on.cost < SUPPORT * off.cost and (off.cost - on.cost) > CHI2_1_999 * residual_variance(on)


def choose(trials, library: bytes, config, fit: Callable):
    """The fit with the activation stage where the trials support it; `fit(trials, library,
    config)` fits one configuration (with the fatigue choice inside)."""
    plain = dataclasses.replace(config, activation="off", fitted=[n for n in config.fitted if n not in NAMES])
    off = fit(trials, library, plain)
    choice = Choice(cost={"off": off.cost}, r2={"off": list(off.r2)})
    if off.stopped:
        choice.skipped = f"not tried: {off.stopped}"
        off.activation = choice
        return off
    optimum = {n: off.parameters[n] for n in off.fitted if n in off.parameters}
    refine = dataclasses.replace(
        plain, fitted=plain.fitted + NAMES, start={**optimum, "tau_act": START}, start_per_trial=list(off.per_trial),
        screen=0, starts=0, ding=False, baseline_forms=off.baseline_forms)
    if config.fatigue == "auto" and off.fatigue is not None:     # the mechanism the first fit chose
        refine = dataclasses.replace(refine, fatigue=None if off.fatigue.chosen == "none" else off.fatigue.chosen)
    try:
        on = fit(trials, library, refine)
    except ModelError as e:
        choice.error = str(e)
        off.activation = choice
        return off
    choice.cost["on"], choice.r2["on"], choice.tau_act = on.cost, list(on.r2), on.parameters["tau_act"]
    keep = supported(off, on)
    choice.chosen = "on" if keep else "off"
    result = on if keep else off
    result.seconds, result.model_runs = off.seconds + on.seconds, off.model_runs + on.model_runs
    result.activation = choice
    if keep:
        result.ding, result.fatigue = off.ding, off.fatigue
    return result
