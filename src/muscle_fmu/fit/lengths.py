"""Start values of the force-length extension (docs/model.md, section 6) from trials at an
imposed length: per trial its resting length, its passive force before the first stimulus
and its peak active force above that; then
- the active relation exp(-((x - x_opt)/fl_w)^2): a parabola through log(peak) against the
  length, shared by every train with one level per pulse count, gives the optimum and the
  width (where the peaks only rise, as on the ascending limb, the optimum is put just past
  the longest length and the width from the rise);
- the passive force f_pe exp(-(x - x_opt)/l_pe): a line through log(passive) against the
  length, weighted to the trials whose passive force stands out from zero.
- the series stiffness k_s0 from the quickest length change while the muscle is active (a
  quick release: the force falls by k_s times the step, before the CE can move); without
  one, on absolute lengths, from a series spring stretched 4 % of the muscle-tendon length
  at the largest force (relative lengths, a lever's position, say nothing of it);
- the viscosity's velocity term a_mc2 (eq. 13, c falls by e^{-a_mc2 |v|}) as the inverse of
  the moving trials' typical top speed, so that the term acts within the speeds recorded
  (the table's 1e-10 s/m, a switch-off, gave a fit whose bounds, x1e3 either way, never
  reach the 8-10 s/m the rat fits find).
choose() also says which part of the viscosity the trials can see: its floor a_mc3 f_ce
where the length moves while the muscle is active, its passive part c_0 only where the length
moves while it rests (else c_0 is held where its time constant is one sample interval;
docs/model.md, section 8).
Lengths enter as x = -L (the imposed-length port's sign: shortening positive).
"""
from __future__ import annotations

import math

import numpy as np

from muscle_fmu.fit.baseline import rest_level
from muscle_fmu.fit.responses import BURST_GAP, bursts
from muscle_fmu.fit.trials import Trial, first_stimulus, pulse_onsets

NAMES = ("fl_w", "x_opt", "f_pe", "l_pe", "k_s0", "a_mc2", "a_cl")
SERIES_STRAIN = 0.04      # the series spring's stretch at the largest force, without a quick release
STEP_WINDOW = 0.004       # s: a quick release's force drop is read over this


def per_trial(tr: Trial, settings: dict) -> tuple[float, float, float, int]:
    """(resting length L [m], passive force [N], active peak [N], pulse count) of one trial."""
    s = first_stimulus(tr, settings)
    before = (tr.time < s) & (tr.time >= s - 0.1)
    length = float(np.interp(s, tr.length[0], -tr.length[1]))
    passive, _ = rest_level(tr.time, tr.data["f"], s)
    return length, passive, float(tr.data["f"].max() - passive) if before.any() else 0.0, \
        len(pulse_onsets(tr, settings))


def _levels(lengths: np.ndarray) -> np.ndarray:
    """Each length's level: lengths within SEVERAL of the previous one share it (a moving
    trial's length at its first stimulus differs from its neighbours' by microns)."""
    order = np.argsort(lengths)
    level = np.zeros(len(lengths), dtype=int)
    for a, b in zip(order[:-1], order[1:]):
        level[b] = level[a] + (lengths[b] - lengths[a] > SEVERAL)
    return level


def _active(rows) -> tuple[float, float] | None:
    """(L_opt, width) of exp(-((L - L_opt)/width)^2) through the rows' active peaks, or None
    at fewer than two lengths. Every train counts: log(peak) = -((L - L_opt)/width)^2 + b_n,
    one level b_n per pulse count (a longer train is stronger at every length), so trains of
    different lengths at different lengths say what they can. (Read from the longest trains
    alone, as before, the start sat where they sat: GMe2's two 56-pulse quick releases at 38.5
    and 39.5 mm gave a width of 1.4 mm and an optimum at 39.6 mm where its fit finds 46 mm.)"""
    rows = [r for r in rows if r[2] > 0.0]
    raw = np.array([r[0] for r in rows])
    level = _levels(raw) if rows else np.zeros(0, dtype=int)
    if len(set(level)) < 2:
        return None
    lengths = (np.bincount(level, raw) / np.bincount(level))[level]     # a level's trials at its mean
    found = _parabola(rows, lengths)
    return found if found is not None else _monotone(rows, lengths, level)


