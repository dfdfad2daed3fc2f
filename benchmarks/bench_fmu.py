"""Speed figures of the FMU (run by hand: python benchmarks/bench_fmu.py).

- one fmi2DoStep covering the whole 0.6 s tetanus (best of N, after one warm-up)
- the 1e-4 s-step CS run and the ME run through fmpy.simulate_fmu
- a full and an incremental `muscle-fmu build`
"""
from __future__ import annotations

import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import fmpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from fmu_util import open_fmu, start  # noqa: E402

from muscle_fmu.fmu.build import build  # noqa: E402
from muscle_fmu.model.protocols import project_root  # noqa: E402


def timed(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


def whole_protocol_step(unzipped, repeat=50):
    fmu = open_fmu(unzipped)

    def once():
        fmu.reset()
        start(fmu)
        fmu.doStep(0.0, 0.6)
    once()
    best, median = timed(once, repeat)
    fmu.reset()
    start(fmu)
    t0 = time.perf_counter()
    fmu.doStep(0.0, 0.6)
    return best, median, time.perf_counter() - t0


def main():
    gen = project_root() / "build" / "gen"
    shutil.rmtree(gen, ignore_errors=True)
    t0 = time.perf_counter()
    fmu = build()
    full = time.perf_counter() - t0
    t0 = time.perf_counter()
    build()
    incremental = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        unzipped = fmpy.extract(str(fmu), unzipdir=tmp)
        best, median, _ = whole_protocol_step(unzipped)
        print(f"one fmi2DoStep over the 0.6 s tetanus (incl. reset+init): best {best * 1e3:.3f} ms, "
              f"median {median * 1e3:.3f} ms")
        cs_best, cs_med = timed(lambda: fmpy.simulate_fmu(unzipped, fmi_type="CoSimulation",
                                                          output_interval=1e-4, output=["f"]), 5)
        print(f"fmpy CS run, 1e-4 s steps (6000 steps): best {cs_best:.3f} s, median {cs_med:.3f} s")
        me_best, me_med = timed(lambda: fmpy.simulate_fmu(unzipped, fmi_type="ModelExchange",
                                                          output_interval=1e-4, output=["f"]), 5)
        print(f"fmpy ME run (CVode, rtol 1e-6, output every 1e-4 s): best {me_best:.3f} s, median {me_med:.3f} s")
        me_best, me_med = timed(lambda: fmpy.simulate_fmu(unzipped, fmi_type="ModelExchange",
                                                          output=["f"]), 5)
        print(f"fmpy ME run (default output interval): best {me_best:.3f} s, median {me_med:.3f} s")
    print(f"build: full {full:.2f} s, incremental {incremental:.3f} s")


if __name__ == "__main__":
    main()
