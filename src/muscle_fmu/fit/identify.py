"""Parameter identification, as in the paper: electrical stage from current, the rest from force.

Stage 1 fits R_in, C, R_ex to recorded current (closed-form RC model,
scipy least_squares). Stage 2 takes t_0 from the measured lag between
stimulus and force onset, then fits the remaining parameters by SLSQP on the
summed squared force error, on scaled parameters (log where the lower bound
is positive), from several starts. Every model run goes through the batch
library (one C call per run, native.NativeModel), at a tolerance the data's
noise allows; the final residuals are computed at the default accuracy. The
starts, or with fewer starts than workers the finite-difference gradient
columns, run in parallel (parallel.Pool: local processes or a Dask cluster);
the result does not depend on the number of workers. A per-trial force offset
is eliminated in closed form (the recorded baseline is not the model's rest).
"""
from __future__ import annotations

import copy
import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares, minimize
from threadpoolctl import threadpool_limits

from muscle_fmu import parallel
from muscle_fmu.model import equations as eq
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve
from muscle_fmu.model.stimulus import Charge
from muscle_fmu.fit.trials import Trial, resample, stimulation
from muscle_fmu.model.variables import BY_NAME, PARAMETERS

# t_0 is not fitted by default: it comes from the measured onset lag, as in the paper
DEFAULT_FITTED = ["f_max", "c_0", "k_s0", "alpha", "a_c2", "a_mc1"]
FATIGUE = ["k_sr", "tau_sr"]     # --fatigue: the SR store of the extension (docs/model.md, section 4)
FATIGUE_FIRST_PULSE = 0.1        # k_sr starts where the first pulse uses a tenth of the store
ELECTRICAL = ["R_in", "C", "R_ex"]
PARAMETER_NAMES = [v.name for v in PARAMETERS]
LOG_SPAN = 1e3        # default bounds: start / 1e3 .. start * 1e3, within the table's range
LOG_SPAN_RATE = 20.0  # alpha: the recovery rate -ln(alpha) may fall to 1/20 of its start
T0_MAX = 0.2          # s, default upper bound of the dead time
STEP0 = 0.3           # length of SLSQP's first step in scaled parameters
PENALTY = 1e3         # scaled cost of a parameter set the model refuses (the start costs <= 1)


@dataclass
class FitConfig:
    fitted: list[str] = field(default_factory=lambda: list(DEFAULT_FITTED))
    per_trial: list[str] = field(default_factory=list)
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    base: dict[str, float] = field(default_factory=dict)   # settings for every trial (e.g. k_l)
    starts: int = 4
    dt: float = 5e-4
    seed: int = 0
    progress: bool = True
    rtol: float | None = None      # the integrator's during the fit; None: from the data's noise
    weights: str = "range"         # how trials count in a joint fit: range | noise | none
    fatigue: bool = False          # also fit the fatigue extension's k_sr and tau_sr
    workers: int | None = None     # None: every core
    scheduler: str | None = None   # a Dask scheduler address instead of local processes


@dataclass
class Entry:
    """One fitted number: a shared parameter (trial None) or a per-trial one."""
    name: str
    trial: int | None
    start: float
    lo: float
    hi: float

    @property
    def kind(self) -> str:
        """rate: alpha, scaled through k_rec = -ln(alpha); log: positive; lin: may reach 0."""
        if self.name == "alpha":
            return "rate"
        return "log" if self.lo > 0.0 else "lin"

    @property
    def log(self) -> bool:
        return self.kind == "log"

    @property
    def scale(self) -> float:
        return max(abs(self.start), (self.hi - self.lo) / 10.0, 1e-9) if self.kind == "lin" else 1.0

    def to_z(self, p: float) -> float:
        if self.kind == "rate":
            return -math.log(math.log(max(p, 1e-300)) / math.log(self.start))   # increasing in p
        return math.log(p / self.start) if self.log else (p - self.start) / self.scale

    def to_p(self, z: float) -> float:
        if self.kind == "rate":
            return self.start ** math.exp(-z)
        return self.start * math.exp(z) if self.log else self.start + z * self.scale

    def stderr(self, z: float, se_z: float) -> float:
        p = self.to_p(z)
        if self.kind == "rate":          # d alpha / dz = alpha ln(alpha)
            return abs(p * math.log(p)) * se_z
        return p * se_z if self.log else self.scale * se_z

    def label(self, trials) -> str:
        return self.name if self.trial is None else f"{self.name}[{trials[self.trial].name}]"


