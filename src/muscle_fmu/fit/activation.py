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
Where the lag is kept, its second lag (tau_act2: Ca_act follows calcium through two first-order
lags in series, docs/model.md, section 7) is tried the same way: one local search from the fit
with one lag, tau_act2 added at START2, kept by the same rule against the one-lag fit. Two lags
multiply their shares of a pulse train's content (at 100 Hz, 15 ms with 5 ms pass 1/31 of its
amplitude, 20 ms alone 1/13), so the force can be smooth without the slower rise of one long lag.

--activation smooth: the data's ripple chooses the lag instead of the cost. Where the fit
without the stage leaves a fused train's force rippling more than RIPPLE_MAX times the
measured (fit/ripple.py), tau_act is held at the first of LAGS (START, 1.41 START, 2 START)
that brings it within RIPPLE_MAX, each a local search from the fit without it. A fitted lag
does not do it: the squared error weighs the ripple little (the residual above 50 Hz is
1.3 % of GMe1's cost) and the rises much, so a free tau_act goes back to nothing, or takes
calcium's decay while calcium becomes fast (docs/identification.md). The report says what the smoothing costs.
"""
from __future__ import annotations

import dataclasses
from typing import Callable

from muscle_fmu.fit import ripple
from muscle_fmu.fit.choice import refined, settle
from muscle_fmu.fit.significance import CHI2, residual_variance
from muscle_fmu.model.equations import ModelError

NAMES = ["tau_act"]
SECOND = ["tau_act2"]
START = 0.01          # s
START2 = 0.005        # s: the second lag's start, shorter than START (equal lags are the search's saddle:
#                       the cost is symmetric in the two)
BOUND_LO = 1e-4       # s: fmu_src/model.h TAU_ACT_MIN, the shortest lag the core takes
BOUND_HI = 1.0        # s: slower than any twitch's rise
CHOICES = ("off", "on", "auto", "smooth")
SUPPORT = 0.99        # the stage must bring the cost below this fraction of the fit without it
CHI2_1_999 = CHI2[1]  # and lower it by this many residual variances (chi-square, 1 dof, p = 0.001)
RIPPLE_MAX = 2.0      # smooth: the predicted ripple the lag must bring the force within, of the measured's
LAGS = (START, START * 2 ** 0.5, 2 * START)   # smooth: the lags tried, in this order


def starts(params: dict, movable: set[str]) -> dict[str, float]:
    """tau_act's start where it is fitted and off (0) in the settings."""
    out = {}
    if "tau_act" in movable and not params.get("tau_act", 0.0) > 0.0:
        out["tau_act"] = START
    if "tau_act2" in movable and not params.get("tau_act2", 0.0) > 0.0:
        out["tau_act2"] = START2
    return out


@dataclasses.dataclass
class Choice:
    chosen: str = "off"                 # off | on
    cost: dict[str, float] = dataclasses.field(default_factory=dict)
    r2: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    tau_act: float = 0.0                # the fitted (auto) or held (smooth) lag
    error: str = ""                     # why the fit with the stage could not be made
    skipped: str = ""
    mode: str = "auto"                  # auto (the cost chooses) | smooth (the ripple chooses)
    ripple: dict[str, float | None] = dataclasses.field(default_factory=dict)   # off | on | a held lag
    #                                     ("10 ms"): the predicted force's ripple, of the measured's
    second: str = ""                    # the second lag (auto, the lag kept): on | off; "" not tried
    tau_act2: float = 0.0               # its fitted value (tried), kept where second is on
    tau_act_two: float = 0.0            # tau_act in that fit (tau_act above is the one-lag fit's)
    second_error: str = ""              # why its fit could not be made

    def text(self) -> str:
        if self.skipped:
            return f"activation stage: off ({self.skipped})"
        if self.error:
            return f"activation stage: off (its fit failed: {self.error})"
        if self.mode == "smooth":
            return self._smooth_text()
        rule = (f"kept where it lowers the cost to below {SUPPORT:g} of the fit without it and by more "
                f"than {CHI2_1_999:g} residual variances")
        text = f"activation stage: {self.chosen} (tau_act {1e3 * self.tau_act:.3g} ms: {self._against()}; {rule})"
        if self.cost["on"] > self.cost["off"]:
            # a search from the optimum without the stage, plus a lag, cannot lose by the stage itself
            # (a short lag is nearly the fit without it): it stopped in another valley
            text += ("; the search with the stage ended above the fit without it, in another valley "
                     f"(from tau_act {1e3 * START:g} ms): it found no lag that helps, which is not to "
                     "say there is none; --activation on fits it from the data's start")
        if self.second or self.second_error:
            text += "; " + self._second_text()
        kept = self.ripple.get("two" if self.second == "on" else self.chosen)
        if kept is not None and kept > RIPPLE_MAX:
            text += (f"; the fit's force ripples {kept:.2f}x the measured above {ripple.RIPPLE_HZ:g} Hz in the "
                     "fused trains (it follows each pulse's calcium): --activation smooth holds a lag that "
                     "smooths it, at the cost it reports")
        return text

    def _smooth_text(self) -> str:
        tried = ", ".join(f"{k}: {v:.2f}x" if v is not None else f"{k}: not fitted" for k, v in self.ripple.items()
                          if k not in ("off", "on"))
        head = (f"activation stage: {self.chosen} (--activation smooth: without it the force ripples "
                f"{self.ripple['off']:.2f}x the measured above {ripple.RIPPLE_HZ:g} Hz in the fused trains")
        if self.chosen == "off":
            return head + f", within {RIPPLE_MAX:g}x: no lag held)"
        reached = "within" if self.ripple["on"] <= RIPPLE_MAX else "still above"
        return head + f"; tau_act held at {1e3 * self.tau_act:.3g} ms ({tried}), {reached} {RIPPLE_MAX:g}x; " \
            f"{self._against()})"

    def _second_text(self) -> str:
        if self.second_error:
            return f"second lag: off (its fit failed: {self.second_error})"
        r = self.ripple
        ripples = (f", ripple {r['two']:.2f}x against {r['on']:.2f}x the measured"
                   if r.get("two") is not None and r.get("on") is not None else "")
        return (f"second lag: {self.second} (tau_act2 {1e3 * self.tau_act2:.3g} ms with tau_act "
                f"{1e3 * self.tau_act_two:.3g} ms: cost "
                f"{self.cost['two'] / self.cost['on']:.4f} of the fit with one lag{ripples}; the same rule)")

    def _against(self) -> str:
        """The fit with the stage against the one without: cost ratio and R2."""
        return (f"cost {self.cost['on'] / self.cost['off']:.4f} of the fit without it, R2 "
                + " ".join(f"{r:.4f}" for r in self.r2["on"]) + " against "
                + " ".join(f"{r:.4f}" for r in self.r2["off"]))


def supported(off, on) -> bool:
    return on.cost < SUPPORT * off.cost and (off.cost - on.cost) > CHI2_1_999 * residual_variance(on)


def _plain(config):
    """The config without the stage (and its second lag, which needs it)."""
    return dataclasses.replace(config, activation="off", fitted=[n for n in config.fitted if n not in NAMES + SECOND])


def _no_held_second_lag(config, mode: str) -> None:
    """auto and smooth fit without the stage first, where a second lag cannot stand."""
    if config.base.get("tau_act2", 0.0) > 0.0:
        raise ModelError(f"--set tau_act2 with --activation {mode}: the fit without the activation stage comes "
                         "first, and a second lag needs tau_act; give --activation on (tau_act fitted beside the "
                         "held tau_act2), or leave tau_act2 to --activation auto")


def _from(plain, off, config):
    """A local search from the fit without the stage (per-trial values and baseline forms too),
    with the fatigue mechanism that fit chose."""
    optimum = {n: off.parameters[n] for n in off.fitted if n in off.parameters}
    near = dataclasses.replace(plain, start=optimum, start_per_trial=list(off.per_trial), screen=0, starts=0,
                               ding=False, baseline_forms=off.baseline_forms)
    if config.fatigue == "auto" and off.fatigue is not None:
        near = dataclasses.replace(near, fatigue=None if off.fatigue.chosen == "none" else off.fatigue.chosen)
    return near


def _settle(off, on, choice: Choice, keep: bool):
    """The result kept, with both fits' time and runs, and the choice."""
    return settle(off, on, choice, keep, "activation", ("ding", "fatigue"))


def choose(trials, library: bytes, config, fit: Callable):
    """The fit with the activation stage where the trials support it; `fit(trials, library,
    config)` fits one configuration (with the fatigue choice inside)."""
    _no_held_second_lag(config, "auto")
    plain = _plain(config)
    off = fit(trials, library, plain)
    choice = Choice(cost={"off": off.cost}, r2={"off": list(off.r2)}, ripple={"off": ripple.of_fit(trials, off)})
    if off.stopped:
        choice.skipped = f"not tried: {off.stopped}"
        off.activation = choice
        return off
    near = _from(plain, off, config)
    refine = dataclasses.replace(near, fitted=plain.fitted + NAMES, start={**near.start, "tau_act": START})
    on = refined(fit, trials, library, refine, off, choice, "activation")
    if on is None:
        return off
    choice.cost["on"], choice.r2["on"], choice.tau_act = on.cost, list(on.r2), on.parameters["tau_act"]
    choice.ripple["on"] = ripple.of_fit(trials, on)
    kept = supported(off, on)
    result = _settle(off, on, choice, kept)
    if not kept or on.stopped:
        return result
    return _second(trials, library, refine, result, choice, fit)


def _second(trials, library: bytes, refine, one, choice: Choice, fit: Callable):
    """The second lag, tried from the fit with one lag (`one`, the result kept): kept where it
    lowers the cost as the first did (supported)."""
    near = dataclasses.replace(refine, fitted=refine.fitted + SECOND, start_per_trial=list(one.per_trial),
                               start={**{n: one.parameters[n] for n in one.fitted if n in one.parameters},
                                      "tau_act2": START2}, baseline_forms=one.baseline_forms)
    two = refined(fit, trials, library, near, one, choice, "activation", error="second_error")
    if two is None:
        return one
    choice.cost["two"], choice.r2["two"], choice.tau_act2 = two.cost, list(two.r2), two.parameters["tau_act2"]
    choice.tau_act_two = two.parameters["tau_act"]
    choice.ripple["two"] = ripple.of_fit(trials, two)
    # the choices made before the second lag carry over
    return settle(one, two, choice, supported(one, two), "activation", ("ding", "fatigue"), chosen="second")


def _label(tau: float) -> str:
    return f"{1e3 * tau:.3g} ms"


def smooth(trials, library: bytes, config, fit: Callable):
    """--activation smooth: the fit without the stage, and where its force ripples more than
    RIPPLE_MAX times the measured, the stage held at the shortest of the LAGS that brings it
    within (where none does, the one with the least ripple: a lag near calcium's own decay
    lets the fit make calcium fast instead, and the ripple comes back)."""
    if "tau_act" in config.base:
        raise ModelError("--activation smooth chooses tau_act from the ripple; --set tau_act holds it: give one")
    _no_held_second_lag(config, "smooth")
    plain = _plain(config)
    off = fit(trials, library, plain)
    choice = Choice(mode="smooth", cost={"off": off.cost}, r2={"off": list(off.r2)},
                    ripple={"off": ripple.of_fit(trials, off)})
    off.activation = choice
    if off.stopped or choice.ripple["off"] is None:
        choice.skipped = (f"not tried: {off.stopped}" if off.stopped else
                          f"--activation smooth: no train faster than {ripple.RIPPLE_HZ:g} Hz, sampled faster than "
                          f"{2 * ripple.RIPPLE_HZ:g} Hz, to measure a ripple on")
        return off
    if choice.ripple["off"] <= RIPPLE_MAX:
        return off
    near, fits, ripples = _from(plain, off, config), {}, {}
    for tau in LAGS:
        try:
            fits[tau] = fit(trials, library, dataclasses.replace(near, base={**near.base, "tau_act": tau}))
        except ModelError as e:
            if not fits:                   # nothing to keep: the stage stays off, and why
                choice.error = f"tau_act held at {_label(tau)}: {e}"
            choice.ripple[_label(tau)] = None          # said in the report: not fitted
            break
        ripples[tau] = choice.ripple[_label(tau)] = ripple.of_fit(trials, fits[tau])
        if ripples[tau] <= RIPPLE_MAX or fits[tau].stopped:
            break
        # the next lag's search starts where this one ended: nearer than the fit without it
        near = dataclasses.replace(near, start={n: fits[tau].parameters[n] for n in near.start},
                                   start_per_trial=list(fits[tau].per_trial))
    if not fits:
        return off
    tau = min(ripples, key=ripples.get)
    on = fits[tau]
    on.seconds, on.model_runs = sum(f.seconds for f in fits.values()), sum(f.model_runs for f in fits.values())
    choice.cost["on"], choice.r2["on"], choice.tau_act = on.cost, list(on.r2), tau
    choice.ripple["on"] = ripples[tau]
    return _settle(off, on, choice, True)
