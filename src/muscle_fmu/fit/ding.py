"""The yardstick beside every fit: the standard FES force model of Ding, Wexler and
Binder-Macleod (J. Electromyogr. Kinesiol. 13:575-588, 2003; the force model of Ding et
al., J. Appl. Physiol. 89:1322-1332, 2000), written here from its published equations. A
reference model only, not in the FMU: it is driven by pulse times, with no voltage,
charge or mechanics.

    C_N(t) = sum_i R_i (s_i / tau_c) exp(-s_i / tau_c),  s_i = t - t_i > 0
    R_i    = 1 + (R_0 - 1) exp(-(t_i - t_{i-1}) / tau_c),  R_1 = 1
    dF/dt  = A x - F / (tau_1 + tau_2 x),  x = C_N / (K_m + C_N)

tau_c = 20 ms is fixed, as published; A, tau_1, tau_2, K_m and R_0 are fitted. F is
integrated on a 0.5 ms grid (trapezoid rule): the linear equation's
solution F(t) = e^{-B(t)} (F(0) + int A x e^{B}) with B = int 1/(tau_1 + tau_2 x), in
blocks where B grows by at most BLOCK = 500 (no overflow). It is fitted as identify fits the
paper's model: the same resampled trials, each weighted by its force range, each
baseline of the form the paper's fit chose, solved the same way (fit/baseline.py; a step
starts where the paper's fit put the contraction's onset); least_squares in log parameters.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

from muscle_fmu.fit.baseline import rest_level
from muscle_fmu.fit.problem import Problem, score
from muscle_fmu.fit.trials import first_stimulus, pulse_onsets

TAU_C = 0.020                 # s, fixed in the published model
GRID = 5e-4                   # s, the integration grid (F within 6e-5 of its converged value, relative)
NAMES = ("A", "tau_1", "tau_2", "K_m", "R_0")
UNITS = {"A": "N/s", "tau_1": "s", "tau_2": "s", "K_m": "1", "R_0": "1"}
# published values for human quadriceps (Ding et al. 2002/2003), A scaled to the data
TYPICAL = {"tau_1": 0.044, "tau_2": 0.124, "K_m": 0.103, "R_0": 1.143}
BOUNDS = {"A": (1e-9, 1e9), "tau_1": (1e-4, 10.0), "tau_2": (0.0, 10.0), "K_m": (1e-6, 1e3), "R_0": (1.0, 1e3)}
# largest growth of B within one block: e^500 = 1.4e217, times A <= 1e9 (BOUNDS) and a sum
# over 1e6 grid points stays below 1e308; a fit that drives tau_1 to its 1e-4 s bound makes
# B grow by 3e4 over a 3 s record, and at 50 a block that took 600 Python steps a run
BLOCK = 500.0


def activation(t: np.ndarray, onsets: list[float], R_0: float) -> np.ndarray:
    """C_N on the regular grid t for pulses at `onsets`, as two recursive filters (lfilter):
    a pulse at t_i whose first grid point lies d after it contributes, j steps later,
    R_i e^{-d/tau_c} (d/tau_c + j h/tau_c) a^j with a = e^{-h/tau_c}, so the impulses
    R_i e^{-d/tau_c} d/tau_c pass 1/(1 - a z^-1) and the impulses R_i e^{-d/tau_c} pass
    (h/tau_c) a z^-1 / (1 - a z^-1)^2. Exact where a window of each pulse summed directly
    (30 tau_c, 120,000 terms for a 100-pulse train: 6 ms a call) cut the tail at 1e-11."""
    if not onsets:
        return np.zeros_like(t)
    ti = np.asarray(onsets, dtype=float)
    r = np.ones_like(ti)
    r[1:] = 1.0 + (R_0 - 1.0) * np.exp(-np.diff(ti) / TAU_C)
    h = t[1] - t[0]
    first = np.searchsorted(t, ti)                              # the first grid point at or after t_i
    inside = first < len(t)
    first, ti, r = first[inside], ti[inside], r[inside]
    d = (t[first] - ti) / TAU_C
    weight = r * np.exp(-d)
    u0 = np.bincount(first, weights=weight * d, minlength=len(t))
    u1 = np.bincount(first, weights=weight, minlength=len(t))
    a = math.exp(-h / TAU_C)
    return lfilter([1.0], [1.0, -a], u0) + lfilter([0.0, a * h / TAU_C], [1.0, -2.0 * a, a * a], u1)


def force(t: np.ndarray, onsets: list[float], p: dict) -> np.ndarray:
    """F at times t (from rest at t[0]) for pulses at `onsets`."""
    grid = np.arange(t[0], t[-1] + GRID, GRID)
    cn = activation(grid, onsets, p["R_0"])
    x = cn / (p["K_m"] + cn)
    b = 1.0 / (p["tau_1"] + p["tau_2"] * x)
    drive = p["A"] * x
    # B and the integral of drive e^B by the trapezoid rule, block by block
    B = np.concatenate([[0.0], np.cumsum(0.5 * (b[1:] + b[:-1]) * GRID)])
    F = np.zeros_like(grid)
    i = 0
    while i < len(grid) - 1:           # block [i, j]: F[i] known, e^{B - B[i]} <= e^BLOCK
        j = min(max(int(np.searchsorted(B, B[i] + BLOCK, side="right")) - 1, i + 1), len(grid) - 1)
        Bk = B[i:j + 1] - B[i]
        g = drive[i:j + 1] * np.exp(Bk)
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * GRID)])
        F[i:j + 1] = np.exp(-Bk) * (F[i] + integral)
        i = j
    return np.interp(t, grid, F)


@dataclass
class DingFit:
    parameters: dict[str, float]
    r2: list[float]
    rmse: list[float]
    seconds: float

    def as_json(self) -> dict:
        return {"model": "Ding, Wexler & Binder-Macleod 2003 (J. Electromyogr. Kinesiol. 13:575)",
                "parameters": self.parameters, "units": UNITS, "r2": self.r2, "rmse": self.rmse,
                "seconds": self.seconds}


def evaluate(problem: Problem, p: dict) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per trial: the weighted residuals and the model with its baseline."""
    models = [force(t, pulse_onsets(tr, {**problem.params, **tr.settings}), p)
              for tr, (t, _) in zip(problem.trials, problem.data)]
    fits, _ = problem.fitted(None, models)
    return [w * (f - m) for (_, f), m, w in zip(problem.data, fits, problem.weights)], fits


