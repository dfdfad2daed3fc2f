"""Parameter identification, as in the paper: electrical stage from current, the rest from force.

The start values come from the data: initial.py (R_in, C, R_ex fitted to recorded current,
t_0 from the measured lag between stimulus and force onset, the SR store's k_sr from the
first pulse) and scales.py (f_max, the viscosity, the calcium recovery and a_c2 from the
twitch and the tetanus), so a fit starts near the muscle it is given, whatever its size.
The fitted parameters minimise the joint, per-trial weighted squared force error
(problem.py, each trial's baseline held to its resting tension) on scaled parameters
(entries.py: log where the lower bound is positive): search.py screens the box around the
start, then runs local searches (TRF, or SLSQP) from the best points within a time budget. Every
model run goes through the batch library (one C call per run, native.NativeModel), at a
tolerance the data's noise allows; the final residuals are computed at the default
accuracy. The screen, the local searches, or with fewer searches than workers the
finite-difference gradient columns, run in parallel (parallel.Pool: local processes or a
Dask cluster); the result does not depend on the number of workers. trust.py judges the
result.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from muscle_fmu import parallel
from muscle_fmu.fit.entries import PARAMETER_NAMES, check_names, make_entry, threshold_voltage
from muscle_fmu.fit.initial import FATIGUE, MECHANISMS, add_fatigue, dead_time_from_lag, fit_electrical
from muscle_fmu.fit import (activation, baseline, buffer, depression, ding, lengths, mechanism, potentiation, repair,
                            responses, scales, search, trust, warm, watch, work)
from muscle_fmu.fit.baseline import Baseline
from muscle_fmu.fit.problem import Problem, fit_tolerance, held_note, score, trial_weights
from muscle_fmu.fit.trials import Trial, pulse_onsets
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import check_values
from muscle_fmu.model.variables import defaults

# t_0 starts at the measured onset lag, as in the paper, and is refined: held at the lag, the
# lag's 1-2 ms error biased f_max, a_c2 and alpha by 2-5 standard errors on the synthetic
# population (benchmarks/bench_population.py), fitted they are within 2
DEFAULT_FITTED = ["f_max", "c_0", "k_s0", "alpha", "a_c2", "a_mc1", "t_0"]


@dataclass
class FitConfig:
    fitted: list[str] = field(default_factory=lambda: list(DEFAULT_FITTED))
    per_trial: list[str] = field(default_factory=list)
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    base: dict[str, float] = field(default_factory=dict)   # settings for every trial (e.g. k_l)
    starts: int = 4                # local searches: from the data's start and the best screened points
                                   # (0 with `start`: from that start alone)
    screen: int = 256              # points of the Sobol screen (0: none)
    budget: float | None = None    # s: the whole fit's time budget (it ends at its best point so far)
    deadline: float | None = None  # time.time() the budget ends at (identify sets it once for all stages)
    method: str = "auto"           # the local search: slsqp | trf (search.METHODS) | auto: trf (by
                                   # measurement, local_method)
    dt: float = 5e-4
    seed: int = 0
    progress: bool = True
    rtol: float | None = None      # the integrator's during the fit; None: from the data's noise
    weights: str = "range"         # how trials count in a joint fit: range | noise | none
    work_weight: float = 0.0       # > 0: the net work of each stimulated cycle of a cycling length is
                                   # fitted beside the force, at this weight (fit/work.py)
    fatigue: str | None = None     # also fit a fatigue mechanism: store | capacity | auto (the data's choice)
    activation: str = "off"        # the activation stage (tau_act): off | on | auto (the cost's choice) |
                                   # smooth (the lag the data's ripple asks for)
    buffer: str = "off"            # the calcium buffer (k_buf, Ca_buf, tau_buf): off | on | auto (the cost's choice)
    slow_buffer: str = "off"       # the slow calcium buffer (k_buf2, Ca_buf2, tau_buf2): off | on | auto
    potentiation: str = "off"      # the capacity as a potentiation (k_fc, tau_fc, g_fc): off | on | auto
    start_per_trial: list[dict[str, float]] = field(default_factory=list)   # ... with these per-trial values
    start: dict[str, float] = field(default_factory=dict)   # one more local search from here (another
                                                            # fit's optimum; shared parameters)
    baseline: str = "auto"         # baseline.CHOICES: rest, drift, step, step+drift, or auto (the data's choice)
    baseline_forms: list[str] | None = None   # one form per trial, as another fit chose them (wins over baseline)
    offset_margin: float | None = None   # N an offset may move from the resting tension (None: 3 noise levels)
    auto: bool = False             # --fit auto: hold what the data do not determine, and fit again
    ding: bool = True              # also fit the Ding 2003 force model to the same trials (ding.py)
    workers: int | None = None     # None: every core
    scheduler: str | None = None   # a Dask scheduler address instead of local processes
    notes: list[str] = field(default_factory=list)   # what the command chose to fit and why (default_fitted)
    at_resolution: list[str] = field(default_factory=list)   # held at what the sampling resolves (c_0: one
                                                         # sample; trials with no passive motion)
    retry: dict = field(default_factory=dict)   # the search to fit again with where this one fails
                                                # (search_defaults: the general one, where it chose IMPOSED's)
    warm: warm.Start | None = None   # --warm-start: one more search from another fit's optimum, in its form


@dataclass
class FitResult:
    parameters: dict[str, float]
    fitted: list[str]
    per_trial: list[dict[str, float]]
    offsets: list[float]
    rmse: list[float]
    r2: list[float]
    stderr: dict[str, float]
    at_bound: list[str]
    model_runs: int
    seconds: float
    cost: float
    times: list[np.ndarray]
    measured: list[np.ndarray]
    predicted: list[np.ndarray]
    t0_from_lag: float | None = None
    fit_rtol: float = 0.0       # the integrator's tolerance during the fit
    weights: list[float] = field(default_factory=list)   # per trial, in the joint cost
    weighting: str = "none"
    drifts: list[float] = field(default_factory=list)    # N/s per trial (baseline "drift")
    baseline: str = "auto"
    baselines: list[Baseline] = field(default_factory=list)   # per trial: form, offset, step, tau, drift
    baseline_forms: list[str] = field(default_factory=list)
    baseline_costs: list[dict] = field(default_factory=list)  # --baseline auto: each candidate's squared error
    tails: list[str] = field(default_factory=list)     # per trial: why it has no relaxed tail ("" if it has)
    stims: list[float] = field(default_factory=list)   # per trial: the first stimulus [s]
    margins: list[float] = field(default_factory=list)   # N each offset could move
    verdict: trust.Verdict = field(default_factory=trust.Verdict)
    correlation: list[list[float]] = field(default_factory=list)   # of the fitted numbers, in `fitted` order
    held: dict[str, float] = field(default_factory=dict)  # --fit auto: what it held, at what value
    search: search.SearchReport = field(default_factory=search.SearchReport)
    ding: ding.DingFit | None = None      # the Ding 2003 baseline fitted to the same trials
    fatigue: mechanism.Choice | None = None   # --fatigue auto: what was chosen, and why
    activation: activation.Choice | None = None   # --activation auto: whether the stage was kept, and why
    buffer: buffer.Choice | None = None           # --buffer auto: whether the buffer was kept, and why
    slow_buffer: buffer.Choice | None = None      # --slow-buffer auto: likewise the slow buffer
    potentiation: buffer.Choice | None = None     # --potentiation auto: likewise the potentiation
    long_trains: int = 0           # trials with a train of >= LONG_TRAIN pulses
    long: list[bool] = field(default_factory=list)   # per trial: whether its train is that long
    tiring: list[str] = field(default_factory=list)   # of those, the ones that end below a fit without fatigue
    stopped: str = ""              # why the fit ended before its searches did (the budget), "" if it did not
    settings: dict[str, float] = field(default_factory=dict)   # the inputs --set gave every run (amplitude)
    warm: warm.Choice | None = None   # --warm-start: which start was kept, and why


def identify(trials: list[Trial], fmu, config: FitConfig | None = None) -> FitResult:
    """Fit the trials together through the FMU's batch library."""
    config = config or FitConfig()
    if config.deadline is None:
        config = dataclasses.replace(config, deadline=watch.deadline(config.budget))
    watch.start(config.progress, config.budget)
    if config.warm is not None:
        return warm.choose(trials, parallel.library_bytes(fmu), config, fit_retrying, fit)
    return fit_retrying(trials, parallel.library_bytes(fmu), config)


