"""`muscle-fmu plan`: the pulse amplitudes that make the model follow a force target.

The pulses come at a fixed frequency with a fixed width; each pulse's amplitude is a
decision variable in [lo, hi] (the stimulator's range). The cost is the mean squared
tracking error over the grid (relative to the target's peak), plus, optionally, a weight
times the charge delivered (relative to all pulses at hi); an optional ceiling bounds the
total charge. SLSQP minimises it with the gradient by forward differences, the columns in
parallel (parallel.Pool); every model run is one call of the batch library, which plays
the schedule as the FMU does (v_ext steps with the generator off).

Before the search: the target must be within reach, i.e. below the force the muscle
gives with every pulse at hi (more amplitude never gives less force here); where it is
not, the plan is refused with where and by how much. The start is the amplitude whose
steady force, on a constant train, equals the target soon after each pulse, never below
the threshold voltage where force is wanted (a pulse below it has no gradient).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from muscle_fmu import parallel
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve
from muscle_fmu.plan.schedule import Schedule

REACH_MARGIN = 0.01      # a target above the all-hi force by more than this fraction of its peak ...
REACH_WINDOW = 0.05      # ... on average over this long (s): refused (the first t_0 of any rise is not)
FD_STEP = 1e-4           # forward-difference step, relative to hi
THRESHOLD_MARGIN = 1.0005   # a pulse that should act stays this far above its threshold voltage
MEMORY_DECAYS = 20.0     # time constants after which a pulse no longer moves the force
LOOKAHEAD = 0.05         # s after a pulse's delayed onset over which the start looks at the target


@dataclass
class PlanConfig:
    frequency: float = 50.0              # Hz
    width: float = 4e-4                  # s
    amplitude: tuple[float, float] = (0.0, 10.0)   # V
    dt: float = 1e-3                     # s, the tracking grid
    charge_weight: float = 0.0           # weight of the relative charge in the cost
    max_charge: float | None = None      # C, the total charge at most
    iterations: int = 200
    workers: int | None = None


@dataclass
class Plan:
    schedule: Schedule
    times: np.ndarray
    target: np.ndarray
    force: np.ndarray
    rmse: float
    cost: float
    charge: float
    iterations: int
    model_runs: int
    seconds: float
    message: str
    margins: dict = field(default_factory=dict)   # distance of each constraint from binding
    rest: float = 0.0                             # N, the model's force at rest (targets are above it)


class OutOfReach(ModelError):
    """The target asks for more force than the muscle gives with every pulse at the limit."""


def _force_task(shared, amplitudes, until: float = math.inf):
    """The force at the plan's times up to `until` (the rest: nan)."""
    library, settings, times, onsets, width = shared
    steps = Schedule(onsets, np.full(len(onsets), width), np.asarray(amplitudes)).v_ext_steps()
    n = int(np.searchsorted(times, until, side="right"))
    out = np.full(len(times), np.nan)
    out[:n] = parallel.native_for(library).run(settings, times[:n], [s for s in steps if s[0] <= times[n - 1]])
    return out


def _columns_task(shared, item):
    """Forward-difference forces for the pulses in `columns`, each run only as far as the
    pulse acts (`reach` after its onset: infinite with a fatigue state, which remembers)."""
    base, columns, h, reach = item
    onsets = shared[3]
    out = []
    for k in columns:
        a = np.array(base)
        a[k] += h
        out.append(_force_task(shared, a, onsets[k] + reach))
    return out


def onsets_for(t_stop: float, frequency: float, t_0: float) -> np.ndarray:
    """Pulses from t = 0 at `frequency` whose delayed onset falls before t_stop."""
    n = int(math.floor((t_stop - t_0) * frequency - 1e-9)) + 1
    return np.arange(max(n, 0)) / frequency