def start_values(problem: Problem) -> dict[str, float]:
    rises = [float(f.max() - rest_level(t, f, first_stimulus(tr, {**problem.params, **tr.settings}))[0])
             for tr, (t, f) in zip(problem.trials, problem.data)]
    return {"A": max(max(rises), 1e-9) / TYPICAL["tau_1"], **TYPICAL}


def fit(problem: Problem, p0: dict | None = None) -> DingFit:
    """The five parameters for the problem's trials (its weights, margins and baseline)."""
    t0 = time.perf_counter()
    p0 = p0 or start_values(problem)
    lo = np.log([max(BOUNDS[n][0], 1e-12) for n in NAMES])
    hi = np.log([BOUNDS[n][1] for n in NAMES])
    x0 = np.clip(np.log([max(p0[n], 1e-12) if n != "R_0" else max(p0[n], 1.0 + 1e-9) for n in NAMES]), lo, hi)

    def params(x):
        return dict(zip(NAMES, map(float, np.exp(x))))

    sol = least_squares(lambda x: np.concatenate(evaluate(problem, params(x))[0]), x0, bounds=(lo, hi),
                        x_scale="jac", max_nfev=200)
    p = params(sol.x)
    return _scores(problem, p, time.perf_counter() - t0)


def _scores(problem: Problem, p: dict, seconds: float) -> DingFit:
    _, fits = evaluate(problem, p)
    scores = [score(f, m) for (_, f), m in zip(problem.data, fits)]
    return DingFit(p, [s[1] for s in scores], [s[0] for s in scores], seconds)


def predict(problem: Problem, p: dict) -> DingFit:
    """The fitted parameters on other trials (baselines solved, nothing else fitted)."""
    return _scores(problem, p, 0.0)