def fit_retrying(trials: list[Trial], library: bytes, config: FitConfig) -> FitResult:
    """fit_any, and where it fails with a search config.retry widens, again with that one."""
    result = fit_any(trials, library, config)
    if result.verdict.status != "failed" or not config.retry or result.stopped:
        return result
    return _wider(trials, library, config, result)


def _wider(trials: list[Trial], library: bytes, config: FitConfig, failed: FitResult) -> FitResult:
    """The fit again with config.retry's search (a screen and several local searches) where the
    one local search chosen for imposed-length trials failed; the lower cost is kept. (GMe2's
    quick releases alone: one search from the data's start ended with R2 -1.1, the screen and four
    searches at cost 7099 N^2 with every trial followed.)"""
    wider = fit_any(trials, library, dataclasses.replace(config, retry={}, **config.retry))
    kept = wider if wider.cost < failed.cost else failed
    kept.seconds, kept.model_runs = failed.seconds + wider.seconds, failed.model_runs + wider.model_runs
    search = ", ".join(f"{k} {v}" for k, v in config.retry.items())
    outcome = "kept" if kept is wider else "no better, the first kept"
    kept.verdict.warnings.append(
        f"the one local search from the data's start failed ({failed.verdict.reason}); fitted again with "
        f"{search}: {outcome}, cost {wider.cost:.4g} against {failed.cost:.4g}")
    return kept


