"""A synthetic population of isometric muscles, as a user's recordings would come: for each
muscle a twitch and two tetani at different frequencies, 3 s at 1 kHz on a stiff
transducer (k_l 1e5 N/m), with resting tension, baseline drift and 1-3 % noise, as CSV
files with a sidecar JSON each.

The muscles are drawn over the ranges real recordings span (issue 17): f_max 0.05-10 N,
twitch/tetanus 0.01-0.3 (draws outside are redrawn), resting tension 0.03-1.7 N scaled
with the muscle, drift -0.37..+0.01 N over 3 s scaled likewise, trains of 50-100 pulses
at 53-100 Hz, white noise of 1-3 % of the twitch's rise (one transducer for all three
trials, chosen to resolve the twitch). What varies is what the default fit can express (f_max, a_c2, the calcium
recovery alpha, the viscosity c_0, the dead time t_0); the rest stays at the table's
defaults. Every SAG_EVERY-th muscle also sags: its force capacity (k_fc, docs/model.md
section 5) is set so that the first tetanus loses 0.2-15 % of its peak by the end of the
train (log-uniform: median about 2 %, as the real population's 0.2-15 %, median 3 %), and
it recovers with tau_fc 5-60 s; drawn from a separate stream, so the other draws are the
same with or without it. The traces come from the batch library at rtol 1e-10 (within 1e-8 N of the
reference solver: test_batch.py), which makes 60 three-second traces in about 2 s.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

RATE = 1e3            # Hz, sampling
DURATION = 3.0        # s, every trial
K_L = 1e5             # N/m, the force transducer
K_EFF = K_L * 6.15e6 / (K_L + 6.15e6)


@dataclass
class Muscle:
    name: str
    truth: dict          # the generating parameters
    trials: dict         # kind -> (settings for the sidecar, rest, drift, noise)
    ratio: float         # twitch / tetanus peak rise
    loss: dict = field(default_factory=dict)   # kind -> Loss: the resting tension a contraction takes


@dataclass
class Loss:
    """The resting tension an isolated muscle loses when it contracts (issue 24: frog muscles
    lose a median 15 % of a twitch's amplitude, up to 45 %, and 7 % of a tetanus's, up to
    12 %; about 70 % of a twitch's loss 0.6 s after the stimulus, 95 % of a tetanus's 1 s
    after the train, and the rest falls slowly to the end of the record): from the onset of
    the contraction (first stimulus + t_0), a fraction of the trial's rise, a fast part with
    time constant tau and a slow one (share `slow`, time constant tau_slow)."""
    fraction: float
    tau: float
    slow: float
    tau_slow: float

    def curve(self, t: np.ndarray, onset: float, rise: float) -> np.ndarray:
        s = np.clip(t - onset, 0.0, None)
        shape = (1.0 - self.slow) * -np.expm1(-s / self.tau) + self.slow * -np.expm1(-s / self.tau_slow)
        return -self.fraction * rise * shape


LOSS_TWITCH = (0.0, 0.45)     # of the twitch's rise
LOSS_TETANUS = (0.0, 0.12)    # of the tetanus's
LOSS_TAU = (0.1, 0.5)         # s
LOSS_SLOW = (0.1, 0.3)        # share of the loss in the slow part
LOSS_TAU_SLOW = (3.0, 10.0)   # s


def _draw(rng) -> dict:
    k_rec = math.exp(rng.uniform(math.log(5.0), math.log(40.0)))
    tau_mech = rng.uniform(5e-3, 25e-3)
    return {"f_max": math.exp(rng.uniform(math.log(0.05), math.log(10.0))),
            "a_c2": math.exp(rng.uniform(math.log(0.005), math.log(0.5))),
            "alpha": math.exp(-k_rec), "c_0": tau_mech * K_EFF, "t_0": rng.uniform(5e-3, 25e-3)}


def _protocols(rng) -> dict:
    out = {}
    for kind in ("twitch", "tetanus_a", "tetanus_b"):
        start = float(rng.uniform(0.3, 0.6))
        if kind == "twitch":
            out[kind] = {"amplitude": 6.6, "frequency": 1.0, "train_start": start, "train_duration": 1e-3}
            continue
        freq = float(rng.uniform(53.0, 100.0)) if kind == "tetanus_a" else None
        out[kind] = {"amplitude": 6.6, "frequency": freq, "train_start": start, "pulses": int(rng.integers(50, 101))}
    a = out["tetanus_a"]["frequency"]          # the second tetanus: another frequency, >= 15 Hz away
    b = a + 25.0 if a < 76.5 else a - 25.0
    out["tetanus_b"]["frequency"] = float(b)
    for kind in ("tetanus_a", "tetanus_b"):
        p = out[kind]
        p["train_duration"] = (p.pop("pulses") - 0.5) / p["frequency"]
    return out


SAG_EVERY = 4          # muscles m01, m05, m09, ... sag
SAG_RANGE = (0.002, 0.15)


def sag(f: np.ndarray, t: np.ndarray, settings: dict, t_0: float) -> float:
    """The fraction of the force's rise lost between its peak and the end of the train."""
    end = settings["train_start"] + settings["train_duration"] + t_0
    late = (t > end - 0.01) & (t <= end + 1e-3)
    return 1.0 - (f[late].mean() - f[0]) / (f.max() - f[0])


