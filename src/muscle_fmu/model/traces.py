"""Simulated traces: one array per output, and their CSV form."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from muscle_fmu import files
from muscle_fmu.model.variables import OUTPUT_NAMES

COLUMNS = ["time", *OUTPUT_NAMES]


@dataclass
class Trace:
    data: dict[str, np.ndarray]   # COLUMNS (or the ones a file has) -> arrays of equal length

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @property
    def time(self) -> np.ndarray:
        return self.data["time"]

    def write_csv(self, path: str | Path, comment: str) -> None:
        names = [c for c in COLUMNS if c in self.data]
        table = np.column_stack([self.data[c] for c in names])
        lines = [f"# {line}" for line in comment.splitlines()] + [",".join(names)]
        lines += [",".join(f"{v:.12g}" for v in row) for row in table]
        files.write_text(path, "\n".join(lines) + "\n")

    @classmethod
    def read_csv(cls, path: str | Path) -> "Trace":
        """Every column the file names (traces written before the fatigue extension have no sr)."""
        n, names = _header(path)
        table = np.loadtxt(path, delimiter=",", ndmin=2, encoding="ascii", skiprows=n)
        return cls({c: table[:, k] for k, c in enumerate(names)})


def _header(path) -> tuple[int, list[str]]:
    """Lines up to and including the column-name line (after the '#' comments), and the names."""
    with open(path, encoding="ascii") as fh:
        n = 0
        for line in fh:
            n += 1
            if not line.startswith("#"):
                return n, line.strip().split(",")
    raise ValueError(f"{path}: no column-name line")


def output_times(t_stop: float, dt: float) -> np.ndarray:
    n = int(round(t_stop / dt))
    return np.arange(n + 1) * dt
