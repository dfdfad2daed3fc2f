"""Force targets for the planner: a spec like the closed loop's (step, ramp, sine, table) or a
CSV of time and force, sampled on the planner's grid."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from muscle_fmu.model.equations import ModelError
from muscle_fmu.control.closed_loop import parse_target
from muscle_fmu.control.controller_fmu import PIForce

SHAPE_DEFAULTS = {"target_time": 0.0, "target_level": 0.0, "ramp_duration": 1.0, "sine_amplitude": 0.0,
                  "sine_frequency": 1.0, "table": ""}


def sampled(target: str, times: np.ndarray) -> np.ndarray:
    """The target force [N] at `times`: from a spec (step:LEVEL@T0, ramp:LEVEL:DURATION@T0,
    sine:MEAN:AMPLITUDE:FREQUENCY@T0, table:T=F,...) or a CSV file with columns time, f
    (linear between its points, 0 before the first, the last value after the last)."""
    if _is_file(target):
        t, f = read_csv(Path(target))
        return np.where(times < t[0], 0.0, np.interp(times, t, f))
    law = PIForce({**SHAPE_DEFAULTS, **parse_target(target)})
    return np.array([law.target(float(t)) for t in times])


def stop_time(target: str, default: float) -> float:
    """Where a plan for `target` ends by default: a CSV's last time, else `default`."""
    return float(read_csv(Path(target))[0][-1]) if _is_file(target) else default


def _is_file(target: str) -> bool:
    return target.endswith(".csv") or Path(target).is_file()


def read_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(time, f) of a target CSV, checked; the errors name the file."""
    if not path.is_file():
        raise ModelError(f"target {path}: no such file")
    try:
        data = np.genfromtxt(path, delimiter=",", names=True)
    except ValueError as e:
        raise ModelError(f"target {path}: not a CSV of numbers ({e})") from None
    names = data.dtype.names or ()
    if "time" not in names or "f" not in names:
        raise ModelError(f"target {path}: expected columns time and f, found {', '.join(names) or 'none'}")
    t, f = np.atleast_1d(data["time"]), np.atleast_1d(data["f"])
    if not (np.isfinite(t).all() and np.isfinite(f).all()) or (np.diff(t) <= 0).any():
        raise ModelError(f"target {path}: time must increase and every value be finite")
    return t, f
