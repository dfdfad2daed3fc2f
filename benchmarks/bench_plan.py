"""Planner timings, solvers and tracking on the default muscle (issue 15's figures), in one run:

- the speed targets: a 1 s plan with 49 pulses and a 3 s plan with 149 (--vary amplitude,
  50 Hz), by every solver, beside the baseline (SLSQP with one difference run per pulse and
  the raw error, as the first planner had);
- the issue's tracking checks, the fatigue hold, and --vary width / timing.

    .venv/bin/python benchmarks/bench_plan.py [--workers 2] [--quick]
"""
from __future__ import annotations

import argparse
import importlib.util

import numpy as np

from muscle_fmu import parallel
from muscle_fmu.fmu.build import build
from muscle_fmu.plan import planner, targets

RAMP = "ramp:0.4:0.5@0.0"


def period_errors(t, force, target, period=0.02, after=0.05):
    """|mean force - mean target| / range per whole pulse period starting after `after`."""
    k = np.floor((t - 1e-12) / period).astype(int)
    counts = np.bincount(k)
    starts = np.arange(len(counts)) * period
    keep = (counts == counts.max()) & (starts >= after - 1e-12)
    err = np.abs(np.bincount(k, force) - np.bincount(k, target)) / np.maximum(counts, 1) / (np.ptp(target) or 1.0)
    return err[keep]


def run(spec, stop, params=None, after=0.06, **config):
    t = np.arange(1, int(round(stop / 1e-3)) + 1) * 1e-3
    target = targets.sampled(spec, t)
    res = planner.plan(target, t, params or {}, LIBRARY, planner.PlanConfig(**config))
    return res, period_errors(t, res.force, target, after=after)


def line(label, res, err):
    print(f"| {label} | {len(res.schedule.onsets)} | {res.seconds:.2f} | {res.iterations} | {res.model_runs} | "
          f"{res.cost:.4g} | {res.rmse * 1e3:.2f} | {100 * err.max():.2f} | {res.message[:40]} |", flush=True)


def main() -> None:
    global LIBRARY
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--quick", action="store_true", help="the default solver only")
    args = ap.parse_args()
    LIBRARY = parallel.library_bytes(build())
    w = {"workers": args.workers}
    print("| plan | pulses | s | iterations | model runs | cost | RMSE mN | worst period error % (from 60 ms) | "
          "solver's message |\n|---|---|---|---|---|---|---|---|---|")
    solvers = ["slsqp"] if args.quick else ["slsqp", "least-squares", "trust-constr"] + (
        ["ipopt"] if importlib.util.find_spec("casadi") else [])
    for stop in (1.0, 3.0):
        if not args.quick:
            line(f"ramp to {stop:g} s, baseline (FD SLSQP, a run per pulse, raw error)",
                 *run(RAMP, stop, solver="slsqp", compress=False, track="raw", **w))
        for s in solvers:
            line(f"ramp to {stop:g} s, {s}", *run(RAMP, stop, solver=s, **w))
    for spec in ("sine:0.3:0.1:1@0.1", "table:0.1=0.2,0.6=0.2,0.6001=0.4,1.5=0.4"):
        res, _ = run(spec, 1.5, **w)
        line(f"{spec} to 1.5 s (worst error: all periods after 60 ms)", res, _)
    line("fatigue hold step:0.35@0.1 to 3 s, k_sr 0.05, tau_sr 1 (from 160 ms)",
         *run("step:0.35@0.1", 3.0, {"k_sr": 0.05, "tau_sr": 1.0}, after=0.16, **w))
    for vary, extra in ((("width",), {"level": 4.0}), (("timing",), {"level": 4.0}),
                        (("amplitude", "width"), {}), (("amplitude", "timing"), {})):
        line(f"ramp to 1 s, --vary {','.join(vary)}", *run(RAMP, 1.0, vary=vary, **extra, **w))


if __name__ == "__main__":
    main()