def check_names(names, what):
    for n in names:
        if n not in BY_NAME or BY_NAME[n].causality not in ("parameter", "input"):
            raise ModelError(f"{what}: unknown parameter '{n}'; expected one of {', '.join(PARAMETER_NAMES)}")


def default_bounds(name: str, start: float) -> tuple[float, float]:
    v = BY_NAME[name]
    if name == "t_0":
        return 0.0, max(T0_MAX, 2.0 * start)
    if name == "alpha":      # log(alpha) = -k_rec: bound the recovery rate to k_rec/20 .. 709 1/s
        return 1e-300, math.exp(math.log(start) / LOG_SPAN_RATE)
    if start > 0.0 and (v.low >= 0.0 or name == "amplitude"):   # |amplitude| is what acts
        lo, hi = start / LOG_SPAN, start * LOG_SPAN
        return max(lo, v.low), min(hi, v.high)
    width = 10.0 * max(abs(start), 1.0)
    return max(v.low, start - width), min(v.high, start + width)


def threshold_voltage(p: dict, width: float) -> float:
    """Smallest pulse amplitude that releases calcium: q_th / (C (1 - exp(-w / (R_in C))))."""
    return p["q_th"] / (p["C"] * -math.expm1(-width / (p["R_in"] * p["C"])))


def make_entry(name, trial, start, bounds, floor=None) -> Entry:
    lo, hi = bounds.get(name) or default_bounds(name, start)
    if floor is not None and name not in bounds:
        lo = max(lo, floor)     # below the threshold a pulse does nothing: no gradient to follow
    if not lo <= start <= hi:
        raise ModelError(f"bounds for {name} [{lo:g}, {hi:g}] {BY_NAME[name].unit} exclude the start "
                         f"value {start:g}")
    if lo > 0.0 and not math.isfinite(hi):
        hi = start * 1e6
    return Entry(name, trial, start, lo, hi)


class Progress:
    def __init__(self, on: bool):
        self.on, self.n, self.best, self.t0 = on, 0, math.inf, time.perf_counter()

    def update(self, cost: float, start: int, starts: int):
        self.n += 1
        self.best = min(self.best, cost)
        if self.on and self.n % 10 == 0:
            bar = "#" * (start + 1) + "-" * (starts - start - 1)
            sys.stderr.write(f"\rfit [{bar}] start {start + 1}/{starts}  model runs {self.n}  "
                             f"best SSE {self.best:.4g} N^2  {time.perf_counter() - self.t0:.1f} s ")
            sys.stderr.flush()

    def done(self):
        if self.on:
            sys.stderr.write("\n")


class Problem:
    """Residuals of all trials as a function of the scaled vector z. Picklable: it carries the
    batch library's bytes, so a worker process (or a Dask worker elsewhere) can run it."""

    def __init__(self, trials: list[Trial], params: dict, entries: list[Entry], library: bytes, dt: float):
        self.trials, self.params, self.entries, self.library = trials, params, entries, library
        self.data = [resample(tr, dt) for tr in trials]
        self.rtol = 0.0          # 0: the integrator's default accuracy
        self.runs = 0
        self.weights = [1.0] * len(trials)   # each trial's residuals are multiplied by its weight

    def sse(self, z) -> float | None:
        """Summed squared residual, or None where the model refuses the parameters."""
        try:
            return float(np.sum(self.residuals(z)[0] ** 2))
        except ModelError:
            return None

    def values(self, z) -> tuple[dict, list[dict]]:
        shared, per = dict(self.params), [dict() for _ in self.trials]
        for e, zi in zip(self.entries, z):
            (shared if e.trial is None else per[e.trial])[e.name] = e.to_p(float(zi))
        return shared, per

    def predict(self, z) -> list[np.ndarray]:
        shared, per = self.values(z)
        out = []
        for tr, (t, _), own in zip(self.trials, self.data, per):
            settings, steps = stimulation(tr, {**shared, **tr.settings, **own})
            out.append(parallel.native_for(self.library).run(settings, t, steps, rtol=self.rtol))
            self.runs += 1
        return out

    def residuals(self, z) -> tuple[np.ndarray, list[float]]:
        """Weighted force residuals with each trial's offset (mean residual) removed, and the
        offsets (the weight is constant per trial, so the offset is the plain mean)."""
        res, offsets = [], []
        for (t, f), model, w in zip(self.data, self.predict(z), self.weights):
            r = f - model
            offsets.append(float(r.mean()))
            res.append(w * (r - offsets[-1]))
        return np.concatenate(res), offsets


