"""Each trial's baseline: the force the model does not make (docs/identification.md, "The
baseline").

An isolated muscle loses part of its resting tension when it contracts (stable cross-bridges
that a contraction detaches: thixotropy, the short-range elastic component) and regains it
over minutes. The baseline is therefore

    b(t) = o + D (1 - exp(-(s - t_0) / tau)) H(s - t_0) + d s,   s = t - t_stim (the first stimulus)

where the step begins with the contraction, the dead time t_0 after the first stimulus (the
contraction, not the voltage, detaches the cross-bridges; starting it at the stimulus biased
f_max by up to 5 standard errors on the synthetic population), in four forms: "rest" (o
alone), "drift" (o + d s), "step" (o + the first-order change D, tau) and "step+drift" (all
three). Every form holds the baseline to what the data show, so it can
never absorb a contraction:
- rest, drift: the offset within `margin` (3 noise levels) of the pre-stimulus mean of the
  residual, as before;
- step, step+drift: the baseline equals the pre-stimulus mean of the residual before the
  stimulus and the record's own relaxed tail (measured once from the data, less the model's
  rest) over its tail, and is monotonic in between (D and d of the sign of the change), so
  its values lie between the resting tension and the relaxed level; tau is the best of a
  log grid over TAU_BOUNDS refined by a parabola (or held, in predict). A record whose end
  shows no relaxed tail has no step form, and says why.
`choose` is --baseline auto: per trial the simplest form that the next does not beat
significantly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from muscle_fmu.fit.significance import CHI2   # a form's extra terms must beat these

FORMS = ("rest", "drift", "step", "step+drift")
CHOICES = FORMS + ("auto",)
STEPPED = ("step", "step+drift")
OFFSET_SIGMAS = 3.0      # noise levels an offset may move away from the resting tension
MIN_REST_SAMPLES = 4     # fewer samples before the stimulus: no resting tension to hold to
TAU_BOUNDS = (0.02, 3.0)  # s, the step's time constant (frog: 0.1-0.5 s, issue 24)
TAU_GRID = 48            # log-spaced values of tau scanned (a factor 1.11 apart)
RELAX_MIN = 0.2          # s after the last pulse (+ t_0) before a tail may count as relaxed
TAIL_MAX = 0.3           # s, the longest tail window
TAIL_MIN = 0.05          # s, the shortest
TAIL_CHANGE = 0.1        # the force may change across the tail by this much of the contraction
TAIL_NEAR = 0.6          # ... and lie this near the resting tension (of the contraction)
SUPPORT = 0.99           # ... and lower the trial's squared error below this fraction
DRIFT_SIGMAS = 3.0       # standard errors of the pre-stimulus slope that make it a drift (pre_drift)


@dataclass
class Baseline:
    """f = model + offset + step (1 - exp(-(s - delay)/tau)) + drift s, s = t - t_stim, the step
    from s = delay (the contraction's onset) on."""
    offset: float
    drift: float = 0.0
    step: float = 0.0
    tau: float = 0.0
    form: str = "rest"
    delay: float = 0.0

    def curve(self, t: np.ndarray, t_stim: float) -> np.ndarray:
        s = t - t_stim
        out = self.offset + self.drift * s
        if self.step != 0.0:
            out = out - self.step * np.expm1(-np.clip(s - self.delay, 0.0, None) / self.tau)
        return out


def trial_noise(f: np.ndarray) -> float:
    """The force noise of one trial, from the spread of successive differences (robust for
    smooth signals: MAD / 0.6745 / sqrt 2)."""
    d = np.diff(f)
    return float(np.median(np.abs(d - np.median(d)))) / 0.6745 / math.sqrt(2.0)


def rest_level(t: np.ndarray, f: np.ndarray, t_stim: float) -> tuple[float, float]:
    """The resting tension before the first stimulus and the noise of one sample."""
    pre = f[t < t_stim]
    if len(pre) < MIN_REST_SAMPLES:
        return float(f[0]), trial_noise(f)
    return float(pre.mean()), trial_noise(pre)


def solve_baseline(t: np.ndarray, r: np.ndarray, t_stim: float, margin: float, drift: bool) -> Baseline:
    """The rest or drift baseline that best explains r = data - model, its offset held within
    `margin` of the pre-stimulus mean of r (the least squares optimum of a convex quadratic
    on an interval is the clipped free optimum)."""
    pre = t < t_stim
    held = int(pre.sum()) >= MIN_REST_SAMPLES
    s = t - t_stim
    if not drift:
        o = float(r.mean())
        return Baseline(float(np.clip(o, r[pre].mean() - margin, r[pre].mean() + margin)) if held else o)
    (o, d), *_ = np.linalg.lstsq(np.column_stack([np.ones_like(s), s]), r, rcond=None)
    if held:
        c = float(np.mean(r[pre] - d * s[pre]))
        if abs(o - c) > margin:
            o = float(np.clip(o, c - margin, c + margin))
            d = float(np.dot(s, r - o) / np.dot(s, s))
    return Baseline(float(o), float(d), form="drift")


@dataclass
class Tail:
    """The record's relaxed tail: its samples and the mean force there, or why there is none."""
    mask: np.ndarray | None
    level: float = math.nan
    note: str = ""


def pre_drift(t: np.ndarray, f: np.ndarray, t_stim: float) -> np.ndarray:
    """The drift the force shows before the first stimulus, as a line through the whole record
    (zero mean over the pre-stimulus samples); zero unless its slope exceeds DRIFT_SIGMAS
    standard errors (a preparation that drifts on its own)."""
    pre = t < t_stim
    if pre.sum() < MIN_REST_SAMPLES or np.ptp(t[pre]) <= 0.0:
        return np.zeros_like(f)
    tp = t[pre] - t[pre].mean()
    slope = float(tp @ (f[pre] - f[pre].mean()) / (tp @ tp))
    if not abs(slope) > DRIFT_SIGMAS * trial_noise(f[pre]) / math.sqrt(float(tp @ tp)):
        return np.zeros_like(f)
    return slope * (t - t[pre].mean())


def relaxed_tail(t: np.ndarray, f: np.ndarray, t_stim: float, t_relax: float) -> Tail:
    """The last TAIL_MAX s of the record (from t_relax on, at least TAIL_MIN s) if the force
    there has relaxed: less the drift the force shows before the stimulus (pre_drift), it
    changes across the window by less than TAIL_CHANGE of the contraction, and lies nearer
    the resting tension than TAIL_NEAR of it. The level is the data's own mean there."""
    start = max(t_relax, float(t[-1]) - TAIL_MAX)
    if float(t[-1]) - start < TAIL_MIN:
        return Tail(None, note=f"the record ends {float(t[-1]) - t_relax + RELAX_MIN:.3g} s after the last "
                               f"stimulus reaches the muscle; a relaxed tail needs {RELAX_MIN + TAIL_MIN:g} s")
    mask = t >= start
    level = float(f[mask].mean())          # the data's own, which the step is pinned to
    f = f - pre_drift(t, f, t_stim)
    rest, _ = rest_level(t, f, t_stim)
    contraction = float(np.max(np.abs(f[t >= t_stim] - rest)))
    slope = float(np.polyfit(t[mask] - start, f[mask], 1)[0])
    change = abs(slope) * float(t[-1] - start)
    away = abs(float(f[mask].mean()) - rest)
    if change > TAIL_CHANGE * contraction:
        return Tail(None, note=f"the force still changes by {100 * change / contraction:.0f} % of its "
                               f"contraction over the record's last {float(t[-1]) - start:.2g} s: no relaxed tail")
    if away > TAIL_NEAR * contraction:
        return Tail(None, note=f"the record ends {100 * away / contraction:.0f} % of its "
                               "contraction away from its resting tension: it ends before the muscle relaxes")
    return Tail(mask, level)


class Spec:
    """One trial's baseline problem: its times, first stimulus, the offset's margin, the
    relaxed tail, the step's delay after the stimulus (the dead time t_0), and the scan's
    precomputed sums over the tau grid."""

    def __init__(self, t: np.ndarray, f: np.ndarray, t_stim: float, t_relax: float, margin: float,
                 delay: float = 0.0):
        self.t, self.f, self.t_stim, self.t_relax, self.margin = t, f, t_stim, t_relax, margin
        self.delay = delay
        self.pre = t < t_stim
        self.held = int(self.pre.sum()) >= MIN_REST_SAMPLES
        self.tail = relaxed_tail(t, f, t_stim, t_relax) if self.held else \
            Tail(None, note="fewer than 4 samples before the first stimulus: no resting tension to step from")
        self._grid = None      # _base's tables
        self._at = None        # (delay, _sums at it)

    @property
    def stepped(self) -> bool:
        """Whether the step forms are open to this trial (a rest and a relaxed tail)."""
        return self.tail.mask is not None

    def follow(self, delay: float) -> None:
        """Start the step `delay` after the first stimulus (the dead time t_0 of the parameters
        at hand, which a fit may move)."""
        self.delay = delay

    def forms(self) -> tuple[str, ...]:
        return FORMS if self.stepped else ("rest", "drift")

    def solve(self, r: np.ndarray, m: np.ndarray, form: str, tau: float | None = None) -> Baseline:
        """The baseline of `form` for r = data - model (m: the model's force), tau scanned
        unless given."""
        if form in ("rest", "drift"):
            return solve_baseline(self.t, r, self.t_stim, self.margin, form == "drift")
        if not self.stepped:
            raise ValueError(f"no step baseline without a relaxed tail ({self.tail.note})")
        pre_level = float(r[self.pre].mean())
        tail_level = self.tail.level - float(m[self.pre].mean())   # the data's relaxed level, less the model's rest
        drift = form == "step+drift"
        if tau is None:
            tau = self._scan(r, pre_level, tail_level, drift)
        return self._exact(r, pre_level, tail_level, drift, tau)

    def _base(self):
        """What does not depend on the delay: s = t - t_stim, E = exp(-max(s, 0)/tau) per grid
        tau (n x K), the suffix sums of E, E*E, s*E and s (a step from sample i on covers a
        suffix), E's mean over the tail; the sums of s, s*s and its pre and tail means."""
        if self._grid is None:
            s = self.t - self.t_stim
            taus = np.geomspace(*TAU_BOUNDS, TAU_GRID)
            E = np.exp(-np.clip(s, 0.0, None)[:, None] / taus[None, :])
            tail = self.tail.mask
            self._grid = dict(taus=taus, E=E, SE=_suffix(E), SE2=_suffix(E * E), SsE=_suffix(s[:, None] * E),
                              Ss=_suffix(s), tail_first=int(np.argmax(tail)), tailE=E[tail].mean(axis=0), s=s,
                              ss=float(s @ s), sum_s=float(s.sum()), sp=float(s[self.pre].mean()),
                              st=float(s[tail].mean()))
        return self._grid

    def _sums(self):
        """Per grid tau at the current delay: with g = 1 - exp(-(s - delay)/tau) after the
        delay (= 1 - c E, c = exp(delay/tau)) and 0 before, the first sample i0 it covers, c,
        g's mean over the tail and its sums g, g*g, g*s; O(K) from _base's suffix sums."""
        g = self._base()
        if self._at is None or self._at[0] != self.delay:
            i0 = int(np.searchsorted(g["s"], self.delay, side="right"))
            c = np.exp(self.delay / g["taus"])
            n = len(self.t) - i0
            if g["tail_first"] >= i0:
                gt = 1.0 - c * g["tailE"]
            else:                        # a tail that starts before the step does (a short record)
                cover = (np.arange(len(self.t)) >= i0)[self.tail.mask]
                gt = np.where(cover[:, None], 1.0 - c * g["E"][self.tail.mask], 0.0).mean(axis=0)
            self._at = (self.delay, dict(i0=i0, c=c, gt=gt, sg=n - c * g["SE"][i0],
                                         gg=n - 2 * c * g["SE"][i0] + c * c * g["SE2"][i0],
                                         gs=g["Ss"][i0] - c * g["SsE"][i0]))
        return self._at[1]

    def _coefficients(self, gr, sg, gg, gs, gt, r_sums, P, T, drift):
        """Closed form of the pinned baseline for each tau (arrays over tau): (D, d, o) and the
        squared error. r_sums: sum r, r.r, r.s."""
        g = self._base()
        n = len(self.t)
        sr, rr, rs = r_sums
        D0 = (T - P) / gt
        # u = r - P - D0 g: u.u
        uu = rr - 2 * P * sr + n * P * P - 2 * D0 * (gr - P * sg) + D0 * D0 * gg
        if not drift:
            return D0, np.zeros_like(D0), np.full_like(D0, P), uu
        kappa = (g["sp"] - g["st"]) / gt
        # w = s - sp + kappa g
        sp = g["sp"]
        ww = g["ss"] - 2 * sp * g["sum_s"] + n * sp * sp + 2 * kappa * (gs - sp * sg) + kappa * kappa * gg
        uw = (rs - sp * sr - P * g["sum_s"] + n * P * sp + kappa * (gr - P * sg)
              - D0 * (gs - sp * sg) - D0 * kappa * gg)
        d = np.where(ww > 0, uw / np.where(ww > 0, ww, 1.0), 0.0)
        sign = 1.0 if T >= P else -1.0
        top = abs(T - P) / (g["st"] - sp)        # all the change by drift alone: D = 0
        d = sign * np.clip(sign * d, 0.0, top)
        sse = uu - 2 * d * uw + d * d * ww
        return D0 + d * kappa, d, P - d * sp, sse

    def _scan(self, r, P, T, drift) -> float:
        g, at = self._base(), self._sums()
        i0 = at["i0"]
        r_sums = (float(r.sum()), float(r @ r), float(r @ g["s"]))
        gr = float(r[i0:].sum()) - at["c"] * (r[i0:] @ g["E"][i0:])
        _, _, _, sse = self._coefficients(gr, at["sg"], at["gg"], at["gs"], at["gt"], r_sums, P, T, drift)
        k = int(np.argmin(sse))
        x = np.log(g["taus"])
        if 0 < k < len(x) - 1:          # the parabola through the best point and its neighbours
            y0, y1, y2 = sse[k - 1], sse[k], sse[k + 1]
            den = y0 - 2 * y1 + y2
            if den > 0:
                h = x[1] - x[0]
                return float(math.exp(x[k] + float(np.clip(0.5 * h * (y0 - y2) / den, -h, h))))
        return float(g["taus"][k])

    def _exact(self, r, P, T, drift, tau) -> Baseline:
        g = self._base()
        gv = -np.expm1(-np.clip(g["s"] - self.delay, 0.0, None) / tau)
        tail = self.tail.mask
        r_sums = (float(r.sum()), float(r @ r), float(r @ g["s"]))
        D, d, o, _ = self._coefficients(np.array([r @ gv]), np.array([gv.sum()]), np.array([gv @ gv]),
                                        np.array([g["s"] @ gv]), np.array([gv[tail].mean()]), r_sums, P, T, drift)
        return Baseline(float(o[0]), float(d[0]), float(D[0]), float(tau), "step+drift" if drift else "step",
                        self.delay)


    def restricted(self, keep: np.ndarray) -> "Spec":
        """The same trial on the samples `keep` (a repeat covers part of it)."""
        return Spec(self.t[keep], self.f[keep], self.t_stim, self.t_relax, self.margin, self.delay)


def _suffix(a: np.ndarray) -> np.ndarray:
    """out[i] = a[i:].sum(axis=0), with out[len(a)] = 0."""
    out = np.zeros((len(a) + 1,) + a.shape[1:])
    out[:-1] = np.cumsum(a[::-1], axis=0)[::-1]
    return out


def describe(b: Baseline) -> str:
    """A baseline in a few words, for the tables."""
    text = b.form
    if b.form in STEPPED:
        text += f" {b.step:+.3g} N, tau {b.tau:.3g} s"
    if b.form in ("drift", "step+drift"):
        text += f", drift {b.drift:.3g} N/s"
    return text


def sse(spec: Spec, r: np.ndarray, b: Baseline) -> float:
    e = r - b.curve(spec.t, spec.t_stim)
    return float(e @ e)


def choose(spec: Spec, r: np.ndarray, m: np.ndarray, tau: float | None = None) -> tuple[str, dict[str, float]]:
    """--baseline auto for one trial at a given model: rest, then step if it lowers the squared
    error by more than chance would with its two terms (CHI2[2] residual variances of the
    most general form) and below SUPPORT of rest's, then step+drift likewise with its one.
    Returns the form and every candidate's squared error."""
    if not spec.stepped:
        return "rest", {"rest": sse(spec, r, spec.solve(r, m, "rest"))}
    costs = {f: sse(spec, r, spec.solve(r, m, f, tau)) for f in ("rest", "step", "step+drift")}
    variance = costs["step+drift"] / max(len(r) - 4, 1)
    chosen = "rest"
    for form, extra in (("step", 2), ("step+drift", 1)):
        if costs[form] < SUPPORT * costs[chosen] and costs[chosen] - costs[form] > CHI2[extra] * variance:
            chosen = form
    return chosen, costs
