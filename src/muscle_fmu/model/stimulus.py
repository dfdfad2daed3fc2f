"""Electrode voltage and membrane charge as exact piecewise functions of time.

The voltage is piecewise constant (generated pulses plus a stepwise v_ext), so
the RC membrane (eq. 1) has a closed-form solution on every piece. The delayed
charge of eq. (3) is the same function evaluated at t - t_0.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from muscle_fmu.model import equations as eq


def pulse_onsets(p) -> list[float]:
    """Onsets at train_start + k/frequency while earlier than train_start + train_duration."""
    f, a = p["frequency"], p["amplitude"]
    if f <= 0.0 or a == 0.0:
        return []
    end = p["train_start"] + p["train_duration"]
    onsets, k = [], 0
    while (t := p["train_start"] + k / f) < end:
        onsets.append(t)
        k += 1
    return onsets


def voltage_steps(p, v_ext_steps=()) -> list[tuple[float, float]]:
    """Sorted (time, voltage from then on) for pulses plus v_ext [(t, value), ...]; 0 V before."""
    onsets = pulse_onsets(p)
    ext = sorted(v_ext_steps)
    ext_times = [t for t, _ in ext]
    times = set(ext_times)
    for t in onsets:
        times.update((t, t + p["pulse_width"]))

    def level(t):
        k = bisect.bisect_right(onsets, t) - 1
        pulse = p["amplitude"] if k >= 0 and t < onsets[k] + p["pulse_width"] else 0.0
        j = bisect.bisect_right(ext_times, t) - 1
        return pulse + (ext[j][1] if j >= 0 else 0.0)

    return [(t, level(t)) for t in sorted(times)]


@dataclass
class Charge:
    """q(t) on C for a piecewise-constant voltage, starting from q = 0 at rest."""
    times: list[float]     # piece starts
    volts: list[float]     # voltage on each piece
    q0: list[float]        # charge at each piece start
    p: dict

    @classmethod
    def build(cls, p, steps) -> "Charge":
        times, volts, q0 = [], [], []
        q, t_prev, v_prev = 0.0, None, 0.0
        for t, v in steps:
            if t_prev is not None:
                q = eq.charge_after(q, v_prev, t - t_prev, p)
            times.append(t), volts.append(v), q0.append(q)
            t_prev, v_prev = t, v
        return cls(times, volts, q0, p)

    def piece(self, t: float) -> int:
        """Index of the piece holding t (-1 before the first change: at rest)."""
        return bisect.bisect_right(self.times, t) - 1

    def voltage(self, t: float) -> float:
        k = self.piece(t)
        return self.volts[k] if k >= 0 else 0.0

    def q(self, t: float) -> float:
        k = self.piece(t)
        if k < 0:
            return 0.0
        return eq.charge_after(self.q0[k], self.volts[k], t - self.times[k], self.p)

    def threshold_crossings(self, q_th: float, t_end: float) -> list[float]:
        """Times where |q| crosses q_th (q is monotone on each piece)."""
        tau, out = eq.tau_e(self.p), []
        for k, t0 in enumerate(self.times):
            t1 = self.times[k + 1] if k + 1 < len(self.times) else t_end
            q_inf = self.p["C"] * self.volts[k]
            a = self.q0[k] - q_inf
            for level in (q_th, -q_th):
                r = (level - q_inf) / a if a != 0.0 else -1.0
                if 0.0 < r < 1.0:
                    t = t0 - tau * math.log(r)
                    if t0 < t < t1:
                        out.append(t)
        return sorted(out)
