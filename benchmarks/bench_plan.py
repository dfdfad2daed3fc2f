"""Planner timings and tracking on the default muscle (issue 15's figures): a 1 s plan with
50 pulses and a 3 s plan with 150 pulses (--vary amplitude, 50 Hz), on every core.

    .venv/bin/python benchmarks/bench_plan.py [--workers 2]
"""
from __future__ import annotations

import argparse

import numpy as np

from muscle_fmu import parallel
from muscle_fmu.fmu.build import build
from muscle_fmu.plan import planner, targets


def period_errors(t, force, target, period=0.02, after=0.05):
    k = np.floor((t - 1e-12) / period).astype(int)
    keep = t > after
    counts = np.bincount(k[keep])
    whole = counts == counts.max()
    means = np.bincount(k[keep], force[keep])[whole] / counts[whole]
    want = np.bincount(k[keep], target[keep])[whole] / counts[whole]
    return np.abs(means - want) / (np.ptp(target) or 1.0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    library = parallel.library_bytes(build())
    for spec, stop in (("ramp:0.4:0.5@0.0", 1.0), ("ramp:0.4:0.5@0.0", 3.0), ("sine:0.3:0.1:1@0.1", 1.5),
                       ("table:0.1=0.2,0.6=0.2,0.6001=0.4,1.5=0.4", 1.5)):
        t = np.arange(1, int(round(stop / 1e-3)) + 1) * 1e-3
        target = targets.sampled(spec, t)
        res = planner.plan(target, t, {}, library, planner.PlanConfig(workers=args.workers))
        err = period_errors(t, res.force, target)
        print(f"{spec} to {stop:g} s: {len(res.schedule.onsets)} pulses, {res.seconds:.2f} s, {res.iterations} "
              f"iterations, {res.model_runs} model runs; RMSE {res.rmse:.4g} N; period-mean error after 50 ms: "
              f"worst {100 * err.max():.2f} %, after 100 ms {100 * err[3:].max():.2f} % of the range", flush=True)


if __name__ == "__main__":
    main()