def _parabola(rows, lengths: np.ndarray) -> tuple[float, float] | None:
    """The shared parabola of log(peak) with one intercept per pulse count; None where the
    trials do not determine its curvature, where it opens upwards, or where its vertex lies
    more than the lengths' span beyond them."""
    counts = sorted({r[3] for r in rows})
    mid, span = float(lengths.mean()), float(np.ptp(lengths))
    u = (lengths - mid) / span                       # scaled: the columns' sizes comparable
    groups = np.array([[float(r[3] == n) for n in counts] for r in rows])
    design = np.column_stack([u ** 2, u, groups])
    if np.linalg.matrix_rank(design) < design.shape[1]:
        return None
    coef, *_ = np.linalg.lstsq(design, np.log([r[2] for r in rows]), rcond=None)
    c2, c1 = coef[0] / span ** 2, coef[1] / span
    if c2 >= 0.0:
        return None
    opt = mid - c1 / (2.0 * c2)
    if not lengths.min() - span <= opt <= lengths.max() + span:
        return None
    return float(opt), float(math.sqrt(-1.0 / c2))


def _monotone(rows, lengths: np.ndarray, level: np.ndarray) -> tuple[float, float]:
    """Peaks that only rise (or fall) with the length, as on the ascending limb: the optimum
    just past the end they rise towards, the width from the strongest train at either end."""
    peaks = np.array([r[2] for r in rows])
    span = float(np.ptp(lengths))
    longest, shortest = level == level.max(), level == level.min()
    rising = peaks[longest].max() > peaks[shortest].max()
    near, far = (longest, shortest) if rising else (shortest, longest)
    opt = float(lengths.max() + 0.1 * span if rising else lengths.min() - 0.1 * span)
    drop = math.log(max(peaks[near].max() / max(peaks[far].max(), 1e-30), 1.0 + 1e-6))
    dist = (opt - lengths[far].mean()) ** 2 - (opt - lengths[near].mean()) ** 2
    return opt, float(math.sqrt(max(dist, 1e-12) / drop))


def quick_stiffness(tr: Trial) -> float | None:
    """|df/dL| across the trial's fastest length change while its force is above half its
    peak, over STEP_WINDOW; None where the length moves less than 0.5 mm there."""
    t, f = tr.time, tr.data["f"]
    L = np.interp(t, tr.length[0], -tr.length[1])
    active = f > 0.5 * f.max()
    if active.sum() < 10:
        return None
    speed = np.abs(np.gradient(L, t))
    k = int(np.argmax(np.where(active, speed, 0.0)))
    a, b = np.searchsorted(t, [t[k] - STEP_WINDOW / 2, t[k] + STEP_WINDOW / 2])
    b = min(b, len(t) - 1)
    dL, df = L[b] - L[a], f[b] - f[a]
    return abs(df / dL) if abs(dL) > 5e-4 else None


def starts(trials: list[Trial], params: dict, names: set[str]) -> dict[str, float]:
    """Start values of those of NAMES in `names`, from the imposed-length trials: the
    force-length from trials at two lengths or more, k_s0 from a quick change of length
    (or, on absolute lengths, a series strain); {} without imposed-length trials."""
    imposed = [tr for tr in trials if tr.length is not None]
    rows = [per_trial(tr, {**params, **tr.settings}) for tr in imposed]
    if not rows or not names & set(NAMES):
        return {}
    held = [r for r, tr in zip(rows, imposed) if steady(tr)]
    out = {**_force_length(rows, params["x_opt"], params["l_pe"], held, "x_opt" in names),
           **_series(trials, rows), **_speed(trials),
           **_threshold_length(rows)}
    return {n: v for n, v in out.items() if n in names}


def top_speed(tr: Trial) -> float:
    """The largest speed [m/s] between the trial's length knots."""
    t, x = tr.length
    return float(np.max(np.abs(np.diff(x) / np.diff(t)))) if len(t) > 1 else 0.0


def _speed(trials: list[Trial]) -> dict[str, float]:
    """a_mc2 = 1 / (the median top speed of the moving trials): GMe1 8.0 s/m (its fit 9.7)."""
    speeds = [top_speed(tr) for tr in trials if not steady(tr)]
    typical = float(np.median(speeds)) if speeds else 0.0
    return {"a_mc2": 1.0 / typical} if typical > 0.0 else {}


def steady(tr: Trial) -> bool:
    """A trial whose length stays within MOVING (isometric, or a quick release's give): its
    peak is the force at its length. A moving one's (a ramp, a stretch-shortening cycle) is not."""
    return tr.length is None or float(np.ptp(tr.length[1])) <= MOVING


