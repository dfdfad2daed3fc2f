"""The calcium buffer in a fit (docs/model.md, section 10): its start, and `identify --buffer
auto`, which keeps it only where the trials ask for it.

Start (no value tuned on a judged muscle): k_buf at the recovery rate k_rec of the start, so an
empty buffer at first doubles calcium's decay; Ca_buf at the largest calcium the start makes on
the trial with the fewest pulses, so one short train half fills it; tau_buf at the table's 0.5 s.
All three are searched in log scale within 1e3 of their starts.

--buffer auto: the fit without the buffer comes first; then one local search from its optimum
(per-trial values and baseline forms too) with the buffer added at its start there. It is kept
where it lowers the cost by more than chance would with its three parameters (the drop, in
residual variances, above the chi-square 0.999 quantile with 3 degrees of freedom, 16.27) and
to below SUPPORT of the cost without it, as --activation auto decides.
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
CHOICES = ("off", "on", "auto")
SUPPORT = 0.99        # the buffer must bring the cost below this fraction of the fit without it
CHI2_3_999 = CHI2[3]  # and lower it by this many residual variances


def starts(trials, params: dict, library: bytes, names) -> dict[str, float]:
    """The buffer's start for those of NAMES in `names`: from one run of the shortest train."""
    if not set(NAMES) & set(names):
        return {}
    k_rec = -math.log(params["alpha"])
    shortest = min(range(len(trials)), key=lambda k: len(pulse_onsets(trials[k], {**params, **trials[k].settings})))
    tr = trials[shortest]
    settings, steps = stimulation(tr, {**params, **tr.settings, "k_buf": 0.0})
    ca = parallel.native_for(library).run(settings, tr.time, steps, outputs=("Ca",), length=tr.length)
    peak = float(np.max(ca))
    out = {"k_buf": k_rec, "tau_buf": 0.5}
    if peak > 0.0:
        out["Ca_buf"] = peak
    return {n: v for n, v in out.items() if n in names}


@dataclasses.dataclass
class Choice:
    chosen: str = "off"                 # off | on
    cost: dict[str, float] = dataclasses.field(default_factory=dict)
    r2: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    values: dict[str, float] = dataclasses.field(default_factory=dict)   # the fitted k_buf, Ca_buf, tau_buf
    error: str = ""                     # why the fit with the buffer could not be made
    skipped: str = ""

    def text(self) -> str:
        if self.skipped:
            return f"calcium buffer: off ({self.skipped})"
        if self.error:
            return f"calcium buffer: off (its fit failed: {self.error})"
        rule = (f"kept where it lowers the cost to below {SUPPORT:g} of the fit without it and by more "
                f"than {CHI2_3_999:g} residual variances")
        values = ", ".join(f"{n} {self.values[n]:.4g}" for n in NAMES)
        against = (f"cost {self.cost['on'] / self.cost['off']:.4f} of the fit without it, median R2 "
                   f"{float(np.median(self.r2['on'])):.4f} against {float(np.median(self.r2['off'])):.4f}")
        return f"calcium buffer: {self.chosen} ({values}: {against}; {rule})"


def supported(off, on) -> bool:
    return on.cost < SUPPORT * off.cost and (off.cost - on.cost) > CHI2_3_999 * residual_variance(on)


def with_buffer(config):
    """The config with the buffer's parameters fitted."""
    return dataclasses.replace(config, fitted=config.fitted + [n for n in NAMES if n not in config.fitted])


def choose(trials, library: bytes, config, fit: Callable):
    """The fit with the buffer where the trials support it; `fit(trials, library, config)` fits
    one configuration without this choice (the activation's and the fatigue's inside)."""
    plain = dataclasses.replace(config, buffer="off", fitted=[n for n in config.fitted if n not in NAMES])
    off = fit(trials, library, plain)
    choice = Choice(cost={"off": off.cost}, r2={"off": list(off.r2)})
    if off.stopped:
        choice.skipped = f"not tried: {off.stopped}"
        off.buffer = choice
        return off
    optimum = {n: off.parameters[n] for n in off.fitted if n in off.parameters}
    at_optimum = {**defaults(), **off.settings, **off.parameters}    # the inputs too (amplitude)
    start = {**optimum, **starts(trials, at_optimum, library, NAMES)}
    kept_lag = off.activation is not None and off.activation.chosen == "on"
    near = dataclasses.replace(with_buffer(plain), start=start, start_per_trial=list(off.per_trial), screen=0,
                               starts=0, ding=False, baseline_forms=off.baseline_forms,
                               activation="on" if kept_lag or plain.activation == "on" else "off")
    if config.fatigue == "auto" and off.fatigue is not None:     # the mechanism the fit without it chose
        near = dataclasses.replace(near, fatigue=None if off.fatigue.chosen == "none" else off.fatigue.chosen)
    on = refined(fit, trials, library, near, off, choice, "buffer")
    if on is None:
        return off
    choice.cost["on"], choice.r2["on"] = on.cost, list(on.r2)
    choice.values = {n: on.parameters[n] for n in NAMES}
    return settle(off, on, choice, supported(off, on), "buffer", ("ding", "fatigue", "activation"))
