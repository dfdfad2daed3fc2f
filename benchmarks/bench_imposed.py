"""Speed at an imposed length (issue 25), by hand on an idle machine:

    .venv/bin/python benchmarks/bench_imposed.py

- a rat stretch-shortening trial (1 s at 2 kHz, its length as 412 knots) through the batch
  library at the fit's tolerance and at the default;
- the FMU in co-simulation, 1 ms steps over 1 s of a 5 Hz sine with bursts (fmpy);
- one work loop (`muscle-fmu workloop`, 3 cycles) and a 20-point phase sweep on 2 workers.
Each figure is the median of 5 repeats.
"""
from __future__ import annotations

import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RAT = ROOT.parent / "shared" / "data" / "rat_gm" / "GMe1" / "SSC" / "GMe1_SSC_PA05_1_OR.csv"
MUSCLE = {"f_max": 20.0, "k_s0": 7000.0, "c_0": 7.0, "a_mc1": 3.0, "a_c2": 2.0, "fl_w": 4e-3,
          "x_opt": -0.044, "f_pe": 0.02, "l_pe": 2e-3, "a_mc2": 0.0, "s_Ca": 1000.0, "amplitude": 6.6}


def timed(fn, repeats: int = 5) -> float:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main() -> None:
    from muscle_fmu import workloop
    from muscle_fmu.fit import trials
    from muscle_fmu.fmu.build import build
    from muscle_fmu.fmu.native import NativeModel
    from muscle_fmu.fmu.run import simulate_fmu
    fmu = build()
    native = NativeModel(fmu)
    tr = trials.load(RAT, {"time": "Time [s]", "L": "Lmtc [m]", "stim": "STIM [ ]", "f": "fGM [N]"})
    settings, steps = trials.stimulation(tr, MUSCLE)
    for rtol in (1.6e-8, 0.0):
        s = timed(lambda: native.run(settings, tr.time, steps, length=tr.length, rtol=rtol))
        print(f"rat SSC trial ({tr.time[-1]:.1f} s, {len(tr.time)} samples, {len(tr.length[0])} knots), "
              f"batch at rtol {rtol or 1e-9:g}: {1e3 * s:.1f} ms")
    loop = workloop.Loop(cycles=5, phase=-0.1)
    params = {"k_s0": 1e3}
    knots = loop.knots()
    s = timed(lambda: simulate_fmu(fmu, {**params, "mechanics": 1.0, "amplitude": 0.0}, loop.stop_time,
                                   "CoSimulation", 1e-3, loop.v_ext_steps(), length=knots), 3)
    print(f"FMU CS through fmpy, 1 ms steps, {loop.stop_time:.1f} s of a 5 Hz sine: {s:.2f} s")
    s = timed(lambda: workloop.run(workloop.Loop(), params, native))
    print(f"one work loop (3 cycles, 6000 samples): {1e3 * s:.1f} ms")
    s = timed(lambda: workloop.sweep(workloop.Loop(), "phase", [-0.5 + 0.05 * k for k in range(20)], params, fmu,
                                     workers=2, progress=False), 3)
    print(f"20-point phase sweep on 2 workers: {s:.2f} s")


if __name__ == "__main__":
    main()
