"""The potentiation in a fit (docs/model.md, section 5a): the force capacity's state with a
negative gain g_fc, so the force grows with the release and the growth decays with tau_fc.
`identify --potentiation on` fits k_fc, tau_fc and g_fc; `auto` keeps them where the trials ask
for them, by the calcium buffers' rule (fit/buffer.py: the outer choice, tried on the fit every
other choice made, three parameters against chi-square(3, 0.999)).

Its start (no value tuned on a judged muscle): g_fc at -1, so the force can at most double;
k_fc where the trial with the most release takes the state to a half (one run of each trial with
a probe drain that does not recover, whose fall gives each trial's release); tau_fc at 1 s,
longer than the trials. k_fc and tau_fc are searched in log scale within 1e3 of their starts,
g_fc linearly in [-11, 0] (fit/entries.py): 0 is no effect on the force, and above it the state
would be the capacity's fatigue, which --fatigue capacity fits (measured: with the bound at 1, the
fit of workloopR's loops with both buffers took it to 1, fatigue, and called that kept).

The state is the capacity's, so a fit with the capacity's fatigue cannot have it too.

The second threshold dCa_fc (docs/model.md, section 5b), where the command names it, is part of
this stage: fitted with k_fc, tau_fc and g_fc (from 0: the capacity on all of f_ce), held at its
base value in the fit without them, where the capacity is off and it would act on nothing.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from muscle_fmu import parallel
from muscle_fmu.fit.buffer import Stage
from muscle_fmu.fit.trials import stimulation
from muscle_fmu.model.equations import ModelError

NAMES = ["k_fc", "tau_fc", "g_fc"]
G_START = -1.0       # the force at most doubles
TAU_START = 1.0      # s: longer than the trials
PROBE_K = 1e-9       # L/mol: a drain too small to move anything but the state's log
PROBE_TAU = 1e5      # s: and no recovery within a trial


def _release(trial, params: dict, library: bytes) -> float:
    """The release from a full store integrated over the trial: -ln(fc) / k of a probe drain."""
    probe = {**params, **trial.settings, "k_fc": PROBE_K, "tau_fc": PROBE_TAU, "g_fc": 0.0}
    settings, steps = stimulation(trial, probe)
    fc = parallel.native_for(library).run(settings, trial.time, steps, outputs=("fc",), length=trial.length)
    return float(-math.log(max(float(np.min(fc)), 1e-300)) / PROBE_K)


def starts(trials, params: dict, library: bytes, names) -> dict[str, float]:
    """The potentiation's start for those of NAMES in `names` (none unless g_fc is fitted: k_fc
    and tau_fc alone are the capacity's fatigue, whose start is fit/initial.py's)."""
    if "g_fc" not in names:
        return {}
    most = max(_release(tr, params, library) for tr in trials)
    out = {"g_fc": G_START, "tau_fc": TAU_START}
    if most > 0.0:
        out["k_fc"] = math.log(2.0) / most
    return {n: v for n, v in out.items() if n in names}


def refuse(config) -> None:
    """The potentiation takes the capacity's state: not beside the capacity's fatigue, nor inside
    --fatigue auto's choice, which tries the capacity (auto tries the potentiation after it)."""
    if config.fatigue == "capacity":
        raise ModelError("--potentiation takes the force capacity's state (k_fc, tau_fc with a negative "
                         "g_fc), so it cannot be fitted beside --fatigue capacity: give --fatigue store or auto")
    if config.potentiation == "on" and config.fatigue == "auto":
        raise ModelError("--potentiation on with --fatigue auto: the fatigue's choice tries the capacity, whose "
                         "state the potentiation takes; give --fatigue store (or no --fatigue), or "
                         "--potentiation auto, which is tried on the fit --fatigue auto chose")


def conflict(off) -> str:
    """Why the fit without it leaves no room for the potentiation ('' where it does)."""
    if off.fatigue is not None and off.fatigue.chosen == "capacity":
        return "not tried: the fit without it chose the capacity's fatigue, whose state it would take"
    if "k_fc" in off.fitted:
        return "not tried: the fit without it fits the capacity (k_fc)"
    return ""


STAGE = Stage(tuple(NAMES), "potentiation", "potentiation", starts,
              ("ding", "fatigue", "activation", "buffer", "slow_buffer"), conflict)


OFFSET = "dCa_fc"    # the second threshold: the potentiation's where the command fits it


def stage_for(config) -> Stage:
    """The potentiation's stage, with dCa_fc in it where the command fits dCa_fc."""
    return dataclasses.replace(STAGE, names=STAGE.names + (OFFSET,)) if OFFSET in config.fitted else STAGE


def refuse_offset(config) -> None:
    """dCa_fc acts only where the capacity does: refused where nothing fits or sets it."""
    if OFFSET in config.fitted and config.potentiation == "off" and "k_fc" not in config.fitted \
            and not config.base.get("k_fc", 0.0) > 0.0:
        raise ModelError("dCa_fc: the capacity's second threshold acts only where the force capacity does "
                         "(k_fc > 0); expected --potentiation on or auto, k_fc among the fitted names, or "
                         "--set k_fc=... above 0")