def fit_electrical(trials: list[Trial], params: dict) -> dict[str, float]:
    """R_in, C, R_ex from recorded voltage and current (paper, Fig. 6)."""
    use = [tr for tr in trials if "v" in tr.data and "i" in tr.data]
    if not use:
        return {}
    x0 = np.log([params[n] for n in ELECTRICAL])

    def resid(x):
        p = {**params, **dict(zip(ELECTRICAL, np.exp(x)))}
        out = []
        for tr in use:
            charge = Charge.build(p, tr.v_ext_steps)
            model = np.array([eq.current(charge.q(t), charge.voltage(t), p) for t in tr.time])
            out.append((tr.data["i"] - model) / max(np.abs(tr.data["i"]).max(), 1e-30))
        return np.concatenate(out)

    sol = least_squares(resid, x0, x_scale=1.0, xtol=1e-12, ftol=1e-12)
    return dict(zip(ELECTRICAL, map(float, np.exp(sol.x))))


def onset_level(t: np.ndarray, f: np.ndarray, before: float) -> float:
    """Fraction of the rise at which to time the onset: 10 %, or higher if the noise
    before the stimulus (5 sigma) needs it."""
    pre = f[t < before]
    rise = f.max() - (pre.mean() if len(pre) > 3 else f[0])
    noise = pre.std() if len(pre) > 3 else 0.0
    return min(0.5, max(0.1, 5.0 * noise / rise)) if rise > 0.0 else 0.1


def _crossing(t, f, before, y):
    above = np.nonzero((f > y) & (t >= before))[0]
    if not len(above):
        return None
    k = above[0]
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (t[k] - t[k - 1]) * (y - f[k - 1]) / (f[k] - f[k - 1]))


def onset(t: np.ndarray, f: np.ndarray, before: float, level: float) -> float | None:
    """Force onset after `before`: the line through the crossings of `level` and 2 x `level`
    of the rise, extrapolated back to the baseline (less dependent on the rise's speed
    than a threshold crossing)."""
    pre = f[t < before]
    base = pre.mean() if len(pre) > 3 else f[0]
    rise = f.max() - base
    if rise <= 0.0:
        return None
    t1, t2 = (_crossing(t, f, before, base + k * level * rise) for k in (1, 2))
    if t1 is None or t2 is None:
        return None
    return max(before, 2.0 * t1 - t2)


def first_stimulus(trial: Trial, settings: dict) -> float:
    if trial.v_ext_steps:
        return min(t for t, v in trial.v_ext_steps if v != 0.0)
    return settings.get("train_start", 0.0)


def dead_time_from_lag(problem: Problem) -> float | None:
    """t_0 = measured onset lag - the model's own lag with t_0 = 0 (median over trials)."""
    probe = copy.copy(problem)            # same trials and resampled data, no dead time
    probe.params = {**problem.params, "t_0": 0.0}
    probe.entries = [e for e in problem.entries if e.name != "t_0"]
    model = probe.predict(np.zeros(len(probe.entries)))
    lags = []
    for tr, (t, f), m in zip(problem.trials, problem.data, model):
        s = first_stimulus(tr, {**problem.params, **tr.settings})
        level = onset_level(t, f, s)     # the same level for data and model: no bias from noise
        a, b = onset(t, f, s, level), onset(t, m, s, level)
        if a is not None and b is not None:
            lags.append(a - b)
    return float(np.median(lags)) if lags else None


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


def first_release(problem: Problem) -> float:
    """Calcium released by the first pulse of the first trial at the start values, with
    the extension off: the peak of Ca within 3 ms of the delayed first onset."""
    shared, per = problem.values(np.zeros(len(problem.entries)))
    trial = problem.trials[0]
    settings, steps = stimulation(trial, {**shared, **trial.settings, **per[0], "k_sr": 0.0})
    t_on = first_stimulus(trial, settings) + settings["t_0"]
    t = t_on + np.linspace(0.0, 3e-3, 301)
    ca = parallel.native_for(problem.library).run(settings, t, steps, outputs=("Ca",))
    return float(np.max(ca))


