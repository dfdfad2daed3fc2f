"""What a plan decides (--vary): each pulse's amplitude, width and/or onset, as one vector x
of scaled decisions (about 0..1 per quantity), with the bounds and the constraints between
pulses that the stimulator's limits give."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from muscle_fmu.model.equations import ModelError
from muscle_fmu.control.schedule import Schedule

QUANTITIES = ("amplitude", "width", "timing")


@dataclass
class Limits:
    amplitude: tuple[float, float] = (0.0, 10.0)   # V, the stimulator's range
    width: tuple[float, float] = (2e-5, 1e-3)      # s, the pulse width's range (with --vary width)
    max_frequency: float = 100.0                   # Hz: successive onsets at least 1/this apart
    min_interval: float = 1e-3                     # s: from a pulse's end to the next onset

    def check(self) -> None:
        lo, hi = self.amplitude
        if not (0.0 <= lo < hi):
            raise ModelError(f"--amplitude {lo:g}:{hi:g}: expected 0 <= low < high [V]")
        wlo, whi = self.width
        if not (0.0 < wlo < whi):
            raise ModelError(f"--width-range {wlo:g}:{whi:g}: expected 0 < low < high [s]")
        if not (self.max_frequency > 0.0 and self.min_interval > 0.0):
            raise ModelError(f"--max-frequency {self.max_frequency:g} Hz and --min-interval {self.min_interval:g} s: "
                             "expected both > 0")


def parse_vary(text: str) -> tuple[str, ...]:
    """--vary amplitude,width,timing (any of them, comma separated)."""
    names = tuple(q.strip() for q in text.split(",") if q.strip())
    bad = [q for q in names if q not in QUANTITIES]
    if bad or not names:
        raise ModelError(f"--vary {text}: expected one or more of {', '.join(QUANTITIES)}, comma separated")
    return tuple(q for q in QUANTITIES if q in names)


class Decisions:
    """x <-> the schedule. x holds, for each varied quantity in QUANTITIES order, one value per
    pulse: amplitude (a - lo)/(hi - lo), width (w - wlo)/(whi - wlo), onset t/period."""

    def __init__(self, base: Schedule, vary: tuple[str, ...], limits: Limits, period: float, last_onset: float,
                 prefix: Schedule | None = None):
        self.base, self.vary, self.limits = base, vary, limits
        self.prefix = prefix          # pulses already given (a receding horizon's past), played before these
        self.n = len(base.onsets)
        self.offset = 0 if prefix is None else len(prefix.onsets)
        lo, hi = limits.amplitude
        wlo, whi = limits.width
        self.scale = {"amplitude": (lo, hi - lo), "width": (wlo, whi - wlo), "timing": (0.0, period)}
        self.last_onset = last_onset

    @property
    def size(self) -> int:
        return self.n * len(self.vary)

    def _field(self, s: Schedule, q: str) -> np.ndarray:
        return {"amplitude": s.amplitudes, "width": s.widths, "timing": s.onsets}[q]

    def schedule(self, x: np.ndarray) -> Schedule:
        values = {q: self._field(self.base, q).copy() for q in QUANTITIES}
        for i, q in enumerate(self.vary):
            off, span = self.scale[q]
            values[q] = off + span * x[i * self.n:(i + 1) * self.n]
        planned = Schedule(values["timing"], values["width"], values["amplitude"])
        return planned if self.prefix is None else self.prefix.then(planned)

    def planned(self, x: np.ndarray) -> Schedule:
        """The pulses x decides (without the prefix)."""
        return self.schedule(x).tail(self.offset)

    def x_of(self, s: Schedule) -> np.ndarray:
        return np.concatenate([(self._field(s, q) - self.scale[q][0]) / self.scale[q][1] for q in self.vary])

    def bounds(self, floors: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Per decision: the limits, raised to `floors` (physical values per pulse) where given."""
        lb, ub = [], []
        for q in self.vary:
            off, span = self.scale[q]
            low = np.zeros(self.n)
            high = np.ones(self.n) if q != "timing" else np.full(self.n, self.last_onset / span)
            if q in floors:
                low = np.maximum(low, (floors[q] - off) / span)
            lb.append(np.minimum(low, high))
            ub.append(high)
        return np.concatenate(lb), np.concatenate(ub)

    def order_constraints(self) -> tuple[np.ndarray, np.ndarray] | None:
        """With --vary timing: A x >= b, i.e. t[k+1] - t[k] >= 1/max_frequency and
        t[k+1] - t[k] - w[k] >= min_interval (w[k] varied or fixed)."""
        if "timing" not in self.vary or self.n < 2:
            return None
        it = self.vary.index("timing") * self.n
        period = self.scale["timing"][1]
        rows, b = [], []
        for k in range(self.n - 1):
            step = np.zeros(self.size)
            step[it + k + 1], step[it + k] = period, -period
            rows.append(step.copy())
            b.append(1.0 / self.limits.max_frequency)
            gap = step.copy()
            w_fixed = self.base.widths[k]
            if "width" in self.vary:
                off, span = self.scale["width"]
                gap[self.vary.index("width") * self.n + k] = -span
                w_fixed = off
            rows.append(gap)
            b.append(self.limits.min_interval + w_fixed)
        return np.array(rows), np.array(b)


def threshold_amplitude(p: dict, width) -> np.ndarray:
    """The voltage whose pulse of `width` charges the membrane just to q_th (from rest)."""
    return p["q_th"] / (p["C"] * -np.expm1(-np.asarray(width) / (p["R_in"] * p["C"])))


def threshold_width(p: dict, amplitude) -> np.ndarray:
    """The width at which a pulse of `amplitude` charges the membrane just to q_th (inf: never)."""
    ratio = p["q_th"] / (p["C"] * np.asarray(amplitude, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ratio < 1.0, -p["R_in"] * p["C"] * np.log1p(-np.minimum(ratio, 1.0 - 1e-300)), math.inf)