def default_fitted(trials: list[Trial], base: dict) -> tuple[list[str], list[str], list[str]]:
    """What identify fits when --fit does not say: DEFAULT_FITTED, and what imposed-length
    trials determine beyond it (lengths.choose, depression.choose), less what --set holds and
    what they cannot see; that (held: FitConfig.at_resolution); and the notes."""
    extra, held, notes = lengths.choose(trials, {**defaults(), **base})
    more, said = depression.choose(trials, {**defaults(), **base})
    extra, notes = extra + more, notes + said
    held = [n for n in held if n not in base]
    names = [n for n in DEFAULT_FITTED + extra if n not in base and n not in held]
    return names, held, notes


# What the identify command does by default where every trial's length is imposed (a
# servomotor rig, one preparation; cli.cmd_identify applies search_defaults, FitConfig keeps
# the general ones): chosen on rat GMe1 and judged on GMe2, held out (docs/identification.md)
IMPOSED = {
    # the passive force (f_pe) is the model's account of the resting tension at each length; a
    # stepped baseline took it over (GMe1: SSC predicted 5.11 % with auto, 4.94 % with rest)
    "baseline": "rest",
    # one rig's trials share one noise level (GMe1 0.25-0.48 mN) but not one range (1.5-15 N):
    # by range the short trains that the model makes too weak (no activation dynamics) pulled
    # the fit (SSC 5.88 %; unweighted 4.94 %)
    "weights": "none",
    # the data give every start (force-length from the isometric peaks, k_s0 from the quick
    # releases, a_mc2 from the speeds): one local search from there reached the committed
    # fits' figures on GMe1 (51 s on 1 worker) where the screen and 4 searches took minutes
    "starts": 1,
    "screen": 0,
    # Ding 2003 is an isometric force model: no yardstick at a moving length
    "ding": False,
}
DEFAULTS = {"baseline": "auto", "weights": "range", "starts": 4, "screen": 256, "ding": True}


def search_defaults(trials: list[Trial], given: dict) -> tuple[dict, list[str]]:
    """The search's settings: what the user gave (not None), else IMPOSED where every trial's
    length is imposed, else DEFAULTS; and a note of what the data chose."""
    imposed = bool(trials) and all(tr.length is not None for tr in trials)
    chosen = {k: (given[k] if given.get(k) is not None else (IMPOSED if imposed else DEFAULTS)[k]) for k in DEFAULTS}
    by_data = [k for k in IMPOSED if imposed and given.get(k) is None]
    notes = [f"chosen for trials at an imposed length: {', '.join(f'{k} {chosen[k]}' for k in by_data)} "
             "(docs/identification.md; give them to override)"] if by_data else []
    if "starts" in by_data and "screen" in by_data:
        chosen["retry"] = {k: DEFAULTS[k] for k in ("starts", "screen")}
    return chosen, notes