def _sagging(native, truth: dict, settings: dict, target: float) -> float:
    """The k_fc whose first tetanus sags by `target` (bisection in log k_fc; sag grows with it)."""
    t, lo, hi = _times(), 1e-7, 1e-1
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        f = native.run({**truth, "k_fc": mid, "k_l": K_L, **settings}, t, rtol=1e-10)
        lo, hi = (mid, hi) if sag(f, t, settings, truth["t_0"]) < target else (lo, mid)
    return math.sqrt(lo * hi)


def _times() -> np.ndarray:
    return np.arange(int(DURATION * RATE)) / RATE


def _peaks(native, truth: dict, protocols: dict, t: np.ndarray) -> dict[str, float]:
    """The twitch's and the first tetanus's rise above rest, noise-free."""
    out = {}
    for kind in ("twitch", "tetanus_a"):
        f = native.run({**truth, "k_l": K_L, **protocols[kind]}, t, rtol=1e-10)
        out[kind] = float(f.max() - f[0])
    return out


def make(native, n: int = 20, seed: int = 17) -> list[Muscle]:
    """n muscles; `native` is a NativeModel (the batch library)."""
    rng = np.random.default_rng(seed)
    muscles, t = [], _times()
    while len(muscles) < n:
        truth, protocols = _draw(rng), _protocols(rng)
        peaks = _peaks(native, truth, protocols, t)
        ratio = peaks["twitch"] / peaks["tetanus_a"]
        if not 0.01 <= ratio <= 0.3 or peaks["tetanus_a"] < 0.3 * truth["f_max"]:
            continue                      # outside what real muscles show: draw again
        scale, noise = peaks["tetanus_a"], float(rng.uniform(0.01, 0.03)) * peaks["twitch"]
        trials = {}
        for kind, settings in protocols.items():
            trials[kind] = (settings, float(rng.uniform(0.03, 1.7)) * scale / 2.6,
                            float(rng.uniform(-0.37, 0.01)) * scale / 2.6 / DURATION, noise)
        muscles.append(Muscle(f"m{len(muscles):02d}", truth, trials, ratio))
    fatigue = np.random.default_rng(seed + 1)
    for m in muscles[1::SAG_EVERY]:
        target = math.exp(fatigue.uniform(*np.log(SAG_RANGE)))
        m.truth["tau_fc"] = float(fatigue.uniform(5.0, 60.0))
        m.truth["k_fc"] = _sagging(native, m.truth, m.trials["tetanus_a"][0], target)
    return muscles


