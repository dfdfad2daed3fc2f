"""`muscle-fmu plan`: the pulse schedule that makes the model follow a force target.

The pulses start on a grid at `frequency`; what is decided (--vary) is each pulse's
amplitude (the default), width and/or onset, within the stimulator's limits. The cost is
the mean squared tracking error (relative to the target's peak) plus, optionally, a weight
times the charge (relative to all pulses at the top of their range); an optional ceiling
bounds the total charge. Every model run is the batch library (the FMU's core) playing the
schedule as v_ext steps, which is what the FMU does with the same input in any host. The
Jacobian is by forward differences in parallel, pulses far enough apart sharing a run
(plan.jacobian); the solver is plan.solvers'.

Before the search: the target must be within reach, i.e. below the force the muscle gives
with every pulse at the top of its range; where it is not, the plan is refused with where
and by how much. Pulses the target wants no force from are not given. The start is the
amplitude whose steady force, on a constant train, equals the target soon after each
pulse, never below the threshold where force is wanted (a pulse below it has no gradient).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from muscle_fmu import parallel
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve
from muscle_fmu.plan import solvers
from muscle_fmu.plan.decisions import Decisions, Limits, threshold_amplitude, threshold_width
from muscle_fmu.plan.jacobian import force_run
from muscle_fmu.plan.problem import Tracking
from muscle_fmu.control.schedule import Schedule

REACH_MARGIN = 0.01      # a target above the all-high force by more than this fraction of its peak ...
REACH_WINDOW = 0.05      # ... on average over this long (s): refused (the first t_0 of any rise is not)
THRESHOLD_MARGIN = 1.0005   # a pulse that should act keeps this much more charge than its threshold
MEMORY_DECAYS = 10.0     # time constants after which a pulse's effect is left out of the Jacobian (e^-10)
LOOKAHEAD = 0.05         # s after a pulse's delayed onset over which the start looks at the target
SETTLED = {"amplitude": 0.0, "train_duration": 0.0, "v_ext": 0.0}   # the generator off: the plan is v_ext


@dataclass
class PlanConfig:
    frequency: float = 50.0              # Hz, the pulses' grid (the start, with --vary timing)
    width: float = 4e-4                  # s, where the width is not varied
    amplitude: tuple[float, float] = (0.0, 10.0)   # V, the stimulator's range
    dt: float = 1e-3                     # s, the tracking grid
    charge_weight: float = 0.0           # weight of the relative charge in the cost
    max_charge: float | None = None      # C, the total charge at most
    iterations: int = 200
    workers: int | None = None
    vary: tuple[str, ...] = ("amplitude",)
    width_range: tuple[float, float] = (2e-5, 1e-3)   # s, with --vary width
    max_frequency: float = 100.0         # Hz, with --vary timing
    min_interval: float = 1e-3           # s, from a pulse's end to the next onset
    level: float | None = None           # V, the amplitude where it is not varied (default: the range's top)
    solver: str = "auto"
    track: str = "period"                # the error tracked: averaged over a pulse period, or "raw"
    exact_fatigue: bool = False          # with a fatigue state: every pulse its own difference run
    compress: bool = True                # pulses far apart share a difference run (False: the baseline)

    def limits(self) -> Limits:
        return Limits(self.amplitude, self.width_range, self.max_frequency, self.min_interval)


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
    solver: str = ""
    fatigue: dict = field(default_factory=dict)   # the SR store sr and capacity fc on the grid, where on


class OutOfReach(ModelError):
    """The target asks for more force than the muscle gives with every pulse at the limit."""


def onsets_for(t_stop: float, frequency: float, t_0: float, t_from: float = 0.0) -> np.ndarray:
    """Pulses from t_from at `frequency` whose delayed onset falls before t_stop."""
    n = int(math.floor((t_stop - t_0 - t_from) * frequency - 1e-9)) + 1
    return t_from + np.arange(max(n, 0)) / frequency


def model_settings(params: dict) -> tuple[dict, dict]:
    """(every parameter, the settings the batch library is given): `params` with the pulse
    generator off, since a plan is played as v_ext."""
    p = resolve({**params, **SETTLED})
    return p, {k: v for k, v in p.items() if k in params or k in SETTLED}


def plan(target: np.ndarray, times: np.ndarray, params: dict, library: bytes,
         config: PlanConfig | None = None, *, prefix: Schedule | None = None, t_from: float = 0.0,
         check_reach: bool = True) -> Plan:
    """The schedule for `target` [N above the resting tension] at `times` [s] (increasing,
    > 0) on the muscle `params`. Plan.force and Plan.target are above the resting tension too
    (the model's own force at rest, e.g. -0.0165 N at the defaults, is Plan.rest).
    prefix: pulses already given, before t_from, where the planned ones start (a receding
    horizon's past)."""
    config = config or PlanConfig()
    t_start = time.perf_counter()
    p, settings = model_settings(params)
    limits = config.limits()
    limits.check()
    _check_grid(config)
    onsets = onsets_for(float(times[-1]), config.frequency, p["t_0"], t_from)
    if len(onsets) == 0:
        raise ModelError(f"the target ends at {times[-1]:g} s, before the first pulse could act (t_0 = {p['t_0']:g} s)")
    shared = (library, settings, times)
    with parallel.Pool(shared, config.workers) as pool:
        rest = float(force_run(shared, Schedule.empty())[0])
        solved = _solve(pool, shared, p, target, times, onsets, rest, config, prefix, check_reach)
    return _result(solved, p, target, times, rest, config, t_start)


def _solve(pool, shared, p, target, times, onsets, rest, config, prefix, check_reach):
    hi = config.amplitude[1]
    period = 1.0 / config.frequency
    width = np.full(len(onsets), config.width)
    level = hi if config.level is None else config.level
    top = hi if "amplitude" in config.vary else level         # every pulse at the most it may give

    def force_of(s: Schedule) -> np.ndarray:
        return force_run(shared, s if prefix is None else prefix.then(s)) - rest

    top_width = width if "width" not in config.vary else np.full(len(onsets), config.width_range[1])
    full = force_of(Schedule(onsets, top_width, np.full(len(onsets), top)))
    if check_reach:
        _check_reach(times, target, full, top, float(np.max(np.abs(target))) or 1.0)
    base = _start(p, target, times, onsets, config, force_of)
    if len(base.onsets) == 0:
        raise ModelError("the target asks for no force above rest after the first pulse's delay: nothing to plan")
    last_onset = float(times[-1]) - p["t_0"]
    d = Decisions(base, config.vary, config.limits(), period, last_onset, prefix)
    lb, ub = d.bounds(_floors(p, d, config))
    if "width" in d.vary and "timing" not in d.vary:       # fixed onsets: the interval bounds the width
        k = d.vary.index("width") * d.n
        ub[k:k + d.n] = np.minimum(ub[k:k + d.n], (period - config.min_interval - d.scale["width"][0])
                                   / d.scale["width"][1])
    memory = math.inf if (p["k_sr"] > 0.0 or p["k_fc"] > 0.0) and config.exact_fatigue else p["t_0"] + _memory(p)
    q_full = float(Schedule(base.onsets, np.full(d.n, config.width_range[1] if "width" in d.vary else config.width),
                            np.full(d.n, hi)).charges(p).sum())
    window = round(period / (times[1] - times[0])) if config.track == "period" and len(times) > 1 else 1
    problem = Tracking(pool, shared, d, target, rest, p, config.charge_weight, q_full, memory, config.compress,
                       window)
    inequalities = _inequalities(problem, d, p, config)
    sol = solvers.solve(problem, d.x_of(base), lb, ub, inequalities, config.solver, config.iterations)
    return d, problem, sol, np.clip(sol.x, lb, ub)


def _check_grid(config: PlanConfig) -> None:
    if not (config.frequency > 0.0 and config.width * config.frequency < 1.0):
        raise ModelError(f"--frequency {config.frequency:g} Hz with --width {config.width:g} s: expected "
                         "a width shorter than the pulse period")
    if config.frequency > config.max_frequency * (1 + 1e-12):
        raise ModelError(f"--frequency {config.frequency:g} Hz: expected at most --max-frequency "
                         f"{config.max_frequency:g} Hz")
    widest = config.width_range[1] if "width" in config.vary else config.width
    if "timing" in config.vary and 1.0 / config.frequency - widest < config.min_interval:
        raise ModelError(f"--frequency {config.frequency:g} Hz: the start grid leaves less than --min-interval "
                         f"{config.min_interval:g} s between pulses {widest:g} s wide")


def _floors(p, d: Decisions, config: PlanConfig) -> dict:
    """Lower bounds that keep every planned pulse above its threshold (one quantity varied;
    with both amplitude and width it is an inequality)."""
    if "amplitude" in d.vary and "width" not in d.vary:
        return {"amplitude": THRESHOLD_MARGIN * threshold_amplitude(p, d.base.widths)}
    if "width" in d.vary and "amplitude" not in d.vary:
        w = threshold_width(p, d.base.amplitudes / THRESHOLD_MARGIN)
        if not (w < config.width_range[1]).all():
            raise ModelError(f"--level {d.base.amplitudes[0]:g} V: below the threshold at the widest pulse "
                             f"({config.width_range[1]:g} s); expected at least "
                             f"{float(threshold_amplitude(p, config.width_range[1])):.4g} V")
        return {"width": w}
    if "amplitude" not in d.vary and "width" not in d.vary:
        thr = threshold_amplitude(p, d.base.widths)
        if not (d.base.amplitudes >= THRESHOLD_MARGIN * thr).all():
            raise ModelError(f"--level {d.base.amplitudes[0]:g} V: below the threshold of a {d.base.widths[0]:g} s "
                             f"pulse; expected at least {float(thr[0]):.4g} V")
    return {}


def _inequalities(problem: Tracking, d: Decisions, p: dict, config: PlanConfig) -> list:
    out = []
    order = d.order_constraints()
    if order is not None:
        a, b = order
        out.append(solvers.Inequality(lambda x: a @ x - b, lambda x: a, (a, b)))
    if "amplitude" in d.vary and "width" in d.vary:
        out.append(_threshold_inequality(d, p))
    if config.max_charge is not None:
        out.append(solvers.Inequality(lambda x: np.atleast_1d(config.max_charge - problem.charge(x)) / config.max_charge,
                                      lambda x: -problem.charge_gradient(x)[None, :] / config.max_charge))
    return out


def _threshold_inequality(d: Decisions, p: dict) -> solvers.Inequality:
    """Charge at the pulse's end over q_th, minus the margin: a C (1 - e^{-w/tau}) / q_th - m >= 0."""
    tau, ia, iw = p["R_in"] * p["C"], d.vary.index("amplitude") * d.n, d.vary.index("width") * d.n
    a_span, w_span = d.scale["amplitude"][1], d.scale["width"][1]

    def fun(x):
        s = d.planned(x)
        return s.amplitudes * p["C"] * -np.expm1(-s.widths / tau) / p["q_th"] - THRESHOLD_MARGIN

    def jac(x):
        s = d.planned(x)
        out = np.zeros((d.n, d.size))
        k = np.arange(d.n)
        out[k, ia + k] = a_span * p["C"] * -np.expm1(-s.widths / tau) / p["q_th"]
        out[k, iw + k] = w_span * s.amplitudes * p["C"] * np.exp(-s.widths / tau) / (tau * p["q_th"])
        return out
    return solvers.Inequality(fun, jac)


def _result(solved, p, target, times, rest, config, t_start) -> Plan:
    d, problem, sol, x = solved
    f = problem.force(x)
    schedule = d.planned(x)
    charge = schedule.charge(p)
    lo, hi = config.amplitude
    margins = {"amplitude_low_V": float(schedule.amplitudes.min() - lo),
               "amplitude_high_V": float(hi - schedule.amplitudes.max())}
    if "width" in d.vary:
        margins["width_low_s"] = float(schedule.widths.min() - config.width_range[0])
        margins["width_high_s"] = float(config.width_range[1] - schedule.widths.max())
    if len(schedule.onsets) > 1:
        gaps = np.diff(schedule.onsets)
        margins["onset_interval_s"] = float(gaps.min() - 1.0 / config.max_frequency)
        margins["off_interval_s"] = float((gaps - schedule.widths[:-1]).min() - config.min_interval)
    if config.max_charge is not None:
        margins["charge_C"] = float(config.max_charge - charge)
    names = [n for n, k in (("sr", "k_sr"), ("fc", "k_fc")) if p[k] > 0.0]
    fatigue = {}
    if names:
        library, settings, _ = problem.shared
        out = parallel.native_for(library).run(settings, times, d.schedule(x).v_ext_steps(), outputs=names)
        fatigue = {n: np.asarray(out).reshape(len(times), -1)[:, i] for i, n in enumerate(names)}
    return Plan(schedule, times, target, f, float(np.sqrt(np.mean((f - target) ** 2))), problem.cost(x), charge,
                sol.iterations, problem.runs, time.perf_counter() - t_start, sol.message, margins, rest, sol.solver,
                fatigue)


def _memory(p: dict) -> float:
    """How long a pulse's effect lasts without fatigue: calcium decays at k_rec and the
    mechanics at (stiffness)/(viscosity); after MEMORY_DECAYS of the slower time constant the
    rest is below e^-MEMORY_DECAYS of it."""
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


def _plateau(force_of, times, make, values) -> np.ndarray:
    """The steady force (mean over the last fifth) of constant trains make(v) for each v,
    made non-decreasing."""
    late = times > times[-1] - 0.2 * (times[-1] - times[0])
    return np.maximum.accumulate([float(np.mean(force_of(make(v))[late])) for v in values])


def _wanted(p, target, times, onsets) -> np.ndarray:
    """Per onset: the largest target within LOOKAHEAD after its delayed onset."""
    return np.array([float(np.max(target[(times >= t + p["t_0"]) & (times <= t + p["t_0"] + LOOKAHEAD)],
                                  initial=0.0)) for t in onsets])


def _invert(wanted, plateau, values) -> np.ndarray:
    """The value whose steady force is `wanted`, at least the first that gives a force above
    rest (just above the threshold a pulse lowers the force: a start there has the wrong slope)."""
    first = values[int(np.argmax(plateau > 0.0))] if (plateau > 0.0).any() else values[-1]
    return np.maximum(np.interp(wanted, plateau + np.arange(len(plateau)) * 1e-15, values), first)


def _start(p, target, times, onsets, config, force_of) -> Schedule:
    """The start: the pulses the target wants force from (its largest value within LOOKAHEAD
    after the delayed onset is above 0), each with the amplitude (or, where only the width
    varies, the width) whose steady force on a constant train equals that target (a table of
    12 trains), kept above the threshold. With only the timing varied, the pulses are placed
    at the rate whose steady force equals the target (rate coding, a table of 12 rates)."""
    lo, hi = config.amplitude
    level = hi if config.level is None else config.level
    n = len(onsets)
    width = np.full(n, config.width)
    if config.vary == ("timing",):
        return _start_rates(p, target, times, config, force_of, level)
    if "amplitude" in config.vary:
        levels = np.linspace(lo, hi, 12)
        plateau = _plateau(force_of, times, lambda a: Schedule(onsets, width, np.full(n, a)), levels)
        wanted = _wanted(p, target, times, onsets)
        a = np.clip(np.maximum(_invert(wanted, plateau, levels), 1.02 * threshold_amplitude(p, config.width)), lo, hi)
        on = wanted > 0.0
        return Schedule(onsets[on], width[on], a[on])
    amp = np.full(n, level)
    if "width" in config.vary:
        low = min(1.02 * float(threshold_width(p, level)), config.width_range[1])
        widths = np.linspace(low, min(config.width_range[1], 1.0 / config.frequency - config.min_interval), 12)
        plateau = _plateau(force_of, times, lambda w: Schedule(onsets, np.full(n, w), amp), widths)
        wanted = _wanted(p, target, times, onsets)
        width = _invert(wanted, plateau, widths)
    else:
        wanted = _wanted(p, target, times, onsets)
    on = wanted > 0.0
    return Schedule(onsets[on], width[on], amp[on])


def _start_rates(p, target, times, config, force_of, level) -> Schedule:
    t_end = float(times[-1]) - p["t_0"]
    rates = np.geomspace(2.0, config.max_frequency, 12)

    def train(rate):
        on = np.arange(0.0, t_end, 1.0 / rate)
        return Schedule(on, np.full(len(on), config.width), np.full(len(on), level))
    plateau = _plateau(force_of, times, train, rates)
    onsets, t = [], 0.0
    while t <= t_end:
        want = float(_wanted(p, target, times, np.array([t]))[0])
        if want > 0.0:
            onsets.append(t)
            t += 1.0 / _invert(np.array([want]), plateau, rates)[0]
        else:
            t += 1.0 / config.max_frequency
    on = np.array(onsets)
    return Schedule(on, np.full(len(on), config.width), np.full(len(on), level))