def fit_any(trials: list[Trial], library: bytes, config: FitConfig) -> FitResult:
    """One fit as the config asks: with the slow buffer, the calcium buffer, the activation stage and
    the fatigue mechanism the data support, with what they do not determine held (--fit auto), or plain."""
    for flag, value in (("--buffer", config.buffer), ("--slow-buffer", config.slow_buffer),
                        ("--potentiation", config.potentiation)):
        if value not in buffer.CHOICES:
            raise ModelError(f"{flag} {value}: expected one of {', '.join(buffer.CHOICES)}")
    potentiation.refuse_offset(config)
    if config.potentiation != "off":
        potentiation.refuse(config)
    if config.potentiation == "auto":    # the outermost choice: tried on the fit every other choice made
        _refuse_smooth(config, "--potentiation", "the potentiation")
        return buffer.choose(trials, library, config, fit_any, potentiation.stage_for(config))
    if config.potentiation == "on":
        config = buffer.with_buffer(dataclasses.replace(config, potentiation="off"), potentiation.stage_for(config))
    if config.slow_buffer == "auto":     # the outer choice: tried on the fit every other choice made
        _refuse_smooth(config, "--slow-buffer", "the slow buffer")
        return buffer.choose(trials, library, config, fit_any, buffer.SLOW)
    if config.slow_buffer == "on":
        config = buffer.with_buffer(dataclasses.replace(config, slow_buffer="off"), buffer.SLOW)
    if config.buffer == "auto":
        _refuse_smooth(config, "--buffer", "the buffer")
        return buffer.choose(trials, library, config, fit_any)
    if config.buffer == "on":
        config = buffer.with_buffer(config)
    if config.activation not in activation.CHOICES:
        raise ModelError(f"--activation {config.activation}: expected one of {', '.join(activation.CHOICES)}")
    if config.activation == "smooth":
        return activation.smooth(trials, library, config, _fit_fatigue)
    if config.activation == "auto":
        return activation.choose(trials, library, config, _fit_fatigue)
    if config.activation == "on" and "tau_act" not in config.fitted:
        config = dataclasses.replace(config, fitted=config.fitted + activation.NAMES)
    return _fit_fatigue(trials, library, config)


def _refuse_smooth(config: FitConfig, flag: str, what: str) -> None:
    """A stage's auto choice (a buffer's, the potentiation's) refines the fit without it; a lag held
    by --activation smooth was chosen without it, so the two do not combine."""
    if config.activation == "smooth":
        raise ModelError(f"{flag} auto refines the fit without {what} by a local search, and --activation "
                         f"smooth holds a lag chosen without it: give {flag} on, or --activation auto")


def _fit_fatigue(trials: list[Trial], library: bytes, config: FitConfig) -> FitResult:
    """fit_any below the activation's choice: the fatigue mechanism, --fit auto, or plain."""
    if config.fatigue == "auto":
        return mechanism.choose(trials, library, config, fit_auto if config.auto else fit)
    if config.fatigue in MECHANISMS:
        return mechanism.nested(trials, library, config, fit_auto if config.auto else fit)
    return fit_auto(trials, library, config) if config.auto else fit(trials, library, config)


AUTO_ROUNDS = 4


def fit_auto(trials: list[Trial], library: bytes, config: FitConfig) -> FitResult:
    """Fit; hold the shared parameter the data determine least (largest relative standard
    error among those trust.judge calls undetermined) at its fitted value and fit the rest
    again, one at a time, until all are determined (at most AUTO_ROUNDS): the others of a
    correlated group often become determined once one is held."""
    result, held, seconds, runs = fit(trials, library, config), {}, 0.0, 0
    for _ in range(AUTO_ROUNDS):
        seconds, runs = seconds + result.seconds, runs + result.model_runs
        drop = [label for label in result.verdict.undetermined if "[" not in label]
        if not drop or len(config.fitted) <= 1 or result.stopped:
            break
        worst = max(drop, key=lambda n: result.stderr[n] / max(abs(result.parameters[n]), 1e-300))
        held[worst] = result.parameters[worst]
        config = dataclasses.replace(config, fitted=[n for n in config.fitted if n not in held],
                                     base={**config.base, **held}, baseline_forms=result.baseline_forms)
        result = fit(trials, library, config)
    else:
        seconds, runs = seconds + result.seconds, runs + result.model_runs
    result.held, result.seconds, result.model_runs = held, seconds, runs
    return result


