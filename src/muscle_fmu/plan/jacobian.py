"""The force's Jacobian with respect to the decisions, by forward differences run in parallel.

A pulse moves the force only from its onset and, without a fatigue state, for `reach` after
it (then calcium and the mechanics have forgotten it to e^-MEMORY_DECAYS). Pulses whose
windows [onset, onset + width + reach) do not overlap are therefore perturbed in the same run
and each column is read from its own pulse's window (the column grouping of Curtis, Powell
and Reid, 1974); with a fatigue state, which remembers, every decision has its own run.
"""
from __future__ import annotations

import math

import numpy as np

from muscle_fmu import parallel
from muscle_fmu.control.schedule import Schedule

FD_STEP = 1e-4           # forward-difference step in the scaled decisions (1 mV of a 0-10 V range)


def force_run(shared, s: Schedule, until: float = math.inf) -> np.ndarray:
    """The model's force at the plan's times up to `until` (later: nan) for schedule s."""
    library, settings, times = shared
    n = int(np.searchsorted(times, until, side="right"))
    out = np.full(len(times), np.nan)
    steps = [st for st in s.v_ext_steps() if st[0] <= times[n - 1]]
    out[:n] = parallel.native_for(library).run(settings, times[:n], steps)
    return out


def _runs_task(shared, item):
    """Forces of several perturbed schedules: (onsets, widths, amplitudes, [(field, pulses, h, until)])."""
    onsets, widths, amplitudes, runs = item
    out = []
    for field, pulses, h, until in runs:
        values = {"timing": onsets.copy(), "width": widths.copy(), "amplitude": amplitudes.copy()}
        values[field][pulses] += h
        out.append(force_run(shared, Schedule(values["timing"], values["width"], values["amplitude"]), until))
    return out


def groups(starts: np.ndarray, ends: np.ndarray) -> list[list[int]]:
    """Pulses in groups whose [start, end) windows are disjoint (greedy on the starts, which
    for intervals uses the fewest groups)."""
    out, last = [], []
    for k in np.argsort(starts, kind="stable"):
        for g, e in enumerate(last):
            if starts[k] >= e:
                out[g].append(int(k))
                last[g] = ends[k]
                break
        else:
            out.append([int(k)])
            last.append(ends[k])
    return out


def force_jacobian(pool, shared, decisions, x: np.ndarray, base: np.ndarray, reach: float,
                   compress: bool = True) -> tuple[np.ndarray, int]:
    """d force / d x on the plan's times (a column per decision) and the number of model runs.
    base: the force at x; compress False gives one run per decision (the baseline)."""
    times = shared[2]
    s, off = decisions.schedule(x), decisions.offset
    starts = s.onsets[off:]
    ends = starts + s.widths[off:] + reach
    runs, owners = [], []                    # per run: (field, pulses, h_physical, until); the columns it serves
    for i, q in enumerate(decisions.vary):
        h = FD_STEP * decisions.scale[q][1]
        sets = groups(starts, ends) if compress and math.isfinite(reach) else [[k] for k in range(decisions.n)]
        for g in sets:
            until = math.inf if len(g) > 1 else ends[g[0]] + h
            runs.append((q, [off + k for k in g], h, until))
            owners.append([(i * decisions.n + k, k) for k in g])
    chunks = [list(range(w, len(runs), pool.workers)) for w in range(min(pool.workers, len(runs)))]
    results = pool.map(_runs_task, [(s.onsets, s.widths, s.amplitudes, [runs[r] for r in c]) for c in chunks])
    jac = np.zeros((len(times), decisions.size))
    for c, forces in zip(chunks, results):
        for r, f in zip(c, forces):
            q, _, h, _ = runs[r]
            for j, k in owners[r]:
                lo, hi = np.searchsorted(times, [starts[k], ends[k] + h])
                jac[lo:hi, j] = np.nan_to_num((f[lo:hi] - base[lo:hi]) / (h / decisions.scale[q][1]))
    return jac, len(runs)
