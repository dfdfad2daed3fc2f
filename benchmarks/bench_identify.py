"""Speed of identification (run by hand: python benchmarks/bench_identify.py).

- one model run through the native library
- the paper's two-trial stage-2 fit: tetanus + incomplete tetanus simulated
  with f_max, c_0, a_c2 and k_rec moved by 30 % and 1 % noise, the default
  fitted set (6 parameters; t_0 from the onset lag) and 4 SLSQP starts
- the same with the real workloopR twitch and tetanus (gate stimulation, per-trial amplitude)
"""
from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

from muscle_fmu.fit import identify

from muscle_fmu.model import protocols, reference

from muscle_fmu.fit import trials
from muscle_fmu.fmu.build import build
from muscle_fmu.fmu.native import NativeModel

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "workloopR"
COLUMNS = {"time": "time_s", "f": "force_N", "stim": "stim"}
TRUTH = {"f_max": 0.704 * 1.3, "c_0": 2.37 * 0.7, "a_c2": 13.6 * 1.3, "alpha": 4.41e-32 ** 0.7}


def synthetic_trials(d: Path):
    rng = np.random.default_rng(1)
    out = []
    for name in ("tetanus", "incomplete_tetanus"):
        proto = protocols.get(name)
        tr = reference.simulate({**TRUTH, **proto.settings}, proto.stop_time, dt_out=5e-4)
        f = tr["f"] + rng.normal(0.0, 0.01 * np.abs(tr["f"]).max(), len(tr.time))
        path = d / f"{name}.csv"
        path.write_text("time,f\n" + "\n".join(f"{a:.6g},{b:.9g}" for a, b in zip(tr.time, f)) + "\n")
        path.with_suffix(".json").write_text(json.dumps(proto.settings))
        out.append(trials.load(path))
    return out


def report(label, res):
    print(f"{label}: {res.seconds:.1f} s, {res.model_runs} model runs, "
          f"R2 {[round(r, 4) for r in res.r2]}, at bound {res.at_bound}")


def main():
    fmu = build()
    native = NativeModel(fmu)
    t = np.arange(1, 1201) * 5e-4
    native.run({}, t)
    t0 = time.perf_counter()
    for _ in range(20):
        native.run({}, t)
    print(f"one model run (tetanus, 1200 output points): {(time.perf_counter() - t0) / 20 * 1e3:.2f} ms")
    native.close()
    with tempfile.TemporaryDirectory() as tmp:
        res = identify.identify(synthetic_trials(Path(tmp)), fmu, identify.FitConfig(progress=False))
    report(f"two-trial stage-2 fit, synthetic tetanus + incomplete tetanus, {len(res.fitted)} parameters, "
           "4 starts", res)
    for n, v in TRUTH.items():
        print(f"  {n}: fitted {res.parameters[n]:.6g}, truth {v:.6g}")
    real = [trials.load(DATA / f"{n}.csv", COLUMNS) for n in ("twitch", "tetanus")]
    report("two-trial fit, real workloopR twitch + tetanus", identify.identify(real, fmu, identify.FitConfig(progress=False)))


if __name__ == "__main__":
    main()