def _each_task(shared, group: list[Trial]) -> FitResult | str:
    library, config = shared
    try:
        return fit_retrying(group, library, config)
    except ModelError as e:          # one bad recording does not stop the study
        return f"{group[0].file if len(group) == 1 else 'group'}: {e}"


def identify_each(groups: list[list[Trial]], fmu, config: FitConfig | None = None) -> list[FitResult | str]:
    """Fit every group of trials (a recording, or an animal's recordings) on its own, the
    groups spread over the workers (each fit then runs on one): a FitResult per group, or
    the error message of a group that could not be fitted."""
    config = config or FitConfig()
    inner = dataclasses.replace(config, workers=1, scheduler=None, progress=False)
    with parallel.Pool((parallel.library_bytes(fmu), inner), config.workers, config.scheduler) as pool:
        bar = parallel.Progress("fit each group", len(groups), config.progress)
        out = pool.map(_each_task, groups, bar)
        bar.close()
    return out


def _per_trial(trials: list[Trial], config: FitConfig) -> list[str]:
    per_trial = list(config.per_trial)
    gate_only = any("stim" in tr.data and not tr.amplitude_known for tr in trials)
    if gate_only and "amplitude" not in per_trial and "amplitude" not in config.base:
        per_trial.append("amplitude")          # a gate gives timing, not amplitude: fit it per trial
    return per_trial


def _start_values(trials: list[Trial], library: bytes, config: FitConfig, per_trial: list[str]
                  ) -> tuple[dict, list[str]]:
    """Every parameter's start: the table's, --set, the electrical stage and the data's scales
    (within the user's bounds), checked as a whole; and the notes of scales.py."""
    check_values(config.base)   # the combination is checked once the data's scales are in
    params = {**defaults(), **config.base}
    params.update(fit_electrical(trials, params))
    movable = {n for n in config.fitted if n not in config.base and n not in per_trial}
    params.update(lengths.starts(trials, params, movable))   # before the scales: they run the model
    params.update(depression.starts(trials, params, movable))
    held = "c_0" in config.at_resolution and "c_0" not in config.base and "c_0" not in movable
    if held:
        params["c_0"] = scales.c_0_at_rest(trials, params, config.dt)
    params.update(activation.starts(params, movable))
    estimates, notes = scales.from_data(trials, params, library, config.dt, movable)
    if held:
        notes.append(f"held: c_0 = {params['c_0']:.4g} N.s/m (c_0/k_s0: one sample interval)")
    for name, value in estimates.items():
        lo, hi = config.bounds.get(name, (-math.inf, math.inf))
        params[name] = min(max(value, lo), hi)      # the user's bounds win over the data's estimate
    if any(n in movable for n in (*buffer.NAMES, *buffer.SLOW_NAMES, *potentiation.NAMES)):
        params = repair.consistent(params, movable, notes)     # their starts run the model: a start it can run
    for start in (buffer.starts, buffer.slow_starts, potentiation.starts):   # from the scales' start; the slow one with the buffer's
        for name, value in start(trials, params, library, movable).items():
            lo, hi = config.bounds.get(name, (-math.inf, math.inf))
            params[name] = min(max(value, lo), hi)
    if trials and all(tr.length is not None for tr in trials):
        params["mechanics"] = 1.0    # every run is at an imposed length (trials.stimulation): so is the fit
    return repair.consistent(params, movable, notes), notes