def add_fatigue(problem: Problem, config: FitConfig, names=FATIGUE) -> None:
    """Append the store's parameters (k_sr, tau_sr) to the fitted set. k_sr's table default, 0,
    is "off" and has no scale to search from: unless --set gives one, it starts where the
    first pulse draws FATIGUE_FIRST_PULSE of the store."""
    have = {e.name for e in problem.entries}
    for name in names:
        if name in have:
            continue
        start = problem.params[name]
        if name == "k_sr" and not start > 0.0:
            release = first_release(problem)
            if not release > 0.0:
                raise ModelError("--fatigue: the first pulse releases no calcium at the start values, "
                                 "so the store has nothing to fit; raise amplitude or give k_sr with --set")
            start = FATIGUE_FIRST_PULSE / release
        problem.entries.append(make_entry(name, None, start, config.bounds))
        problem.params[name] = start


def _sse_task(problem: Problem, z):
    return problem.sse(z)


def _solve(problem: Problem, z0, progress: Progress, start: int, starts: int, pool=None):
    """SLSQP from z0. The cost is scaled so that its first gradient has norm STEP0: SLSQP's
    first step is the negative gradient, and a long one lands where the model is flat.
    With a pool, the gradient's columns are evaluated in parallel."""
    h, scale = 1e-4, 1.0

    def scaled(sse):
        if sse is None:         # outside what the model allows (e.g. non-monotonic viscosity):
            return PENALTY      # SLSQP's line search backs off
        progress.update(sse, start, starts)
        return sse / scale

    def cost(z):
        return scaled(problem.sse(z))

    def jac(z):
        points = [np.array(z, dtype=float)]
        for k in range(len(z)):
            points.append(points[0].copy())
            points[-1][k] += h
        if pool is not None:
            values = [scaled(s) for s in pool.map(_sse_task, points)]
            problem.runs += len(points) * len(problem.trials)
        else:
            values = [cost(p) for p in points]
        return np.array([(v - values[0]) / h for v in values[1:]])

    scale = cost(z0) or 1.0
    scale *= max(1.0, float(np.linalg.norm(jac(z0))) / STEP0)
    bounds = [(e.to_z(e.lo), e.to_z(e.hi)) for e in problem.entries]
    # one BLAS thread: a threaded BLAS rounds differently, and the result must not depend on
    # where it ran (a Dask worker runs with one thread; the matrices here are tiny anyway)
    with threadpool_limits(1):
        sol = minimize(cost, z0, jac=jac, method="SLSQP", bounds=bounds, constraints=_constraints(problem),
                       options={"maxiter": 150, "ftol": 1e-9})
    return sol.x, float(sol.fun) * scale


def _constraints(problem: Problem) -> list[dict]:
    """Keep the viscosity valid (1 % margins): positive at the resting (most negative) f_ce,
    c_0 > a_mc1 |f_ce(0)|, and with a_mc2 > 0 monotonic, c_0 > a_mc1 f_max e^-2."""
    def positive(z):
        p, _ = problem.values(z)
        return math.log(p["c_0"]) - math.log(max(p["a_mc1"] * abs(eq.f_ce(0.0, p)), 1e-300)) - 0.01

    def monotonic(z):
        p, _ = problem.values(z)
        if not p["a_mc2"] > 0.0:
            return 1.0
        return math.log(p["c_0"]) - math.log(max(p["a_mc1"] * p["f_max"], 1e-300)) + 2.0 - 0.01
    return [{"type": "ineq", "fun": positive}, {"type": "ineq", "fun": monotonic}]


def _starts(entries, n, seed):
    rng = np.random.default_rng(seed)
    out = [np.zeros(len(entries))]
    for _ in range(n - 1):
        z = rng.normal(0.0, 1.0, len(entries))
        lo = np.array([e.to_z(e.lo) for e in entries])
        hi = np.array([e.to_z(e.hi) for e in entries])
        out.append(np.clip(z, lo, hi))
    return out


