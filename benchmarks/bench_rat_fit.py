"""The rat fit's time (issue 33): a rat's QR + SR + ISOM trials of ../shared/data/rat_gm fitted
at an imposed length, as docs/make_rat_gm.py's committed refit runs it (one TRF local search
from the committed fit, --dt 0.002, unweighted, the baseline at rest, no screen), on 1 and on 2
workers: the wall time, the model runs and the cost. Run by hand:

    .venv/bin/python benchmarks/bench_rat_fit.py GMe2 [--workers 1,2]

With one local search, TRF's Jacobian columns run on the workers (fit/search.py), so the
result does not depend on the number of workers and the time falls with it.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "rat_gm"
COLUMNS = {"time": "Time [s]", "L": "Lmtc [m]", "stim": "STIM [ ]", "f": "fGM [N]"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rat", nargs="?", default="GMe2")
    ap.add_argument("--workers", default="1,2")
    args = ap.parse_args()
    from muscle_fmu.fit import identify, trials
    from muscle_fmu.fmu.build import build
    fmu = build()
    summary = json.loads((ROOT / "docs" / "identification" / "rat_gm" / f"{args.rat}_summary.json").read_text())
    group = [trials.load(p, COLUMNS) for k in ("QR", "SR", "ISOM") for p in sorted((DATA / args.rat / k).glob("*.csv"))]
    fitted = summary["fitted"]
    base = {k: v for k, v in summary["base"].items() if k not in fitted}
    start = {n: summary["parameters"][n] for n in fitted}
    for workers in (int(w) for w in args.workers.split(",")):
        config = identify.FitConfig(fitted=fitted, base=base, start=start, starts=0, screen=0, dt=0.002,
                                    weights="none", baseline="rest", ding=False, workers=workers, progress=False)
        t0 = time.perf_counter()
        res = identify.identify(group, fmu, config)
        print(f"{args.rat}, {len(group)} trials, {len(fitted)} fitted, {workers} worker(s): "
              f"{time.perf_counter() - t0:.1f} s, {res.model_runs} model runs, cost {res.cost:.6g} N^2")


if __name__ == "__main__":
    main()