def plan(target: np.ndarray, times: np.ndarray, params: dict, library: bytes,
         config: PlanConfig | None = None) -> Plan:
    """The schedule for `target` [N above the resting tension] at `times` [s] (increasing,
    > 0) on the muscle `params`. Plan.force and Plan.target are above the resting tension too
    (the model's own force at rest, e.g. -0.0165 N at the defaults, is Plan.rest)."""
    config = config or PlanConfig()
    t_start = time.perf_counter()
    p = resolve({**params, "amplitude": 0.0, "train_duration": 0.0, "v_ext": 0.0})
    lo, hi = config.amplitude
    if not (0.0 <= lo < hi):
        raise ModelError(f"--amplitude {lo:g}:{hi:g}: expected 0 <= low < high [V]")
    if not (config.frequency > 0.0 and config.width * config.frequency < 1.0):
        raise ModelError(f"--frequency {config.frequency:g} Hz with --width {config.width:g} s: expected "
                         "a width shorter than the pulse period")
    onsets = onsets_for(float(times[-1]), config.frequency, p["t_0"])
    if len(onsets) == 0:
        raise ModelError(f"the target ends at {times[-1]:g} s, before the first pulse could act (t_0 = {p['t_0']:g} s)")
    settings = {k: v for k, v in p.items() if k in params or k in ("amplitude", "train_duration", "v_ext")}
    shared = (library, settings, times, onsets, config.width)
    peak = float(np.max(np.abs(target))) or 1.0
    with parallel.Pool(shared, config.workers) as pool:
        runs = [0]
        rest = float(_force_task(shared, np.zeros(len(onsets)))[0])
        reach = math.inf if p["k_sr"] > 0.0 or p["k_fc"] > 0.0 else p["t_0"] + _memory(p)

        def force(a):
            runs[0] += 1
            return _force_task(shared, a) - rest

        full = force(np.full(len(onsets), hi))
        _check_reach(times, target, full, hi, peak)
        a0, floor = _start(shared, target, hi, lo, config, force)
        active = floor > lo - 1.0          # pulses the target wants force from; the rest stay at lo
        charge_unit = Schedule(onsets, np.full(len(onsets), config.width), np.ones(len(onsets))).charges(p)
        q_full = float(charge_unit.sum() * hi)

        def amplitudes(x):
            a = np.full(len(onsets), lo)
            a[active] = lo + x * (hi - lo)
            return a

        def cost_grad(x):
            a = amplitudes(x)
            f = force(a)
            r = (f - target) / peak
            cost = float(np.mean(r * r)) + config.charge_weight * float(charge_unit @ a) / q_full
            h = FD_STEP * (hi - lo)
            cols = _fd_columns(pool, shared, a, h, runs, np.flatnonzero(active), reach)
            dfda = np.nan_to_num((np.array(cols) - rest - f[None, :]) / h)     # nan: beyond the pulse's reach
            grad = 2.0 * (dfda @ r) / (peak * len(r)) + config.charge_weight * charge_unit[active] / q_full
            return cost, grad * (hi - lo)

        constraints = []
        if config.max_charge is not None:
            constraints.append({"type": "ineq", "fun": lambda x: config.max_charge - charge_unit @ amplitudes(x),
                                "jac": lambda x: -charge_unit[active] * (hi - lo)})
        x0 = (a0[active] - lo) / (hi - lo)
        bounds = [((f_ - lo) / (hi - lo), 1.0) for f_ in floor[active]]
        sol = minimize(cost_grad, x0, jac=True, method="SLSQP", bounds=bounds,
                       constraints=constraints, options={"maxiter": config.iterations, "ftol": 1e-12})
        a = amplitudes(np.clip(sol.x, [b[0] for b in bounds], 1.0))
        f = force(a)
    schedule = Schedule(onsets, np.full(len(onsets), config.width), a)
    charge = float(schedule.charges(p).sum())
    margins = {"amplitude_low_V": float(a.min() - lo), "amplitude_high_V": float(hi - a.max())}
    if config.max_charge is not None:
        margins["charge_C"] = float(config.max_charge - charge)
    return Plan(schedule, times, target, f, float(np.sqrt(np.mean((f - target) ** 2))), float(sol.fun), charge,
                int(sol.nit), runs[0], time.perf_counter() - t_start, str(sol.message), margins, rest)


def _fd_columns(pool, shared, a, h, runs, which, reach) -> list[np.ndarray]:
    """Forward-difference forces, one per amplitude in `which`, in one chunk per worker."""
    n = len(which)
    chunks = [list(which[k::pool.workers]) for k in range(min(pool.workers, n))]
    found = {}
    for chunk, forces in zip(chunks, pool.map(_columns_task, [(a, c, h, reach) for c in chunks])):
        found.update(zip(chunk, forces))
    runs[0] += n
    return [found[k] for k in which]


def _memory(p: dict) -> float:
    """How long a pulse's effect lasts without fatigue: calcium decays at k_rec and the
    mechanics at (stiffness)/(viscosity); after MEMORY_DECAYS of the slower time constant the
    rest is below e^-MEMORY_DECAYS (2e-9) of it."""
    k_rec = -math.log(p["alpha"])
    stiff = p["k_l"] * p["k_s0"] / (p["k_l"] + p["k_s0"]) + p["k_p0"]
    slow = max(1.0 / k_rec, (p["c_0"] + p["a_mc1"] * p["f_max"]) / stiff)
    return MEMORY_DECAYS * slow


def _check_reach(times, target, full, hi, peak) -> None:
    short = target - full
    n = max(int(round(REACH_WINDOW / (times[1] - times[0]))) if len(times) > 1 else 1, 1)
    mean = np.convolve(short, np.ones(n) / n, mode="valid") if len(short) >= n else short
    if mean.max() > REACH_MARGIN * peak:
        w = int(np.argmax(mean))                  # the worst window; its worst sample is reported
        k = w + int(np.argmax(short[w:w + n]))
        raise OutOfReach(f"target out of reach: at t = {times[k]:.4g} s it is {target[k]:.4g} N, but every pulse at "
                         f"the {hi:g} V limit gives {full[k]:.4g} N (short by {short[k]:.4g} N); the most this muscle "
                         f"gives on this schedule is {full.max():.4g} N")


def _start(shared, target, hi, lo, config, force) -> np.ndarray:
    """Per pulse: the start amplitude and its lower bound. The start is the amplitude whose
    steady force on a constant train (a table of 12 amplitudes) equals the largest target
    within LOOKAHEAD after the pulse's delayed onset. Where that target is above 0 the pulse
    is kept above its threshold voltage (below it a pulse releases nothing, the gradient is
    0, and a search that enters that flat never leaves it); elsewhere it stays at lo (the
    bound returned is then below lo)."""
    library, settings, times, onsets, width = shared
    p = resolve(settings)
    levels = np.linspace(lo, hi, 12)
    late = times > times[-1] - 0.2 * (times[-1] - times[0])
    plateau = np.maximum.accumulate([float(np.mean(force(np.full(len(onsets), a))[late])) for a in levels])
    wanted = np.array([float(np.max(target[(times >= t + p["t_0"]) & (times <= t + p["t_0"] + LOOKAHEAD)],
                                    initial=0.0)) for t in onsets])
    start = np.interp(wanted, plateau + np.arange(12) * 1e-15, levels)
    threshold = p["q_th"] / (p["C"] * -math.expm1(-width / (p["R_in"] * p["C"])))
    on = wanted > 0.0
    floor = np.where(on, min(max(lo, THRESHOLD_MARGIN * threshold), hi), lo - 2.0)
    return np.where(on, np.clip(np.maximum(start, 1.02 * threshold), lo, hi), lo), floor