def _force_length(rows, x_opt: float, l_pe: float, held=None, moves_optimum: bool = True) -> dict[str, float]:
    """The active relation from the trains at several lengths, among the trials held at
    their length (`held`, where there are any: a stretch-shortening cycle's long bursts at one
    length would otherwise be all it reads); the passive force from the resting forces (at one
    length only: its level there, rising over the table's l_pe). f_pe is the passive force at
    the optimum the model will use: the one found where x_opt is fitted (`moves_optimum`), else
    the given x_opt (workloopR's fit of f_pe and l_pe alone)."""
    found = _active(held or rows)
    out = {}
    if found is not None:
        l_opt, width = found
        out = {"x_opt": -l_opt, "fl_w": width}
        x_opt = -l_opt if moves_optimum else x_opt
    lengths, passive = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
    use = passive > 0.05 * passive.max()
    if len(np.unique(lengths[use])) >= 2 and passive.max() > 0.0:
        slope, icpt = np.polyfit(lengths[use], np.log(passive[use]), 1)
        if slope > 0.0:
            out["l_pe"] = float(1.0 / slope)
            out["f_pe"] = float(math.exp(icpt - slope * x_opt))       # at L = -x_opt
            return out
    if passive.max() > 0.0:
        k = int(np.argmax(lengths))
        out["f_pe"] = float(passive[k] * math.exp((-lengths[k] - x_opt) / l_pe))
    return out


def _threshold_length(rows) -> dict[str, float]:
    """a_cl (where fitted): the calcium threshold e-fold across the trials' resting lengths,
    a longer muscle the more sensitive (GMe1's fit: 421 1/m over its 6 mm, from this start
    167; from the table's 10 the search did not move it: docs/identification.md)."""
    span = float(np.ptp([r[0] for r in rows]))
    return {"a_cl": 1.0 / span} if span > SEVERAL else {}


def _series(trials: list[Trial], rows) -> dict[str, float]:
    """k_s0 from the quick changes of length; without one, on absolute lengths (all of them
    longer than ABSOLUTE times their spread), from SERIES_STRAIN at the largest force."""
    quick = [k for tr in trials if tr.length is not None and (k := quick_stiffness(tr)) is not None]
    if quick:
        return {"k_s0": float(np.median(quick))}
    lengths = np.array([r[0] for r in rows])
    if lengths.min() > ABSOLUTE * max(float(np.ptp(lengths)), 1e-6):
        return {"k_s0": max(r[1] + r[2] for r in rows) / (SERIES_STRAIN * float(lengths.max()))}
    return {}


SEVERAL = 5e-4      # m: resting lengths this far apart are different lengths
ABSOLUTE = 1.0      # resting lengths all longer than this times their spread are a muscle's, not a lever's
                    # position about its zero (workloopR's: -3.0 to +0.6 mm). It was 10: the rats' isometric
                    # trials (40.5-46.5 mm, 6.8x) fell outside, k_s0 started at the table's 6.15e6 N/m, and a
                    # fit of them alone collapsed (GMe2: f_max 0.027 N, every R2 below 0.04, a screen and four
                    # searches too). 1 takes in a force-length study over 0.7-1.3 L_opt (1.17x)
MOVING = 1e-3       # m: a trial whose length moves this much has a moving length (chosen on GMe1: its step-ramps
                    # move 1.72-12.5 mm, its quick releases and isometric trials 0.18-0.53 mm, the servo's give;
                    # GMe2, held out: 1.87-14.4 against 0.21-0.62 mm)
PASSIVE_SIGNIFICANT = 5.0   # noise levels the resting force must change by across the lengths


REST_AFTER = 0.1    # s after a burst's last pulse before the muscle counts as resting (calcium's
                    # 1/k_rec is 18-22 ms on the rats: five of them)
END_GUARD = 0.05    # s: a servo's return in a record's last samples is seen by no force sample
                    # (GMe1's quick releases end with 0.2-0.4 mm in their last 5 ms)

def rest_windows(tr: Trial, settings: dict) -> list[tuple[float, float]]:
    """The intervals where the muscle rests: before the first pulse, from REST_AFTER after a
    burst's last pulse to the next burst, and to END_GUARD before the record's end (bursts:
    pulses closer than BURST_GAP); the whole record without pulses."""
    trains = bursts(pulse_onsets(tr, settings))
    if not trains:
        return [(float(tr.time[0]), float(tr.time[-1]))]
    windows = [(float(tr.time[0]), trains[0][0])] \
        + [(last[-1] + REST_AFTER, nxt[0]) for last, nxt in zip(trains, trains[1:])] \
        + [(trains[-1][-1] + REST_AFTER, float(tr.time[-1]) - END_GUARD)]
    return [(a, b) for a, b in windows if b > a]


