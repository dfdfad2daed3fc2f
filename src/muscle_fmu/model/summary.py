"""Short figures of a force trace: peak, force at the end of the train, onset lag."""
from __future__ import annotations

import numpy as np

from muscle_fmu.model.stimulus import pulse_onsets
from muscle_fmu.model.traces import Trace

ONSET_FRACTION = 0.01   # onset: force first above rest + 1 % of the rise to the peak


def onset_time(trace: Trace) -> float | None:
    f = trace["f"]
    rise = f.max() - f[0]
    if rise <= 1e-9:
        return None
    k = int(np.argmax(f > f[0] + ONSET_FRACTION * rise))
    return float(trace.time[k])


def summarize(trace: Trace, p: dict) -> dict[str, float | None]:
    t, f = trace.time, trace["f"]
    t_end = p["train_start"] + p["train_duration"]
    onsets = pulse_onsets(p)
    t_on = onset_time(trace)
    return {
        "peak force [N]": float(f.max()),
        "time of peak [s]": float(t[int(np.argmax(f))]),
        "force at end of train [N]": float(np.interp(t_end, t, f)),
        "onset lag [s]": (t_on - onsets[0]) if (t_on is not None and onsets) else None,
    }


def format_summary(s: dict) -> str:
    return "\n".join(f"  {k:28s} {'-' if v is None else f'{v:.6g}'}" for k, v in s.items())