def _entries(trials: list[Trial], params: dict, config: FitConfig, per_trial: list[str], store: list[str]):
    floors = {"c_0": scales.c_0_floor(trials, params, config.dt)}     # mechanics the data can resolve
    entries = [make_entry(n, None, max(params[n], 1.5 * floors[n]) if n in floors and n not in config.bounds
                          else params[n], config.bounds, floors.get(n)) for n in config.fitted
               if n not in per_trial and n not in store]
    for j, tr in enumerate(trials):
        for n in per_trial:
            if n not in tr.settings:
                floor = 1.001 * threshold_voltage(params, min(tr.pulse_widths())) \
                    if n == "amplitude" and tr.pulse_widths() else None
                start = max(params[n], 1.5 * floor) if floor else params[n]   # short pulses need more
                entries.append(make_entry(n, j, start, config.bounds, floor))
    return entries


def _dead_time(problem: Problem, config: FitConfig) -> float | None:
    """t_0 from the onset lag: the start of a fitted t_0, or the value it is held at."""
    lag = None if "t_0" in config.base else dead_time_from_lag(problem)
    if lag is not None:
        lag = max(lag, 0.0)
        e = next((e for e in problem.entries if e.name == "t_0"), None)
        if e is None:
            problem.params["t_0"] = lag       # held at the lag
        else:
            e.start = min(max(lag, e.lo), e.hi)
    return lag


def local_method(method: str) -> str:
    """--method auto: least_squares' TRF, on every kind of trial. At an imposed length the
    synthetic rat-like preparation reaches the noise floor with it (cost 0.117 N^2 from the
    data's start, where SLSQP stops at 29.4). On the isometric bench SLSQP used to be faster
    (workloopR 2-4x), but only while TRF's difference step was least_squares' 1.5e-8 at z = 0;
    with trf_step it is TRF: the synthetic 3 s pair 3.6 s against 8-10 s, the workloopR
    twitch + tetanus 2.0 s against 6.1 s, the synthetic population's median fit 1.9 s against
    4.1 s, at the same or a lower cost (docs/identification.md has the table)."""
    return "trf" if method == "auto" else method


def fit(trials: list[Trial], library: bytes, config: FitConfig) -> FitResult:
    config = dataclasses.replace(config, method=local_method(config.method))
    work.check_weight(config.work_weight)
    for names, what in ((config.fitted, "--fit"), (config.per_trial, "--per-trial"), (config.base, "--set"),
                        (config.bounds, "--bounds")):
        check_names(names, what)
    t_start = time.perf_counter()
    w = watch.current()
    w.stopped = ""                 # each fit says whether it was stopped (nested fits share one deadline)
    w.enter(f"start values from the data ({len(trials)} trial{'s' if len(trials) > 1 else ''})")
    per_trial = _per_trial(trials, config)
    params, notes = _start_values(trials, library, config, per_trial)
    problem = Problem(trials, params, _entries(trials, params, config, per_trial, FATIGUE), library, config.dt,
                      config.baseline_forms or config.baseline, config.offset_margin)
    fatigue = _fatigue_names(config)
    if fatigue:
        add_fatigue(problem, config.bounds, fatigue)
    lag = _dead_time(problem, config)
    problem.rtol = config.rtol if config.rtol is not None else fit_tolerance(problem)
    problem.weights = trial_weights(problem, config.weights)
    problem.set_work_weight(config.work_weight)
    w.enter(f"fit of {len(problem.entries)} numbers to {len(trials)} trials", problem)
    problem.sse(np.zeros(len(problem.entries)))    # the data's start: the best point so far until a better one
    problem.deadline = config.deadline if config.deadline is not None else watch.deadline(config.budget)
    with parallel.Pool(problem, config.workers, config.scheduler) as pool:
        screened = search.screen(problem, config.screen, config.seed, pool)
        given = [_given_start(problem, config.start, config.start_per_trial)] if config.start else []
        own = [np.zeros(len(problem.entries))] if config.starts > 0 or not given else []   # 0: the given start alone
        starts = own + given + [z for _, z in screened[:max(config.starts - 1, 0)]]
        z, cost, runs, report = search.run_starts(problem, config, starts, pool)
        if w.stopped and problem.best[0] < cost:      # stopped: the best point seen anywhere (the screen's)
            cost, z = problem.best
        costs = []
        if problem.auto and not w.stopped:
            z, cost, more, costs = _narrow_baseline(problem, config, z, cost, pool)
            runs += more
    report.screened = len(screened)
    fit_rtol, problem.rtol = problem.rtol, 0.0     # the reported residuals: at the default accuracy
    problem.deadline = math.inf                    # the result is computed whole, budget or not
    w.enter("result: residuals and standard errors")
    if not math.isfinite(cost):                    # the budget ran out before the search's first run
        cost = problem.sse(z)
    result = _result(problem, z, cost, runs + problem.runs, time.perf_counter() - t_start)
    result.stopped = w.stopped
    result.settings = {n: float(v) for n, v in config.base.items() if n not in PARAMETER_NAMES}
    if w.stopped:
        result.verdict.warnings.append(f"stopped early: {w.stopped}; the parameters are the best point so far, "
                                       "not an optimum (a larger --budget, or none, lets the fit finish)")
    result.t0_from_lag, result.fit_rtol = lag, fit_rtol
    result.weights, result.weighting = list(problem.weights), config.weights
    result.baseline, result.margins, result.search = config.baseline, list(problem.margins), report
    result.baseline_costs = costs
    result.verdict.warnings += config.notes + notes + problem.notes + _work_notes(problem, trials, result.predicted)
    if config.baseline == "auto" and config.baseline_forms:     # the forms auto chose, given again
        result.verdict.warnings += [held_note(tr, spec) for tr, spec in zip(trials, problem.specs)
                                    if not spec.stepped]
    for tr, t, f, m, own in zip(trials, result.times, result.measured, result.predicted, result.per_trial):
        result.verdict.warnings += responses.of_trial(tr, {**result.parameters, **tr.settings, **own}, t, f, m)
    ends = _train_ends(problem)
    result.long = [e is not None for e in ends]
    result.long_trains = sum(result.long)
    if not fatigue and not any(problem.params.get(n, 0.0) > 0.0 for n in ("k_sr", "k_fc")):
        hints = trust.fatigue_hint([tr.name for tr in trials], result.times, result.measured, result.predicted, ends)
        result.tiring = [name for name, _ in hints]
        result.verdict.warnings += [text for _, text in hints]
    if config.ding and not w.stopped:
        w.enter("the Ding 2003 baseline")
        result.ding = ding.fit(problem)
        result.verdict.warnings += trust.against_baseline([tr.name for tr in trials], result.r2, result.ding.r2)
    return result


