"""The rat fit's time and quality (issue 33): the one command a user runs, from scratch, on a
rat's QR + SR + ISOM trials of ../shared/data/rat_gm (docs/make_rat_gm.py's identify_command),
on 1 and on 2 workers: the wall time (the whole command, start values and report included),
the model runs, the cost, and the SSC trials predicted (RMSD in % of the fitted model's
maximal isometric force, the anchor's interval and scale). Run by hand:

    .venv/bin/python benchmarks/bench_rat_fit.py [GMe1 GMe2] [--workers 1,2] [-- identify's options]

(e.g. `-- --activation smooth`: the fit that holds a lag for a smooth force, docs/identification.md)

The target: <= 60 s on 2 cores, SSC at or below the committed fits' before issue 33 (GMe1 4.98 %,
GMe2 3.79 %; the data authors' Hill-type model 5.4 %, 4.2 %).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))
import make_rat_gm as rat_gm  # noqa: E402


def ssc_rmsd(rat: str, fit_json: Path, fmu) -> float:
    from muscle_fmu.fit import param_files, predict
    parameters = param_files.read(fit_json)
    fmax, _ = rat_gm.model_max_isometric(parameters, dict(rat_gm.BASE), fmu)
    preds = predict.predict(parameters, rat_gm.trials(rat, "SSC"), fmu, dict(rat_gm.BASE), baseline="rest")
    return float(np.mean([rat_gm.rmsd(p, "SSC", fmax) for p in preds]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rats", nargs="*", default=["GMe1", "GMe2"])
    ap.add_argument("--workers", default="1,2")
    args, extra = ap.parse_known_args()
    extra = [a for a in extra if a != "--"]
    from muscle_fmu import cli
    from muscle_fmu.fmu.build import build
    fmu = build()
    with tempfile.TemporaryDirectory() as tmp:
        for rat in args.rats:
            for workers in (int(w) for w in args.workers.split(",")):
                out = Path(tmp) / f"{rat}_{workers}.json"
                t0 = time.perf_counter()
                cli.main(rat_gm.identify_command(rat, out, ["--fmu", str(fmu), "--workers", str(workers), *extra]))
                seconds = time.perf_counter() - t0
                doc = json.loads(out.read_text())
                cost = doc["search"]["costs"][0]
                print(f"{rat}, {len(doc['trials'])} trials, {len(doc['fitted'])} fitted, {workers} worker(s): "
                      f"{seconds:.1f} s, {doc['model_runs']} model runs, cost {cost:.6g} N^2, "
                      f"SSC predicted {ssc_rmsd(rat, out, fmu):.2f} %", flush=True)


if __name__ == "__main__":
    main()
