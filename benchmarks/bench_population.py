"""The fit on a synthetic population (tests/population.py): for each muscle, fit the twitch
and the first tetanus, predict the second tetanus (another frequency), beside the Ding
2003 baseline. Prints one row per muscle and the summary.

    .venv/bin/python benchmarks/bench_population.py [--muscles 20] [--workers 2] [--no-drift]
        [--lag] [--activation off|on|auto]

--lag: the muscles of population.with_lag (an activation lag of 3-8 ms, the first none).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import population  # noqa: E402

from muscle_fmu.fit import identify, predict, trials  # noqa: E402
from muscle_fmu.fmu.build import build  # noqa: E402
from muscle_fmu.fmu.native import NativeModel  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--muscles", type=int, default=20)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--no-drift", action="store_true")
    ap.add_argument("--only", help="comma-separated muscle names")
    ap.add_argument("--baseline", default="drift", choices=["rest", "drift"])
    ap.add_argument("--fit", help="comma-separated parameters (default: identify's default set)")
    ap.add_argument("--auto", action="store_true", help="as --fit auto")
    ap.add_argument("--method", default="slsqp", choices=["slsqp", "trf"])
    ap.add_argument("--lag", action="store_true", help="muscles with an activation lag (population.with_lag)")
    ap.add_argument("--activation", default="off", help="identify's --activation")
    args = ap.parse_args()
    fmu = build()
    native = NativeModel(fmu)
    muscles = population.make(native, args.muscles)
    if args.lag:
        muscles = population.with_lag(native, muscles)
    rows = []
    print(f"{'muscle':6s} {'f_max':>7s} {'ratio':>6s} {'fit s':>6s} {'R2 tw':>7s} {'R2 tet':>7s} {'pred':>7s} "
          f"{'Ding tw':>7s} {'Ding tet':>8s} {'Ding pr':>7s} {'Ding s':>6s} "
          f"{'f_max fit/true':>14s} {'status':>7s}  z-scores (fit - true)/se: f_max a_c2 alpha")
    with tempfile.TemporaryDirectory() as tmp:
        for m in muscles:
            if args.only and m.name not in args.only.split(","):
                continue
            paths = population.write(native, m, Path(tmp), drift=not args.no_drift)
            fit_trials = [trials.load(paths["twitch"]), trials.load(paths["tetanus_a"])]
            fitted = args.fit.split(",") if args.fit else list(identify.DEFAULT_FITTED)
            config = identify.FitConfig(fitted=fitted, progress=False, workers=args.workers, baseline=args.baseline,
                                        auto=args.auto, method=args.method,
                                        activation=args.activation)
            t0 = time.perf_counter()
            res = identify.identify(fit_trials, fmu, config)
            if any("the muscle tires" in w for w in res.verdict.warnings):    # as a user would: --fatigue
                res = identify.identify(fit_trials, fmu, dataclasses.replace(config, fatigue="auto"))
            seconds = time.perf_counter() - t0
            pred = predict.predict(res.parameters, [trials.load(paths["tetanus_b"])], fmu, baseline=args.baseline,
                                   ding_parameters=res.ding.parameters)[0]
            status = res.verdict.status
            rows.append((m, res, pred, seconds))
            z = [(res.parameters[n] - m.truth[n]) / res.stderr[n] if res.stderr.get(n) else float("nan")
                 for n in ("f_max", "a_c2", "alpha")]
            print(f"{m.name:6s} {m.truth['f_max']:7.3f} {m.ratio:6.3f} {seconds:6.1f} {res.r2[0]:7.4f} "
                  f"{res.r2[1]:7.4f} {pred.r2:7.4f} {res.ding.r2[0]:7.4f} {res.ding.r2[1]:8.4f} {pred.ding_r2:7.4f} "
                  f"{res.ding.seconds:6.2f} {res.parameters['f_max'] / m.truth['f_max']:14.4f} "
                  f"{status:>7s}  " + " ".join(f"{v:6.1f}" for v in z)
                  + (f"  {res.fatigue.chosen}: k_fc {res.parameters['k_fc']:.3g} (true {m.truth['k_fc']:.3g}, "
                     f"z {(res.parameters['k_fc'] - m.truth['k_fc']) / res.stderr['k_fc']:.1f})"
                     if res.fatigue and res.fatigue.chosen == "capacity" else "")
                  + (f"  stage {res.activation.chosen}: tau_act {1e3 * res.parameters.get('tau_act', 0.0):.2f} ms "
                     f"(true {1e3 * m.truth.get('tau_act', 0.0):.2f})" if res.activation else ""), flush=True)
    r2 = np.array([p.r2 for _, _, p, _ in rows])
    tw = np.array([r.r2[0] for _, r, _, _ in rows])
    secs = np.array([s for *_, s in rows])
    d = np.array([p.ding_r2 for _, _, p, _ in rows])
    print(f"Ding 2003 prediction R2: median {np.median(d):.4f}, worst {d.min():.4f}; the paper's model at least "
          f"as good on {int(np.sum(r2 >= d))}/{len(r2)}")
    print(f"prediction R2: median {np.median(r2):.4f}, worst {r2.min():.4f}; twitch in the fit: median "
          f"{np.median(tw):.4f}, worst {tw.min():.4f}; fit time median {np.median(secs):.1f} s, max {secs.max():.1f} s")


if __name__ == "__main__":
    main()
