"""The calcium buffers in a fit (docs/model.md, sections 10 and 10a): their starts, and
`identify --buffer auto` and `--slow-buffer auto`, which keep one only where the trials ask for it.

The buffer's start (no value tuned on a judged muscle): k_buf at the recovery rate k_rec of the
start, so an empty buffer at first doubles calcium's decay; Ca_buf at the largest calcium the start
makes on the trial with the fewest pulses, so one short train half fills it; tau_buf at the table's
0.5 s. The slow buffer's: k_buf2 at k_rec too; Ca_buf2 at twice k_buf2 times the largest integral
of calcium over a trial, so the trial with the most calcium half fills it (a memory across a
trial's bursts, not a reshaping of one pulse); tau_buf2 at the table's 1 s, longer than the
trials. All three are searched in log scale within 1e3 of their starts.

--buffer auto (--slow-buffer auto): the fit without it comes first; then one local search from
its optimum (per-trial values and baseline forms too, and the stages that fit chose) with the
buffer added at its start there. It is kept where it lowers the cost by more than chance would
with its three parameters (the drop, in residual variances, above the chi-square 0.999 quantile
with 3 degrees of freedom, 16.27) and to below SUPPORT of the cost without it, as --activation
auto decides. The slow buffer's choice is the outer one: it is tried on the fit that every other
choice made.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from muscle_fmu import parallel
from muscle_fmu.fit.choice import refined, settle
from muscle_fmu.fit.significance import CHI2, residual_variance
from muscle_fmu.fit.trials import pulse_onsets, stimulation
from muscle_fmu.model.variables import defaults

NAMES = ["k_buf", "Ca_buf", "tau_buf"]
SLOW_NAMES = ["k_buf2", "Ca_buf2", "tau_buf2"]
CHOICES = ("off", "on", "auto")
SUPPORT = 0.99        # the buffer must bring the cost below this fraction of the fit without it
CHI2_3_999 = CHI2[3]  # and lower it by this many residual variances


def _calcium(trial, params: dict, library: bytes) -> np.ndarray:
    """Calcium on a trial at `params`, without the slow buffer (it is what the start sizes)."""
    settings, steps = stimulation(trial, {**params, **trial.settings, "k_buf2": 0.0})
    return parallel.native_for(library).run(settings, trial.time, steps, outputs=("Ca",), length=trial.length)


def starts(trials, params: dict, library: bytes, names) -> dict[str, float]:
    """The buffer's start for those of NAMES in `names`: from one run of the shortest train."""
    if not set(NAMES) & set(names):
        return {}
    k_rec = -math.log(params["alpha"])
    shortest = min(range(len(trials)), key=lambda k: len(pulse_onsets(trials[k], {**params, **trials[k].settings})))
    peak = float(np.max(_calcium(trials[shortest], {**params, "k_buf": 0.0}, library)))
    out = {"k_buf": k_rec, "tau_buf": 0.5}
    if peak > 0.0:
        out["Ca_buf"] = peak
    return {n: v for n, v in out.items() if n in names}


def slow_starts(trials, params: dict, library: bytes, names) -> dict[str, float]:
    """The slow buffer's start for those of SLOW_NAMES in `names`: one run of each trial."""
    if not set(SLOW_NAMES) & set(names):
        return {}
    k_rec = -math.log(params["alpha"])
    most = max(float(np.trapezoid(_calcium(tr, params, library), tr.time)) for tr in trials)
    out = {"k_buf2": k_rec, "tau_buf2": 1.0}
    if most > 0.0:
        out["Ca_buf2"] = 2.0 * k_rec * most
    return {n: v for n, v in out.items() if n in names}


@dataclasses.dataclass(frozen=True)
class Stage:
    """One stage as a fit's choice (a buffer, or fit/potentiation.py's): its parameters, FitConfig's
    and FitResult's field, its name in the report, its start, the results of the fit without it
    that the fit with it carries (the choices made inside it, held in the fit with it), and why
    the fit without it leaves no room for it ('' where it does)."""
    names: tuple[str, ...]
    field: str
    label: str
    start: Callable
    carried: tuple[str, ...]
    conflict: Callable | None = None


FAST = Stage(tuple(NAMES), "buffer", "calcium buffer", starts, ("ding", "fatigue", "activation"))
SLOW = Stage(tuple(SLOW_NAMES), "slow_buffer", "slow calcium buffer", slow_starts,
             ("ding", "fatigue", "activation", "buffer"))