LAG_RANGE = (3e-3, 8e-3)      # s: tau_act, log-uniform (with_lag)


def with_lag(native, muscles: list[Muscle], seed: int = 31) -> list[Muscle]:
    """The same muscles with an activation lag (tau_act, docs/model.md section 7) drawn
    log-uniform over LAG_RANGE from a stream of their own; the first has none (the stage
    auto must then not keep). Why: laid beside workloopR's four twitches, the paper's model's
    twitches rise too abruptly. The rise's shape, (t50 - t10) / (t90 - t50) of the peak: 0.58-0.62
    on workloopR, 0.44-0.51 on all 20 muscles of make() without a lag, 0.52-0.71 with 3-8 ms
    (median 0.61 at 5 ms). The twitch/tetanus ratio is the lagged muscle's."""
    rng, t, out = np.random.default_rng(seed), _times(), []
    for k, m in enumerate(muscles):
        tau = 0.0 if k == 0 else math.exp(rng.uniform(*np.log(LAG_RANGE)))
        truth = {**m.truth, "tau_act": float(tau)}
        peaks = _peaks(native, truth, {kind: settings for kind, (settings, *_) in m.trials.items()}, t)
        out.append(Muscle(f"{m.name}_lag", truth, dict(m.trials), peaks["twitch"] / peaks["tetanus_a"],
                          dict(m.loss)))
    return out


def with_loss(muscles: list[Muscle], seed: int = 24) -> list[Muscle]:
    """The same muscles losing resting tension as isolated muscles do (Loss), drawn from a
    stream of their own: the first loses nothing (the form auto must then not take), the
    others uniformly over LOSS_TWITCH / LOSS_TETANUS."""
    rng = np.random.default_rng(seed)
    out = []
    for k, m in enumerate(muscles):
        loss = {}
        for kind in m.trials:
            span = LOSS_TWITCH if kind == "twitch" else LOSS_TETANUS
            loss[kind] = Loss(0.0 if k == 0 else float(rng.uniform(*span)), float(rng.uniform(*LOSS_TAU)),
                              float(rng.uniform(*LOSS_SLOW)), float(rng.uniform(*LOSS_TAU_SLOW)))
        out.append(Muscle(f"{m.name}_loss", dict(m.truth), dict(m.trials), m.ratio, loss))
    return out


def write(native, muscle: Muscle, folder: Path, seed: int = 0, drift: bool = True,
          metadata: dict | None = None) -> dict[str, Path]:
    """The muscle's three trials as CSV + sidecar JSON in `folder`: kind -> CSV path. The
    force is the model's plus the resting tension (minus the model's own rest), a linear
    drift over the whole recording (zero at the first stimulus; none for a muscle with a
    loss: its slow part is the drift), its loss of resting tension, and white noise."""
    rng = np.random.default_rng(seed)
    t, out = _times(), {}
    folder.mkdir(parents=True, exist_ok=True)
    for kind, (settings, rest, slope, noise) in muscle.trials.items():
        f = native.run({**muscle.truth, "k_l": K_L, **settings}, t, rtol=1e-10)
        if kind in muscle.loss:
            f = f + muscle.loss[kind].curve(t, settings["train_start"] + muscle.truth["t_0"], float(f.max() - f[0]))
        f = f - f[0] + rest + noise * rng.standard_normal(len(t))
        if drift and not muscle.loss:
            f += slope * (t - settings["train_start"])
        path = folder / f"{muscle.name}_{kind}.csv"
        path.write_text("time,f\n" + "\n".join(f"{a:.4f},{b:.7g}" for a, b in zip(t, f)) + "\n")
        path.with_suffix(".json").write_text(json.dumps({**settings, "k_l": K_L, "pulse_width": 4e-4,
                                                         **(metadata or {})}))
        out[kind] = path
    return out
