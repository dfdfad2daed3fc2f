"""Run build/muscle.fmu or build/muscle_fmi3.fmu through fmpy (Model Exchange or
Co-Simulation, FMI 3.0 CS optionally in Event Mode) into a Trace."""
from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np

from muscle_fmu.model.params import resolve
from muscle_fmu.model.reference import Length
from muscle_fmu.model.traces import COLUMNS, Trace
from muscle_fmu.model.variables import INPUTS

INPUT_NAMES = [v.name for v in INPUTS]

ME_OUTPUT_INTERVAL = 1e-4


def input_signal(settings: dict, steps, t_stop: float, length=None):
    """fmpy input table: every input (constant unless v_ext steps or an imposed length); a
    repeated time marks a discontinuity, which fmpy treats as an event. The length's knots
    (t, x_in): x_in linear between them (fmpy interpolates), v_in its slope, stepping there."""
    p = resolve(settings)
    steps = sorted(steps)
    path = Length(*length) if length else None

    def v_ext(t, after):
        level = 0.0
        for ts, v in steps:
            if ts < t or (after and ts == t):
                level = v
        return level

    def ends(t, after):
        return path.at(t, after) if path is not None else (p["x_in"], p["v_in"])

    times = sorted({0.0, t_stop, *(t for t, _ in steps), *(path.t if path is not None else [])})
    rows = []
    for t in (t for t in times if t <= t_stop):
        for after in (False, True) if 0.0 < t < t_stop else (t == 0.0,):
            rows.append((t, v_ext(t, after), *ends(t, after)))
    names = [n for n in INPUT_NAMES if n not in ("v_ext", "x_in", "v_in")]
    table = np.zeros(len(rows), dtype=[("time", np.float64), ("v_ext", np.float64), ("x_in", np.float64),
                                       ("v_in", np.float64)] + [(n, np.float64) for n in names])
    for k, col in enumerate(("time", "v_ext", "x_in", "v_in")):
        table[col] = [r[k] for r in rows]
    for n in names:
        table[n] = p[n]
    return table


def settings_for_fmu(settings: dict) -> dict:
    """Only what differs from the table's defaults (the FMU starts from those)."""
    resolve(settings)    # same checks and messages as the reference model
    return {k: float(v) for k, v in settings.items()}


def simulate_fmu(fmu: str | Path, settings: dict, t_stop: float, mode: str = "CoSimulation",
                 step: float = 1e-4, v_ext_steps=(), relative_tolerance=None, event_mode: bool = False,
                 length=None) -> Trace:
    """One run; at event instants fmpy records both sides: keep the one after the event.
    event_mode (FMI 3.0 CS): the host handles every event in Event Mode, the FMU returning
    early from a step at each."""
    result = fmpy.simulate_fmu(
        str(fmu), fmi_type=mode, stop_time=t_stop, start_values=settings_for_fmu(settings),
        output=COLUMNS[1:], relative_tolerance=relative_tolerance,
        output_interval=ME_OUTPUT_INTERVAL if mode == "ModelExchange" else step,
        input=input_signal(settings, v_ext_steps, t_stop, length) if v_ext_steps or length else None,
        use_event_mode=event_mode, early_return_allowed=event_mode)
    t = result["time"]
    last = np.append(t[1:] != t[:-1], True)
    return Trace({c: np.asarray(result[c][last], dtype=float) for c in COLUMNS})