def _work_notes(problem: Problem, trials: list[Trial], predicted: list[np.ndarray]) -> list[str]:
    """With --work-weight: each cycling trial's net work per stimulated cycle, measured and fitted."""
    if not problem.work_weight > 0.0:
        return []
    return [f"{tr.name}: net work per stimulated cycle [mJ] (--work-weight {problem.work_weight:g}): measured "
            + " ".join(f"{1e3 * w:.3f}" for w in terms.measured) + "; fitted "
            + " ".join(f"{1e3 * w:.3f}" for w in terms.fitted(m))
            for tr, terms, m in zip(trials, problem.work, predicted) if terms is not None]


def _narrow_baseline(problem: Problem, config: FitConfig, z, cost: float, pool):
    """--baseline auto: the fit ran with each trial's most general form; at its optimum each
    trial takes the form the data support (baseline.choose), and where that is another form
    the fit is refined from there by one local search. Returns (z, cost, worker runs, the
    candidates' squared errors per trial)."""
    models = problem.predict(z)
    problem.follow_dead_time(z)
    chosen, costs = [], []
    for (_, f), m, spec, tau in zip(problem.data, models, problem.specs, problem.taus):
        form, c = baseline.choose(spec, f - m, m, tau)
        chosen.append(form)
        costs.append(c)
    problem.auto = False
    if chosen == problem.forms:
        return z, cost, 0, costs
    problem.forms = chosen
    z, cost, runs, _ = search.run_starts(problem, dataclasses.replace(config, progress=False), [z], pool)
    return z, cost, runs, costs


def _given_start(problem: Problem, values: dict, per_trial: list[dict] | None = None) -> np.ndarray:
    """config.start as a point in the scaled coordinates: the shared entries it names, the
    per-trial ones from `per_trial` (one dict per trial, e.g. a previous fit's), the others
    at their data start; clipped to the box."""
    def value(e):
        if e.trial is None:
            return values.get(e.name)
        return per_trial[e.trial].get(e.name) if per_trial and e.trial < len(per_trial) else None
    out = []
    for e in problem.entries:
        v = value(e)
        out.append(0.0 if v is None else e.to_z(min(max(v, e.lo), e.hi)))
    return np.array(out)