def rest_motion(tr: Trial, settings: dict) -> float:
    """The largest change of length [m] within one of the trial's rest_windows (0 without a
    length)."""
    if tr.length is None:
        return 0.0
    t, x = tr.length
    largest = 0.0
    for a, b in rest_windows(tr, settings):
        inside = x[(t > a) & (t < b)]
        ends = np.interp([a, b], t, x)
        largest = max(largest, float(np.ptp(np.concatenate([inside, ends]))))
    return largest


def choose(trials: list[Trial], params: dict) -> tuple[list[str], list[str], list[str]]:
    """What the imposed-length trials determine beyond identify's default set, what of that
    set they cannot see (held), and notes of what was chosen and what is held,
    and why: force-length (fl_w, x_opt) from trials at several resting lengths; the passive
    force (f_pe, l_pe) where the resting force changes with the length by more than
    PASSIVE_SIGNIFICANT noise levels; the viscosity's velocity term a_mc2 and its floor a_mc3
    from a length that moves while the muscle is active; its passive part c_0 only from one
    that moves while it rests (MOVING, rest_motion), else c_0 held (returned second)."""
    from muscle_fmu.fit.baseline import trial_noise
    imposed = [tr for tr in trials if tr.length is not None]
    if not imposed:
        return [], [], []
    rows = [per_trial(tr, {**params, **tr.settings}) for tr in imposed]
    lengths = np.array([r[0] for r in rows])
    passive = np.array([r[1] for r in rows])
    noise = max(trial_noise(tr.data["f"]) for tr in imposed)
    distinct = np.unique(np.round(lengths / SEVERAL))
    moving = [tr.name for tr in imposed if not steady(tr)]
    names, notes = [], []
    if len(distinct) >= 2:
        names += ["fl_w", "x_opt"]
        notes.append(f"chosen: force-length (fl_w, x_opt): {len(imposed)} trials at {len(distinct)} resting lengths "
                     f"({lengths.min() * 1e3:.4g}-{lengths.max() * 1e3:.4g} mm)")
        notes.append("held: length-dependent activation (Ca_th, a_cl): on the rats it fits isometric and quick-"
                     "release trials 27-37 % better and predicts their stretch-shortening cycles worse; with "
                     "cycles and the force depression in the fit it fits quick releases at 2.5-2.8 % and "
                     "predicts the other cycles 0.13-0.18 points worse (docs/identification.md); add "
                     "Ca_th,a_cl to --fit for the better fit of these trials")
        change = float(np.ptp(passive))
        if change > PASSIVE_SIGNIFICANT * noise:
            names += ["f_pe", "l_pe"]
            notes.append(f"chosen: the passive force (f_pe, l_pe): the resting force changes by {change:.3g} N across "
                         f"the lengths ({change / noise:.0f} noise levels)")
        else:
            notes.append(f"held: the passive force (f_pe, l_pe): the resting force changes by {change:.3g} N across "
                         f"the lengths, within {PASSIVE_SIGNIFICANT:g} noise levels")
    else:
        notes.append("held: force-length and the passive force (fl_w, x_opt, f_pe, l_pe): every trial starts at one "
                     "resting length; trials at several lengths determine them")
    more, held, said = _viscosity(imposed, moving, params)
    return names + more, held, notes + said


def _viscosity(imposed: list[Trial], moving: list[str], params: dict) -> tuple[list[str], list[str], list[str]]:
    """Eq. (13)'s parts the trials show: a_mc2 and a_mc3 where the length moves, c_0 where it
    moves while the muscle rests (else held); (fitted, held, notes)."""
    resting = [tr.name for tr in imposed if rest_motion(tr, {**params, **tr.settings}) > MOVING]
    what = f"more than {MOVING * 1e3:g} mm"
    notes = [f"chosen: the viscosity's velocity term a_mc2 and its floor a_mc3 (with k_s0, a_mc1): {len(moving)} "
             f"trial(s) move the length by {what}" if moving else
             f"held: the viscosity's velocity term a_mc2 and its floor a_mc3: no trial moves the length by {what} "
             "(a ramp of shortening or stretch determines them)"]
    notes.append(f"chosen: the passive viscosity c_0: {len(resting)} trial(s) move the length by {what} while the "
                 "muscle rests" if resting else
                 f"held: the passive viscosity c_0 at the sampling's resolution: no trial moves the length by {what} "
                 f"while the muscle rests (from {REST_AFTER:g} s after a burst); a passive stretch determines it. "
                 "Fitted from these trials it stands in for the active muscle's and drags every predicted passive "
                 "stretch (docs/identification.md)")
    return (["a_mc2", "a_mc3"] if moving else []), ([] if resting else ["c_0"]), notes
