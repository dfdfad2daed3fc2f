"""Receding-horizon (model-predictive) force control: `muscle-fmu closed-loop --controller mpc`.

The plant is the muscle FMU in fmpy (Co-Simulation, its own pulse generator at `frequency`,
the amplitude set before each onset, as the PI loop does). Every `every` pulses the
controller plans the amplitudes of the next `horizon` seconds with the planner on its own
model (the defaults or a fit: the batch library, from rest with every pulse given so far),
for the target minus an output-error offset: the mean, over the last `every` pulse
periods, of the measured force minus the force the model predicted for the pulses
actually given. The first `every` planned pulses are given, then it plans again. The
offset acts as the loop's integral: at a steady state the model plus the offset equals
the plant, so the plan that makes the model give target - offset makes the plant give the
target.

It runs in this Python master: an FMU would need the planner (SciPy's SLSQP and the batch
library) inside it, i.e. Python in the host (pythonfmu) or an NLP solver in C; neither is built.
"""
from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass

import numpy as np

from muscle_fmu.plan import planner, targets
from muscle_fmu.plan.jacobian import force_run
from muscle_fmu.control.schedule import Schedule
from muscle_fmu.control.closed_loop import LoopTrace, _Slave, period_means


@dataclass
class MPCConfig:
    horizon: float = 0.2        # s planned ahead
    every: int = 1              # pulses given between plans (1: a plan before every pulse)
    frequency: float = 50.0     # Hz
    width: float = 4e-4         # s (the plant's pulse_width)
    amplitude: tuple[float, float] = (0.0, 10.0)
    step: float = 1e-3          # s, the master's communication step
    iterations: int = 100


def run(fmu, library: bytes, target_spec: str, stop: float, model: dict, plant: dict,
        config: MPCConfig | None = None) -> tuple[LoopTrace, Schedule, int]:
    """The loop's trace (force measured from the plant FMU), the pulses given, and the number of plans."""
    config = config or MPCConfig()
    t0_clock = time.perf_counter()
    period, h = 1.0 / config.frequency, config.step
    n = int(round(stop / h))
    times = (np.arange(n) + 1) * h
    target = targets.sampled(target_spec, times)
    settings = planner.model_settings(model)[1]
    rest = float(force_run((library, settings, times[:1]), Schedule.empty())[0])
    given = Schedule.empty()
    out = np.zeros((n, 5))
    plans, queue = 0, []
    with tempfile.TemporaryDirectory() as tmp:
        m = _Slave(fmu, "muscle", tmp)
        m.start({**plant, "frequency": config.frequency, "train_duration": 1e3, "amplitude": 0.0,
                 "pulse_width": config.width})
        for k in range(n):
            t = k * h
            onset = int(round(t / period))
            if abs(t - onset * period) < 1e-9:             # a pulse starts now: its amplitude is set first
                if not queue:
                    queue = _replan(library, model, settings, target, times, out[:k, 1], given, t, config)
                    plans += 1
                a = queue.pop(0)
                given = given.then(Schedule(np.array([t]), np.array([config.width]), np.array([a])))
                m.set("amplitude", a)
            m.fmu.doStep(t, h)
            f, ca = m.get("f", "Ca")
            out[k] = (t + h, f, given.amplitudes[-1] if len(given.amplitudes) else 0.0, target[k] + rest, ca)
        m.close()
    trace = LoopTrace(out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4], time.perf_counter() - t0_clock)
    return trace, given, plans


def _replan(library, model, settings, target, times, measured, given, t, config) -> list[float]:
    """The amplitudes of the next `every` pulses from t."""
    period = 1.0 / config.frequency
    offset = 0.0
    if len(measured):
        past = times[:len(measured)]
        predicted = force_run((library, settings, past), given)
        recent = past > t - config.every * period
        offset = float(np.mean(measured[recent] - predicted[recent]))
    window = times[(times > t) & (times <= t + config.horizon)]
    want = target[(times > t) & (times <= t + config.horizon)] - offset
    if len(window) < 2 or not (want > 0.0).any():
        return [0.0] * config.every
    cfg = planner.PlanConfig(config.frequency, config.width, config.amplitude, workers=1,
                             iterations=config.iterations)
    try:
        plan = planner.plan(np.maximum(want, 0.0), window, model, library, cfg, prefix=given, t_from=t,
                            check_reach=False)
    except planner.ModelError:
        return [0.0] * config.every
    grid = t + np.arange(config.every) * period
    chosen = dict(zip(np.round(plan.schedule.onsets, 9), plan.schedule.amplitudes))
    return [float(chosen.get(round(g, 9), 0.0)) for g in grid]


def pi_pulses(trace: LoopTrace, stop: float, frequency: float = 50.0, width: float = 4e-4) -> Schedule:
    """The pulses a PI loop gave: the muscle reads the amplitude held over the step that
    starts at each onset (the controller's output after the step before)."""
    h = trace.time[0]
    onsets = np.arange(0.0, stop - 1e-12, 1.0 / frequency)
    k = np.round(onsets / h).astype(int) - 1
    a = np.where(k >= 0, trace.amplitude[np.maximum(k, 0)], 0.0)
    return Schedule(onsets, np.full(len(onsets), width), a)


def errors(trace: LoopTrace, t_from: float, period: float = 0.02) -> dict:
    """From t_from: mean |f - target| (N), and the mean and worst |pulse-period mean of f -
    that of the target| (N) over whole periods."""
    e = trace.force - trace.target
    means = np.abs(period_means(trace, period, t_from, e))
    return {"mean_abs_error_N": float(np.mean(np.abs(e[trace.time > t_from + 1e-12]))),
            "period_mean_error_N": float(means.mean()),
            "worst_period_error_N": float(means.max())}