def _stderr(problem: Problem, z, n_res) -> np.ndarray:
    """Approximate standard errors of z from the residual Jacobian at the optimum."""
    h = 1e-4
    r0 = problem.residuals(z)[0]
    J = np.empty((len(r0), len(z)))
    for k in range(len(z)):
        for step in (h, -h):          # backwards where a forward step leaves the allowed set
            dz = np.array(z, dtype=float)
            dz[k] += step
            try:
                J[:, k] = (problem.residuals(dz)[0] - r0) / step
                break
            except ModelError:
                continue
    dof = max(n_res - len(z), 1)
    s2 = float(r0 @ r0) / dof
    _, sv, vt = np.linalg.svd(J, full_matrices=False)
    null = sv <= 1e-8 * sv.max() if sv.size and sv.max() > 0 else np.ones(len(z), bool)
    var = (vt[~null].T ** 2) @ (s2 / sv[~null] ** 2)
    # a direction the data do not constrain at all: infinite error for every parameter in it
    unconstrained = (np.abs(vt[null]) > 0.1).any(axis=0) if null.any() else np.zeros(len(z), bool)
    return np.where(unconstrained, np.inf, np.sqrt(var))


def _start_task(problem: Problem, item):
    """One whole start, in a worker: (z, cost, model runs)."""
    k, z0, starts = item
    before = problem.runs
    z, c = _solve(problem, z0, Progress(False), k, starts)
    return z, c, problem.runs - before


def noise_level(problem: Problem) -> float:
    """The force noise, from the spread of successive differences (robust for smooth
    signals: MAD / 0.6745 / sqrt 2), the smallest over the trials."""
    levels = []
    for _, f in problem.data:
        d = np.diff(f)
        levels.append(float(np.median(np.abs(d - np.median(d)))) / 0.6745 / math.sqrt(2.0))
    return min(levels)


WEIGHTS = ("range", "noise", "none")


def trial_weights(problem: Problem, how: str) -> list[float]:
    """Weights that make every trial count alike in a joint fit: 1/(force range) ("range": a
    twitch of 50 mN weighs as much as a 2.6 N tetanus), 1/(noise level) ("noise"), or 1
    ("none": the summed squared error in N^2, where the largest force dominates). Scaled so
    that the mean weight is 1."""
    if how not in WEIGHTS:
        raise ModelError(f"--weights {how}: expected one of {', '.join(WEIGHTS)}")
    if how == "none":
        return [1.0] * len(problem.data)
    scales = []
    for _, f in problem.data:
        if how == "range":
            scales.append(float(np.ptp(f)))
        else:
            d = np.diff(f)
            scales.append(float(np.median(np.abs(d - np.median(d)))) / 0.6745 / math.sqrt(2.0))
    if not all(s > 0.0 for s in scales):
        raise ModelError(f"--weights {how}: a trial has no force {'range' if how == 'range' else 'noise'} "
                         "to weigh it by; use --weights none")
    w = [1.0 / s for s in scales]
    mean = sum(w) / len(w)
    return [x / mean for x in w]


def fit_tolerance(problem: Problem) -> float:
    """The integrator's tolerance during the fit: model error (~10 rtol x the force range)
    a hundredth of the noise, held to [1e-9, 1e-6]."""
    span = max(float(np.ptp(f)) for _, f in problem.data) or 1.0
    return float(min(1e-6, max(1e-9, 1e-3 * noise_level(problem) / span)))


def _run_starts(problem: Problem, config: FitConfig, starts: list, pool: parallel.Pool):
    """Each start in a worker when there are enough starts, else one after the other with the
    gradient columns in parallel: (best z, its cost, model runs made in the workers)."""
    progress = Progress(config.progress and not (pool.parallel and len(starts) >= pool.workers))
    if pool.parallel and len(starts) >= pool.workers:
        bar = parallel.Progress("fit: starts", len(starts), config.progress)
        done = pool.map(_start_task, [(k, z0, len(starts)) for k, z0 in enumerate(starts)], bar)
        bar.close()
    else:
        done = []
        for k, z0 in enumerate(starts):
            z, c = _solve(problem, z0, progress, k, len(starts), pool if pool.parallel else None)
            done.append((z, c, 0))          # counted in problem.runs
        progress.done()
    best = min(range(len(done)), key=lambda k: (done[k][1], k))     # ties: the first start
    return done[best][0], done[best][1], sum(d[2] for d in done)


def identify(trials: list[Trial], fmu, config: FitConfig | None = None) -> FitResult:
    """Fit the trials together through the FMU's batch library."""
    return fit(trials, parallel.library_bytes(fmu), config or FitConfig())


def _each_task(shared, trial: Trial) -> FitResult | str:
    library, config = shared
    try:
        return fit([trial], library, config)
    except ModelError as e:          # one bad recording does not stop the study
        return f"{trial.file}: {e}"


