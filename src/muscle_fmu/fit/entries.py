"""The fitted numbers: each parameter's bounds and the scaled coordinate the optimiser sees
(log where the lower bound is positive, the recovery rate for alpha, linear otherwise)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from muscle_fmu.fit import activation
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.variables import BY_NAME, PARAMETERS

PARAMETER_NAMES = [v.name for v in PARAMETERS]
LOG_SPAN = 1e3        # default bounds: start / 1e3 .. start * 1e3, within the table's range
LOG_SPAN_RATE = 20.0  # alpha: the recovery rate -ln(alpha) may fall to 1/20 of its start
T0_MAX = 0.2          # s, default upper bound of the dead time
# m: x_opt's default bounds, start +- this. The generic linear bounds (start +- 10 m, cut to the
# table's +-1 m) scaled it by 0.2 m per unit: a difference step of 0.2 mm, far into its curvature
X_OPT_SPAN = 0.02


@dataclass
class Entry:
    """One fitted number: a shared parameter (trial None) or a per-trial one."""
    name: str
    trial: int | None
    start: float
    lo: float
    hi: float

    @property
    def kind(self) -> str:
        """rate: alpha, scaled through k_rec = -ln(alpha); log: positive; lin: may reach 0."""
        if self.name == "alpha":
            return "rate"
        return "log" if self.lo > 0.0 else "lin"

    @property
    def log(self) -> bool:
        return self.kind == "log"

    @property
    def scale(self) -> float:
        return max(abs(self.start), (self.hi - self.lo) / 10.0, 1e-9) if self.kind == "lin" else 1.0

    def to_z(self, p: float) -> float:
        if self.kind == "rate":
            return -math.log(math.log(max(p, 1e-300)) / math.log(self.start))   # increasing in p
        return math.log(p / self.start) if self.log else (p - self.start) / self.scale

    def to_p(self, z: float) -> float:
        if self.kind == "rate":
            return self.start ** math.exp(-z)
        return self.start * math.exp(z) if self.log else self.start + z * self.scale

    def stderr(self, z: float, se_z: float) -> float:
        p = self.to_p(z)
        if self.kind == "rate":          # d alpha / dz = alpha ln(alpha)
            return abs(p * math.log(p)) * se_z
        return p * se_z if self.log else self.scale * se_z

    def label(self, trials) -> str:
        return self.name if self.trial is None else f"{self.name}[{trials[self.trial].name}]"


def check_names(names, what):
    for n in names:
        if n not in BY_NAME or BY_NAME[n].causality not in ("parameter", "input"):
            raise ModelError(f"{what}: unknown parameter '{n}'; expected one of {', '.join(PARAMETER_NAMES)}")


def default_bounds(name: str, start: float) -> tuple[float, float]:
    v = BY_NAME[name]
    if name == "t_0":
        return 0.0, max(T0_MAX, 2.0 * start)
    if name in ("tau_act", "tau_act2"):    # 0 is off, not a scale: the activation's own range (fit/activation.py)
        return activation.BOUND_LO, activation.BOUND_HI
    if name == "x_opt":      # a length: within X_OPT_SPAN of the start the isometric peaks give
        return max(v.low, start - X_OPT_SPAN), min(v.high, start + X_OPT_SPAN)
    if name == "g_fc" and start < 0.0:   # a potentiation (fit/potentiation.py) stays one: 0 is none, above is fatigue
        return max(v.low, start - 10.0 * max(abs(start), 1.0)), 0.0
    if name == "alpha":      # log(alpha) = -k_rec: bound the recovery rate to k_rec/20 .. 709 1/s
        return 1e-300, math.exp(math.log(start) / LOG_SPAN_RATE)
    if start > 0.0 and (v.low >= 0.0 or name == "amplitude"):   # |amplitude| is what acts
        lo, hi = start / LOG_SPAN, start * LOG_SPAN
        return max(lo, v.low), min(hi, v.high)
    width = 10.0 * max(abs(start), 1.0)
    return max(v.low, start - width), min(v.high, start + width)


def threshold_voltage(p: dict, width: float) -> float:
    """Smallest pulse amplitude that releases calcium: q_th / (C (1 - exp(-w / (R_in C))))."""
    return p["q_th"] / (p["C"] * -math.expm1(-width / (p["R_in"] * p["C"])))


def make_entry(name, trial, start, bounds, floor=None) -> Entry:
    lo, hi = bounds.get(name) or default_bounds(name, start)
    if floor is not None and name not in bounds:
        lo = max(lo, floor)     # below the threshold a pulse does nothing: no gradient to follow
    if not lo <= start <= hi:
        raise ModelError(f"bounds for {name} [{lo:g}, {hi:g}] {BY_NAME[name].unit} exclude the start "
                         f"value {start:g}")
    if lo > 0.0 and not math.isfinite(hi):
        hi = start * 1e6
    return Entry(name, trial, start, lo, hi)
