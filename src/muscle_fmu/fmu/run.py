"""Run build/muscle.fmu or build/muscle_fmi3.fmu through fmpy (Model Exchange or
Co-Simulation, FMI 3.0 CS optionally in Event Mode) into a Trace."""
from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np

from muscle_fmu.model.params import resolve
from muscle_fmu.model.traces import COLUMNS, Trace
from muscle_fmu.model.variables import INPUTS

INPUT_NAMES = [v.name for v in INPUTS]

ME_OUTPUT_INTERVAL = 1e-4


def input_signal(settings: dict, steps, t_stop: float):
    """fmpy input table: every input (constant unless v_ext steps); a repeated time
    marks a discontinuity, which fmpy treats as an event."""
    p = resolve(settings)
    rows, level = [(0.0, 0.0)], 0.0
    for t, v in sorted(steps):
        rows += [(t, level), (t, v)]
        level = v
    rows.append((t_stop, level))
    names = [n for n in INPUT_NAMES if n != "v_ext"]
    table = np.zeros(len(rows), dtype=[("time", np.float64), ("v_ext", np.float64)]
                     + [(n, np.float64) for n in names])
    table["time"], table["v_ext"] = [r[0] for r in rows], [r[1] for r in rows]
    for n in names:
        table[n] = p[n]
    return table


def settings_for_fmu(settings: dict) -> dict:
    """Only what differs from the table's defaults (the FMU starts from those)."""
    resolve(settings)    # same checks and messages as the reference model
    return {k: float(v) for k, v in settings.items()}


def simulate_fmu(fmu: str | Path, settings: dict, t_stop: float, mode: str = "CoSimulation",
                 step: float = 1e-4, v_ext_steps=(), relative_tolerance=None, event_mode: bool = False) -> Trace:
    """One run; at event instants fmpy records both sides: keep the one after the event.
    event_mode (FMI 3.0 CS): the host handles every event in Event Mode, the FMU returning
    early from a step at each."""
    result = fmpy.simulate_fmu(
        str(fmu), fmi_type=mode, stop_time=t_stop, start_values=settings_for_fmu(settings),
        output=COLUMNS[1:], relative_tolerance=relative_tolerance,
        output_interval=ME_OUTPUT_INTERVAL if mode == "ModelExchange" else step,
        input=input_signal(settings, v_ext_steps, t_stop) if v_ext_steps else None,
        use_event_mode=event_mode, early_return_allowed=event_mode)
    t = result["time"]
    last = np.append(t[1:] != t[:-1], True)
    return Trace({c: np.asarray(result[c][last], dtype=float) for c in COLUMNS})