LONG_TRAIN = 20     # pulses: a train long enough to show fatigue


def _train_ends(problem: Problem) -> list[tuple[float, float] | None]:
    """When each trial's first and last pulse reach the muscle (onset + t_0), for trains of
    at least LONG_TRAIN pulses; None otherwise."""
    ends = []
    for tr in problem.trials:
        settings = {**problem.params, **tr.settings}
        onsets = pulse_onsets(tr, settings)
        ends.append((onsets[0] + settings["t_0"], onsets[-1] + settings["t_0"]) if len(onsets) >= LONG_TRAIN
                    else None)
    return ends


def _fatigue_names(config: FitConfig) -> list[str]:
    """The fatigue parameters fitted: the mechanism's (--fatigue store | capacity; a value
    --set gives is their start), and any listed in --fit."""
    if config.fatigue not in (None, *MECHANISMS):
        raise ModelError(f"--fatigue {config.fatigue}: expected one of {', '.join(MECHANISMS)} or auto")
    names = list(MECHANISMS.get(config.fatigue, []))
    return names + [n for n in FATIGUE if n in config.fitted and n not in names]


def causes(problem: Problem, fits: list[np.ndarray], baselines: list[Baseline], r2: list[float]) -> list[str]:
    """What the residual shows on each trial the fit does not follow (trust.diagnose)."""
    out = []
    models = [fit - b.curve(t, spec.t_stim) for (t, _), fit, b, spec in zip(problem.data, fits, baselines,
                                                                           problem.specs)]
    rests = [(trust.level_before(t, f, spec.t_stim), trust.level_before(t, m, spec.t_stim))
             for (t, f), m, spec in zip(problem.data, models, problem.specs)]
    ratios = trust.amplitude_ratios([tr.name for tr in problem.trials], [f for _, f in problem.data], models, rests)
    for (t, f), fit, model, spec, form, r, ratio in zip(problem.data, fits, models, problem.specs, problem.forms,
                                                        r2, ratios):
        if r >= trust.R2_WARN:
            out.append("")
            continue
        evidence = trust.Evidence(t, f, fit, model, form, spec.tail.note, spec.t_stim,
                                  spec.t_relax - baseline.RELAX_MIN, ratio)
        out.append(trust.diagnose(evidence))
    return out


def _result(problem: Problem, z, cost, runs, seconds) -> FitResult:
    predicted, baselines = problem.fitted(z)
    shared, per = problem.values(z)
    rmse, r2 = map(list, zip(*(score(f, m) for (_, f), m in zip(problem.data, predicted))))
    se_z, corr = trust.covariance(problem, z)
    problem.follow_dead_time(z)     # the Jacobian left the step baselines at a perturbed t_0
    labels = [e.label(problem.trials) for e in problem.entries]
    stderr, at_bound, values = {}, [], {}
    for e, zi, s, label in zip(problem.entries, z, se_z, labels):
        stderr[label] = float(e.stderr(float(zi), s))
        values[label] = float(e.to_p(float(zi)))
        span = e.to_z(e.hi) - e.to_z(e.lo)
        if min(zi - e.to_z(e.lo), e.to_z(e.hi) - zi) < 1e-3 * span:
            at_bound.append(label)
    parameters = {n: float(shared[n]) for n in PARAMETER_NAMES}
    verdict = trust.judge(labels, values, stderr, corr, at_bound, [tr.name for tr in problem.trials], r2,
                          causes(problem, predicted, baselines, r2))
    return FitResult(parameters, labels, per, [b.offset for b in baselines], rmse, r2, stderr, at_bound, runs,
                     seconds, cost, [t for t, _ in problem.data], [f for _, f in problem.data], predicted,
                     drifts=[b.drift for b in baselines], verdict=verdict, baselines=baselines,
                     baseline_forms=list(problem.forms), tails=[s.tail.note for s in problem.specs],
                     stims=list(problem.stims),
                     correlation=[[float(c) for c in row] for row in corr])
