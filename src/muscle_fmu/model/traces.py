"""Simulated traces: one array per output, and their CSV form."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

COLUMNS = ["time", "f", "x", "v", "i", "q_c", "Ca", "f_ce"]


@dataclass
class Trace:
    data: dict[str, np.ndarray]   # COLUMNS -> arrays of equal length

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @property
    def time(self) -> np.ndarray:
        return self.data["time"]

    def write_csv(self, path: str | Path, comment: str) -> None:
        table = np.column_stack([self.data[c] for c in COLUMNS])
        lines = [f"# {line}" for line in comment.splitlines()] + [",".join(COLUMNS)]
        lines += [",".join(f"{v:.12g}" for v in row) for row in table]
        Path(path).write_text("\n".join(lines) + "\n")

    @classmethod
    def read_csv(cls, path: str | Path) -> "Trace":
        table = np.loadtxt(path, delimiter=",", ndmin=2, encoding="ascii", **_skip_header(path))
        return cls({c: table[:, k] for k, c in enumerate(COLUMNS)})


def _skip_header(path) -> dict:
    """np.loadtxt skips '#' lines itself; the column-name line follows them."""
    with open(path, encoding="ascii") as fh:
        n = 0
        for line in fh:
            n += 1
            if not line.startswith("#"):
                break
    return {"skiprows": n}


def output_times(t_stop: float, dt: float) -> np.ndarray:
    n = int(round(t_stop / dt))
    return np.arange(n + 1) * dt
