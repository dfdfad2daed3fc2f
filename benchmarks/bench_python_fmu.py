"""The native muscle FMU and its pythonfmu build (build/muscle_py.fmu) on the same protocol
and communication step, in one run (by hand: .venv/bin/python benchmarks/bench_python_fmu.py)."""
from __future__ import annotations

import time

from muscle_fmu.fmu.build import build
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model.protocols import load_all
from muscle_fmu.control.systems import MUSCLE_PY_SOURCE, build_python_fmu


def timed(fmu, proto, step, repeat):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate_fmu(fmu, proto.settings, proto.stop_time, "CoSimulation", step, proto.v_ext,
                     relative_tolerance=1e-8)
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    native = build()
    python = build_python_fmu(MUSCLE_PY_SOURCE, native.with_name("muscle_py.fmu"))
    proto = load_all()["tetanus"]
    for step in (1e-2, 1e-3, 1e-4):
        a, b = timed(native, proto, step, 5), timed(python, proto, step, 2)
        print(f"tetanus, CS steps of {step:g} s: native {a:.3f} s, Python {b:.3f} s, ratio {b / a:.0f}x")


if __name__ == "__main__":
    main()
