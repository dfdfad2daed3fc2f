"""Start values from the scales the recordings reveal, so that a fit starts near the muscle
it is given, whatever its size or units, instead of at the table's 0.7 N muscle.

- The twitch (a trial with one pulse; without one, the shortest train of at most 4 pulses,
  beside the longest train at its imposed length) is fitted with the shape of the model's linear
  regime on a stiff load: calcium released at once and recovered at rate k_rec, the
  force following through the mechanics' time constant tau = c / k_eff, so
  f = b + A (exp(-k_rec s) - exp(-s / tau)), s = t - onset (and a drifting baseline).
  That gives the viscosity c_0 = tau k_eff and the recovery alpha = exp(-k_rec).
- a_mc1 keeps the paper's proportion: the viscosity doubles at f_max (a_mc1 f_max = c_0); at
  an imposed length the time constant is the active muscle's (c_0 a tenth, PASSIVE_SHARE).
- a_c2 and f_max: the model is run on a grid of a_c2 and the one whose twitch/tetanus
  ratio is nearest the data's is kept; f_max then scales the tetanus to the recorded rise.
  Without both kinds of trial, f_max is 1.1 x the largest rise and a_c2 stays. A ratio far
  below what any a_c2 gives means one pulse's calcium is just above the threshold: with
  Ca_th fitted, a grid of Ca_th up to one pulse's calcium is scanned too; without, a note
  says to fit it (and where the nearest is the grid's saturated end, a_c2 starts at its
  linear end instead: the first grid point the model runs).
Only names that are fitted and not fixed by --set are moved. Every estimate is checked
against the table's range and dropped (the table's value kept) where it falls outside.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from muscle_fmu import parallel
from muscle_fmu.fit.baseline import rest_level
from muscle_fmu.fit.lengths import SEVERAL, steady
from muscle_fmu.fit.problem import Problem
from muscle_fmu.fit.trials import Trial, first_stimulus, pulse_onsets, stimulation
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.variables import BY_NAME

A_C2_GRID = np.geomspace(1e-3, 1e2, 26)    # L/mol: the ratio's scan
TWITCH_WINDOW = 0.6                        # s after the stimulus that the twitch shape is fitted over
RATIO_MISS = 1.5                           # the nearest ratio this far above the data's: move Ca_th too


def twitch_shape(t: np.ndarray, f: np.ndarray, t_stim: float, pulses=(0.0,)) -> tuple[float, float, float] | None:
    """(k_rec, tau, onset) of f = b + d (t - t_stim) + A (exp(-k_rec s) - exp(-s/tau)),
    s = t - onset, fitted to a twitch (d: a drifting baseline); a short train (pulses: its
    onsets after the first) as the sum of its pulses' twitches, the linear regime's
    superposition. Where that shape does not fit, the raw features: tau a third of the time
    to peak, 1/k_rec the time from the peak to 1/e of it. None without a rise above the noise."""
    b, noise = rest_level(t, f, t_stim)
    w = (t >= t_stim - 0.02) & (t <= t_stim + TWITCH_WINDOW)
    tw, fw = t[w], f[w] - b
    k = int(np.argmax(fw))
    rise = fw[k]
    if not rise > 5.0 * noise or k < 2:
        return None
    t_peak = max(tw[k] - t_stim, 1e-3)
    after = np.nonzero((tw > tw[k]) & (fw < rise / math.e))[0]
    decay = max((tw[after[0]] - tw[k]) if len(after) else TWITCH_WINDOW / 2, 1e-3)
    raw = (1.0 / decay, t_peak / 3.0, t_stim)

    def shape(x):
        k_rec, tau, onset, amp, drift = math.exp(x[0]), math.exp(x[1]), x[2], x[3], x[4]
        out = drift * (tw - t_stim)
        for lag in pulses:
            s = np.clip(tw - onset - lag, 0.0, None)
            out = out + amp * (np.exp(-k_rec * s) - np.exp(-s / tau))
        return out

    slope = rise / TWITCH_WINDOW
    x0 = [math.log(raw[0]), math.log(raw[1]), t_stim, 2.0 * rise, 0.0]
    lo = [math.log(0.1), math.log(1e-5), t_stim - 0.01, 0.0, -slope]
    hi = [math.log(1e4), math.log(1.0), tw[k], 1e3 * rise, slope]
    try:
        sol = least_squares(lambda x: shape(x) - fw, np.clip(x0, lo, hi), bounds=(lo, hi), x_scale="jac")
    except ValueError:
        return raw
    k_rec, tau = math.exp(sol.x[0]), math.exp(sol.x[1])
    if k_rec * tau > 1.0:             # the two rates are interchangeable in the shape: the slower decays
        k_rec, tau = 1.0 / tau, 1.0 / k_rec
    unexplained = float(np.sum(sol.fun ** 2)) / float(np.sum((fw - fw.mean()) ** 2))
    within_noise = math.sqrt(float(np.mean(sol.fun ** 2))) < 2.0 * noise
    return (k_rec, tau, float(sol.x[2])) if unexplained < 0.2 or within_noise else raw


def k_eff(p: dict, imposed: bool = False) -> float:
    """The stiffness the contractile element works against at rest: series and load springs
    (at an imposed length the series spring alone)."""
    spring = p["k_s0"] if imposed else p["k_l"] * p["k_s0"] / (p["k_l"] + p["k_s0"])
    return spring + p["k_p0"]


# At an imposed length the mechanics' time constant is mostly the active muscle's: the passive
# viscosity c_0 starts at a tenth of it, a_mc1 f_max at the rest. A passive muscle stretched at
# v resists by c_0 v: the rat's 0.1-0.3 N at 30 mm/s allows c_0 of a few N.s/m, where all of
# the rise's tau in c_0 (60 N.s/m) pulled 2 N on every passive stretch of a predicted cycle.
PASSIVE_SHARE = 0.1
TAU_MECH_START = 0.01   # s: the mechanics' time constant c_0 / k_eff to start from without a twitch
# The active viscosity's velocity-independent floor a_mc3 f_ce (docs/model.md, section 8) starts
# at this share of a_mc1 f_ce: where eq. (13)'s exponential has fallen by e^-2.3 (GMe1 fits 0.25)
FLOOR_SHARE = 0.1


def c_0_floor(trials: list[Trial], params: dict, dt: float) -> float:
    """The smallest viscosity worth fitting: a mechanical time constant c_0 / k_eff of half the
    data's sampling interval (the fit's resampled one, at least dt), against the stiffest
    trial's springs. Faster mechanics look the same in the data, and an explicit integrator
    pays for them: at c_0 / k_eff = 23 us a 3 s tetanus ran 24 ms instead of 3."""
    step = max(max(float(np.median(np.diff(tr.time))), dt) for tr in trials)
    return 0.5 * step * max(k_eff({**params, **tr.settings}, tr.length is not None) for tr in trials)


def c_0_at_rest(trials: list[Trial], params: dict, dt: float) -> float:
    """The passive viscosity held where no trial moves the resting muscle (lengths.choose): a
    mechanical time constant c_0 / k_eff of one sample interval, twice c_0_floor. Measured on
    the rats (docs/identification.md): half a sample predicted the cycles 0.04-0.06 points
    better and took 61-64 s against 34-54 s (the explicit integrator's steps at rest)."""
    return 2.0 * c_0_floor(trials, params, dt)


def _in_range(name: str, value: float) -> bool:
    return math.isfinite(value) and BY_NAME[name].in_range(value)


def _rises(problem: Problem, params: dict) -> list[float]:
    problem.params = params
    return [float(m.max() - m[0]) for m in problem.predict([])]


def from_data(trials: list[Trial], params: dict, library: bytes, dt: float, names: set[str]
              ) -> tuple[dict[str, float], list[str]]:
    """Start values for `names` (fitted, not --set) from the trials, the others left out; and
    notes on what the data suggest fitting too."""
    out: dict[str, float] = {}
    notes: list[str] = []
    probe = Problem(trials, dict(params), [], library, dt)
    stims = [first_stimulus(tr, {**params, **tr.settings}) for tr in trials]
    counts = [len(pulse_onsets(tr, {**params, **tr.settings})) for tr in trials]
    rises = []
    for (t, f), s in zip(probe.data, stims):
        b, _ = rest_level(t, f, s)
        rises.append(float(f.max() - b))
    twitches = [k for k, n in enumerate(counts) if n == 1]
    tetani = [k for k, n in enumerate(counts) if n > 1]
    if not twitches:
        twitches, tetani = _short_train_pair(trials, counts, stims)
    shape = None
    imposed = any(tr.length is not None for tr in trials)
    if twitches:
        k = twitches[0]
        onsets = pulse_onsets(trials[k], {**params, **trials[k].settings})
        shape = twitch_shape(*probe.data[k], stims[k], [o - onsets[0] for o in onsets] or [0.0])
    if shape is not None:
        k_rec, tau, _ = shape
        tw = trials[twitches[0]]
        # at an imposed length the series spring alone is stiff, the force follows the
        # activation, not the mechanics: the shape's tau is the calcium's, so the mechanics
        # start from TAU_MECH_START (on the synthetic rat, c_0 50 -> 6.3 for a truth of 5)
        tau_mech = TAU_MECH_START if tw.length is not None else tau
        c_total = tau_mech * k_eff({**params, **tw.settings}, tw.length is not None)
        share = PASSIVE_SHARE if tw.length is not None else 1.0
        guesses = {"c_0": share * c_total, "alpha": math.exp(-k_rec)}
        out.update({n: v for n, v in guesses.items() if n in names and _in_range(n, v)})
    else:      # no twitch to time the mechanics: a typical 10 ms on the trials' springs
        c_total = TAU_MECH_START * max(k_eff({**params, **tr.settings}, tr.length is not None) for tr in trials)
        guess = c_total * (PASSIVE_SHARE if imposed else 1.0)
        if "c_0" in names and _in_range("c_0", guess):
            out["c_0"] = guess
    f_max_guess = 1.1 * max(rises)
    if "f_max" in names and _in_range("f_max", f_max_guess):
        out["f_max"] = f_max_guess
    if twitches and tetani and {"a_c2", "f_max"} <= names:
        # the scan runs the pair alone: on the rat's 37 trials the whole set took 5.6 s of 6.5
        tw, te = twitches[0], tetani[0]
        pair = Problem([trials[tw], trials[te]], dict(params), [], library, dt)
        out.update(_ratio_scan(pair, {**params, **out}, 0, 1, [rises[tw], rises[te]], names, notes))
    if "a_mc1" in names:
        c_0 = out.get("c_0", params["c_0"])
        if imposed:   # the active share of the time constant (of c_total where c_0 is held)
            active = (1.0 - PASSIVE_SHARE) * c_total if "c_0" not in names else \
                c_0 * (1.0 - PASSIVE_SHARE) / PASSIVE_SHARE
        else:
            active = c_0
        out["a_mc1"] = active / out.get("f_max", params["f_max"])
    if "a_mc3" in names:   # the active viscosity's floor starts at a tenth of a_mc1
        out["a_mc3"] = FLOOR_SHARE * out.get("a_mc1", params["a_mc1"])
    return out, notes


SHORT_TRAIN = 4     # pulses: without a twitch, a train this short stands in for one


def _short_train_pair(trials: list[Trial], counts: list[int], stims: list[float]) -> tuple[list[int], list[int]]:
    """Without a single-pulse trial, the shortest train (of at most SHORT_TRAIN pulses) as the
    twitch and the longest train at its length as the tetanus, where lengths are imposed (the
    rat's 4 and 36 pulses at 40.5 mm: their ratio sets a_c2 as a twitch's would)."""
    trains = [k for k, n in enumerate(counts) if n > 1]
    if not trains:
        return [], []
    # the tetanus among the trials held at their length where there are any: a moving length's
    # force (a stretch-shortening cycle's bursts) is not the ratio a_c2 sets
    held = [k for k in trains if steady(trials[k])] or trains
    fewest = min(counts[k] for k in trains)
    if fewest == max(counts[k] for k in held) or fewest > SHORT_TRAIN:
        return [], trains

    def rest_length(k):
        tr = trials[k]
        return float(np.interp(stims[k], tr.length[0], tr.length[1])) if tr.length is not None else 0.0
    # at one length (within SEVERAL) before any other: GMe1's 46 pulses at 39.5 mm beside its
    # 4 at 40.5 mm, on the steep limb, read as a ratio of 0.68 where the same length gives 0.50,
    # and started a_c2 in the saturation (39.8 L/mol) where the fits end near the linear regime;
    # then the longest train, then the longest muscle (x_in = -L smallest)
    pairs = [(abs(rest_length(a) - rest_length(b)) > SEVERAL, -counts[b], rest_length(a), a, b)
             for a in trains if counts[a] == fewest for b in held if counts[b] > fewest]
    *_, short, long = min(pairs)
    return [short], [long] + [k for k in trains if k not in (short, long)]


def _ratios(probe: Problem, params: dict, name: str, grid, twitch: int, tetanus: int) -> np.ndarray:
    """The model's twitch/tetanus ratio of rises at each grid value of `name` (nan where the
    model refuses the value or a trial does not rise)."""
    out = []
    for value in grid:
        try:
            r = _rises(probe, {**params, name: float(value)})
        except ModelError:
            out.append(math.nan)
            continue
        out.append(r[twitch] / r[tetanus] if r[tetanus] > 0.0 and r[twitch] > 0.0 else math.nan)
    return np.array(out)


def _nearest(ratios: np.ndarray, want: float) -> int | None:
    """The index of the ratio nearest `want` (in log); None where fewer than two ran."""
    if np.isfinite(ratios).sum() < 2:
        return None
    return int(np.nanargmin(np.abs(np.log(ratios / want))))


def _ratio_scan(probe: Problem, params: dict, twitch: int, tetanus: int, rises: list[float],
                names: set[str], notes: list[str]) -> dict:
    """a_c2 (the grid point) whose twitch/tetanus ratio is nearest the data's, and f_max that
    scales the model's tetanus to its recorded rise. A ratio below what any a_c2 gives (one
    pulse's calcium only just above the threshold) moves the threshold Ca_th instead, where
    it is fitted: a grid up to the calcium of one pulse."""
    want = rises[twitch] / rises[tetanus]
    ratios = _ratios(probe, params, "a_c2", A_C2_GRID, twitch, tetanus)
    k = _nearest(ratios, want)
    if k is None:
        return {}
    nearest, ran = ratios[k], np.nonzero(np.isfinite(ratios))[0]
    missed = nearest > RATIO_MISS * want
    if missed and k == ran[-1]:
        # nearest at the saturated end says only that saturation pulls the ratio towards 1,
        # not that the data ask for it: start in the linear regime, where a_c2 has a gradient
        # (saturated, 1 - e^{-a_c2 d} is 1 and the search cannot leave it). Started at the
        # saturated end's 39.8 L/mol, GMe1's cycles fit ended in a valley 35 % above the one
        # it reaches from the linear regime (docs/identification.md)
        k = ran[0]
    out = {"a_c2": float(A_C2_GRID[k])}
    if missed and "Ca_th" not in names:
        notes.append(f"the twitch/tetanus ratio {want:.3g} is below what a_c2 alone gives ({nearest:.3g}): "
                     "one pulse's calcium is near the threshold; fit Ca_th too (--fit auto,Ca_th)")
    if missed and "Ca_th" in names:
        one_pulse = _calcium_peak(probe, {**params, **out}, twitch)
        grid = params["Ca_th"] + (one_pulse - params["Ca_th"]) * (1.0 - np.geomspace(1.0, 1e-3, 16))
        moved = _ratios(probe, {**params, **out}, "Ca_th", grid, twitch, tetanus)
        j = _nearest(moved, want)
        if j is not None and abs(math.log(moved[j] / want)) < abs(math.log(ratios[k] / want)):
            out["Ca_th"] = float(grid[j])
    model = _rises(probe, {**params, **out})[tetanus]
    if model > 0.0:
        out["f_max"] = params["f_max"] * rises[tetanus] / model
    return out


def _calcium_peak(probe: Problem, params: dict, k: int) -> float:
    """The largest calcium of trial k under `params` (for a twitch: one pulse's calcium)."""
    tr, (t, _) = probe.trials[k], probe.data[k]
    settings, steps = stimulation(tr, {**params, **tr.settings})
    return float(np.max(parallel.native_for(probe.library).run(settings, t, steps, outputs=("Ca",), length=tr.length)))
