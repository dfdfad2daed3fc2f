"""Issue 24 by hand: muscles that lose part of their resting tension when they contract
(tests/population.py, with_loss: 3 s records at 1 kHz), fitted as a user would.

Per muscle: the twitch + first tetanus fitted (timed), the second tetanus predicted; with
--fatigue the pair again with --fatigue auto, and the first tetanus alone with --fatigue
auto. Prints one row per muscle and the medians; run it alone on the machine (2 cores).

    .venv/bin/python benchmarks/bench_baseline.py [--muscles 8] [--baseline auto] [--fatigue]

--baseline rest is the held baseline this issue replaced (the default before it).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import population  # noqa: E402

from muscle_fmu.fit import identify, predict, trials  # noqa: E402
from muscle_fmu.fmu.build import build  # noqa: E402
from muscle_fmu.fmu.native import NativeModel  # noqa: E402
from muscle_fmu.model.equations import ModelError  # noqa: E402


def timed(loaded, fmu, config):
    start = time.perf_counter()
    res = identify.identify(loaded, fmu, config)
    return res, time.perf_counter() - start


def one(m, native, fmu, folder, args) -> dict:
    paths = population.write(native, m, folder)
    pair = [trials.load(paths["twitch"]), trials.load(paths["tetanus_a"])]
    config = identify.FitConfig(progress=False, baseline=args.baseline)
    res, seconds = timed(pair, fmu, config)
    taus = [(100, b.tau) for b in getattr(res, "baselines", []) if b.form in ("step", "step+drift")] or None
    kw = {"step_taus": taus} if taus else {}
    try:
        predicted = predict.predict(res.parameters, [trials.load(paths["tetanus_b"])], fmu,
                                    baseline=args.baseline, **kw)[0].r2
    except ModelError as e:
        predicted = float("nan")
        print(f"{m.name}: predict refused: {e}")
    row = dict(name=m.name, twitch_loss=100 * m.loss["twitch"].fraction,
               tetanus_loss=100 * m.loss["tetanus_a"].fraction, status=res.verdict.status,
               twitch=res.r2[0], tetanus=res.r2[1], predicted=predicted, seconds=seconds,
               forms="/".join(getattr(res, "baseline_forms", [args.baseline] * 2)))
    if args.fatigue:
        auto = identify.FitConfig(progress=False, baseline=args.baseline, fatigue="auto")
        tired, row["pair_fatigue_s"] = timed(pair, fmu, auto)
        row["chosen"] = tired.fatigue.chosen if tired.fatigue else "-"
        alone, row["tetanus_fatigue_s"] = timed(pair[1:], fmu, auto)
        row["tetanus_alone"] = alone.r2[0]
    return row


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--muscles", type=int, default=8)
    ap.add_argument("--baseline", default="auto")
    ap.add_argument("--fatigue", action="store_true", help="also time --fatigue auto (pair and tetanus alone)")
    args = ap.parse_args()
    fmu = build()
    native = NativeModel(fmu)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for m in population.with_loss(population.make(native, args.muscles)):
            row = one(m, native, fmu, Path(tmp) / m.name, args)
            rows.append(row)
            extra = (f" | pair --fatigue {row['pair_fatigue_s']:.1f} s ({row['chosen']}) | tetanus alone "
                     f"--fatigue {row['tetanus_fatigue_s']:.1f} s R2 {row['tetanus_alone']:.4f}") if args.fatigue else ""
            print(f"| {row['name']} | {row['twitch_loss']:.0f} % | {row['tetanus_loss']:.1f} % | {row['status']} | "
                  f"{row['twitch']:.4f} | {row['tetanus']:.5f} | {row['predicted']:.4f} | {row['forms']} | "
                  f"{row['seconds']:.1f} s{extra} |", flush=True)
    failed = sum(r["status"] == "failed" for r in rows)
    print(f"{args.baseline}: {failed} of {len(rows)} failed; twitch R2 median "
          f"{statistics.median(r['twitch'] for r in rows):.4f}, worst {min(r['twitch'] for r in rows):.4f}; "
          f"predicted median {statistics.median(r['predicted'] for r in rows):.4f}, worst "
          f"{min(r['predicted'] for r in rows):.4f}; pair {statistics.median(r['seconds'] for r in rows):.1f} s "
          f"median, {max(r['seconds'] for r in rows):.1f} s worst")
    if args.fatigue:
        for key in ("pair_fatigue_s", "tetanus_fatigue_s"):
            print(f"{key}: median {statistics.median(r[key] for r in rows):.1f} s, worst "
                  f"{max(r[key] for r in rows):.1f} s")


if __name__ == "__main__":
    main()