def identify_each(trials: list[Trial], fmu, config: FitConfig | None = None) -> list[FitResult | str]:
    """Fit every trial on its own, the recordings spread over the workers (each fit then runs
    on one): a FitResult per trial, or the error message of a trial that could not be fitted."""
    config = config or FitConfig()
    inner = dataclasses.replace(config, workers=1, scheduler=None, progress=False)
    with parallel.Pool((parallel.library_bytes(fmu), inner), config.workers, config.scheduler) as pool:
        bar = parallel.Progress("fit each recording", len(trials), config.progress)
        out = pool.map(_each_task, trials, bar)
        bar.close()
    return out


def fit(trials: list[Trial], library: bytes, config: FitConfig) -> FitResult:
    check_names(config.fitted, "--fit")
    check_names(config.per_trial, "--per-trial")
    check_names(config.base, "--set")
    check_names(config.bounds, "--bounds")
    t_start = time.perf_counter()
    params = resolve(config.base)
    params.update(fit_electrical(trials, params))
    per_trial = list(config.per_trial)
    gate_only = any("stim" in tr.data and not tr.amplitude_known for tr in trials)
    if gate_only and "amplitude" not in per_trial and "amplitude" not in config.base:
        per_trial.append("amplitude")          # a gate gives timing, not amplitude: fit it per trial
    store = FATIGUE if config.fatigue else [n for n in FATIGUE if n in config.fitted]   # --fit k_sr too
    entries = [make_entry(n, None, params[n], config.bounds) for n in config.fitted
               if n not in per_trial and n not in store]
    for j, tr in enumerate(trials):
        for n in per_trial:
            if n not in tr.settings:
                floor = 1.001 * threshold_voltage(params, min(tr.pulse_widths())) \
                    if n == "amplitude" and tr.pulse_widths() else None
                start = max(params[n], 1.5 * floor) if floor else params[n]   # short pulses need more
                entries.append(make_entry(n, j, start, config.bounds, floor))
    problem = Problem(trials, params, entries, library, config.dt)
    if store:
        add_fatigue(problem, config, store)
    lag = None if "t_0" in config.base else dead_time_from_lag(problem)
    if lag is not None:
        lag = max(lag, 0.0)
        e = next((e for e in entries if e.name == "t_0"), None)
        if e is None:
            params["t_0"] = lag               # held at the lag; --fit t_0 refines it
        else:
            e.start = min(max(lag, e.lo), e.hi)
    problem.rtol = config.rtol if config.rtol is not None else fit_tolerance(problem)
    problem.weights = trial_weights(problem, config.weights)
    with parallel.Pool(problem, config.workers, config.scheduler) as pool:
        z, cost, runs = _run_starts(problem, config, _starts(entries, config.starts, config.seed), pool)
    fit_rtol, problem.rtol = problem.rtol, 0.0     # the reported residuals: at the default accuracy
    result = _result(problem, z, cost, runs + problem.runs, time.perf_counter() - t_start)
    result.t0_from_lag, result.fit_rtol = lag, fit_rtol
    result.weights, result.weighting = list(problem.weights), config.weights
    return result


def _result(problem: Problem, z, cost, runs, seconds) -> FitResult:
    res, offsets = problem.residuals(z)
    shared, per = problem.values(z)
    predicted = [m + o for m, o in zip(problem.predict(z), offsets)]
    rmse, r2 = [], []
    for (t, f), m in zip(problem.data, predicted):
        sse = float(np.sum((f - m) ** 2))
        rmse.append(math.sqrt(sse / len(f)))
        r2.append(1.0 - sse / float(np.sum((f - f.mean()) ** 2)))
    se_z = _stderr(problem, z, len(res))
    labels = [e.label(problem.trials) for e in problem.entries]
    stderr, at_bound = {}, []
    for e, zi, s, label in zip(problem.entries, z, se_z, labels):
        stderr[label] = float(e.stderr(float(zi), s))
        span = e.to_z(e.hi) - e.to_z(e.lo)
        if min(zi - e.to_z(e.lo), e.to_z(e.hi) - zi) < 1e-3 * span:
            at_bound.append(label)
    parameters = {n: float(shared[n]) for n in PARAMETER_NAMES}
    return FitResult(parameters, labels, per, offsets, rmse, r2, stderr, at_bound, runs, seconds, cost,
                     [t for t, _ in problem.data], [f for _, f in problem.data], predicted)
