"""A pulse schedule: each pulse's onset, width and amplitude, as the electrode voltage the
FMU plays (v_ext steps with the generator off), its charge, and plan.csv."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from muscle_fmu import files
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.variables import INPUT_VOLTS

COLUMNS = ("onset_s", "width_s", "amplitude_V", "charge_C")


@dataclass
class Schedule:
    onsets: np.ndarray        # s, increasing
    widths: np.ndarray        # s
    amplitudes: np.ndarray    # V

    def check(self) -> None:
        """Pulses in time order that do not overlap, with widths > 0 and amplitudes the FMU
        accepts; the error names the row."""
        for k, (t, w, a) in enumerate(zip(self.onsets, self.widths, self.amplitudes)):
            if not (math.isfinite(t) and t >= 0.0 and w > 0.0 and math.isfinite(w)):
                raise ModelError(f"schedule row {k + 1}: onset {t:g} s and width {w:g} s; expected onset >= 0 "
                                 "and width > 0")
            if not abs(a) <= INPUT_VOLTS:
                raise ModelError(f"schedule row {k + 1}: amplitude {a:g} V; expected |amplitude| <= {INPUT_VOLTS:g} V")
            if k and not t >= self.onsets[k - 1] + self.widths[k - 1]:
                raise ModelError(f"schedule row {k + 1}: onset {t:g} s before the previous pulse ends "
                                 f"({self.onsets[k - 1] + self.widths[k - 1]:g} s)")

    @staticmethod
    def empty() -> "Schedule":
        return Schedule(np.zeros(0), np.zeros(0), np.zeros(0))

    def then(self, later: "Schedule") -> "Schedule":
        return Schedule(*(np.concatenate([a, b]) for a, b in zip(self.fields(), later.fields())))

    def tail(self, start: int) -> "Schedule":
        return Schedule(*(a[start:] for a in self.fields()))

    def fields(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.onsets, self.widths, self.amplitudes

    def v_ext_steps(self) -> list[tuple[float, float]]:
        """The electrode voltage as steps: each pulse's amplitude from its onset, 0 at its end.
        Pulses a solver tries out of order or overlapping play in onset order, each cut at
        the next onset (a valid schedule is played as written)."""
        order = np.argsort(self.onsets, kind="stable")
        t, w, a = self.onsets[order], self.widths[order], self.amplitudes[order]
        steps = []
        for k in range(len(t)):
            nxt = t[k + 1] if k + 1 < len(t) else math.inf
            if t[k] >= nxt:
                continue                          # a later pulse starts at the same time: it wins
            steps.append((float(t[k]), float(a[k])))
            if t[k] + w[k] < nxt:
                steps.append((float(t[k] + w[k]), 0.0))
        return steps

    def charges(self, p: dict) -> np.ndarray:
        """C per pulse: the electrode current integrated over the pulse, a w/R_ex through the
        extracellular path plus the membrane's C a (1 - e^{-w/tau}) (it starts uncharged)."""
        tau = p["R_in"] * p["C"]
        return self.amplitudes * (self.widths / p["R_ex"] + p["C"] * -np.expm1(-self.widths / tau))

    def charge(self, p: dict) -> float:
        """C in all."""
        return float(self.charges(p).sum())

    def csv_text(self, p: dict) -> str:
        """plan.csv: onsets, widths and amplitudes as the shortest text that reads back to the
        same doubles (a host plays exactly the planned pulses), and each pulse's charge."""
        rows = [",".join(COLUMNS)] + [f"{float(t)!r},{float(w)!r},{float(a)!r},{q:.6g}" for t, w, a, q in
                                      zip(self.onsets, self.widths, self.amplitudes, self.charges(p))]
        return "\n".join(rows) + "\n"

    def write_csv(self, path: Path, p: dict) -> None:
        files.write_text(path, self.csv_text(p))


def read_csv(path: Path) -> Schedule:
    data = np.atleast_1d(np.genfromtxt(path, delimiter=",", names=True))
    missing = [c for c in COLUMNS[:3] if c not in (data.dtype.names or ())]
    if missing:
        raise ModelError(f"schedule {path}: missing column(s) {', '.join(missing)}; expected {', '.join(COLUMNS[:3])}")
    s = Schedule(data["onset_s"].astype(float), data["width_s"].astype(float), data["amplitude_V"].astype(float))
    s.check()
    return s