@dataclasses.dataclass
class Choice:
    chosen: str = "off"                 # off | on
    cost: dict[str, float] = dataclasses.field(default_factory=dict)
    r2: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    values: dict[str, float] = dataclasses.field(default_factory=dict)   # the fitted k_buf, Ca_buf, tau_buf
    error: str = ""                     # why the fit with the buffer could not be made
    skipped: str = ""
    label: str = FAST.label             # which buffer
    names: tuple[str, ...] = FAST.names

    def text(self) -> str:
        if self.skipped:
            return f"{self.label}: off ({self.skipped})"
        if self.error:
            return f"{self.label}: off (its fit failed: {self.error})"
        rule = (f"kept where it lowers the cost to below {SUPPORT:g} of the fit without it and by more "
                f"than {CHI2_3_999:g} residual variances")
        values = ", ".join(f"{n} {self.values[n]:.4g}" for n in self.names)
        against = (f"cost {self.cost['on'] / self.cost['off']:.4f} of the fit without it, median R2 "
                   f"{float(np.median(self.r2['on'])):.4f} against {float(np.median(self.r2['off'])):.4f}")
        return f"{self.label}: {self.chosen} ({values}: {against}; {rule})"


def supported(off, on) -> bool:
    return on.cost < SUPPORT * off.cost and (off.cost - on.cost) > CHI2_3_999 * residual_variance(on)


def with_buffer(config, stage: Stage = FAST):
    """The config with the buffer's parameters fitted."""
    return dataclasses.replace(config, fitted=config.fitted + [n for n in stage.names if n not in config.fitted])


def _held(plain, off, stage: Stage) -> dict:
    """The stages the fit without this one chose, held in the fit with it: the activation (and
    its second lag), the fatigue mechanism and the buffers chosen inside it (the buffer for the
    slow buffer; both for the potentiation)."""
    act = off.activation
    kept_lag = act is not None and act.chosen == "on"
    held = {"activation": "on" if kept_lag or plain.activation == "on" else "off"}
    fitted = list(plain.fitted)
    if act is not None and act.second == "on" and "tau_act2" not in fitted:
        fitted.append("tau_act2")
    for inner in ("buffer", "slow_buffer"):
        if inner in stage.carried:
            kept = getattr(off, inner) is not None and getattr(off, inner).chosen == "on"
            held[inner] = "on" if kept or getattr(plain, inner) == "on" else "off"
    if plain.fatigue == "auto" and off.fatigue is not None:     # the mechanism the fit without it chose
        held["fatigue"] = None if off.fatigue.chosen == "none" else off.fatigue.chosen
    return {**held, "fitted": fitted}


def choose(trials, library: bytes, config, fit: Callable, stage: Stage = FAST):
    """The fit with the buffer where the trials support it; `fit(trials, library, config)` fits
    one configuration without this choice (the other stages' choices inside)."""
    plain = dataclasses.replace(config, **{stage.field: "off"}, fitted=[n for n in config.fitted if n not in stage.names])
    off = fit(trials, library, plain)
    choice = Choice(cost={"off": off.cost}, r2={"off": list(off.r2)}, label=stage.label, names=stage.names)
    why = f"not tried: {off.stopped}" if off.stopped else (stage.conflict(off) if stage.conflict else "")
    if why:
        choice.skipped = why
        setattr(off, stage.field, choice)
        return off
    optimum = {n: off.parameters[n] for n in off.fitted if n in off.parameters}
    at_optimum = {**defaults(), **off.settings, **off.parameters}    # the inputs too (amplitude)
    start = {**optimum, **stage.start(trials, at_optimum, library, stage.names)}
    held = _held(plain, off, stage)
    near = dataclasses.replace(plain, start=start, start_per_trial=list(off.per_trial), screen=0, starts=0,
                               ding=False, baseline_forms=off.baseline_forms, **held)
    near = with_buffer(near, stage)
    on = refined(fit, trials, library, near, off, choice, stage.field)
    if on is None:
        return off
    choice.cost["on"], choice.r2["on"] = on.cost, list(on.r2)
    choice.values = {n: on.parameters[n] for n in stage.names}
    return settle(off, on, choice, supported(off, on), stage.field, stage.carried)
