"""The muscle in a body (issue 26), by hand on an idle machine:

    .venv/bin/python benchmarks/bench_bodies.py [--workers N]

- the coupled loop's real-time factor (simulated / wall time, setup excluded) of the actuator's
  slider in MuJoCo at 1e-4 s physics steps, with the muscle through the batch library's step
  interface and through the FMU (fmpy): the two ways bodies/mujoco_muscle.py offers;
- the flapper and the walker (batch), the same measure;
- the SSP system (build/actuator.ssp) in fmpy and in libcosim at 1e-4 s, 0.6 s;
- a 10-point frequency sweep of the walker (2 s each) on N workers (default 2).
Each figure is the median of 3 repeats.
"""
from __future__ import annotations

import argparse
import statistics
import time

from bench_imposed import timed       # the median of repeats (this folder is on the path when run)


def slider_loop(backend: str, fmu, seconds: float = 1.0) -> float:
    """Wall time of `seconds` of the slider's coupled loop, the setup (model, muscle) excluded."""
    import mujoco

    from muscle_fmu.bodies import actuator
    from muscle_fmu.bodies.mujoco_muscle import TendonMuscle, slider_xml, step
    b = actuator.at_rest(None, None)
    model = mujoco.MjModel.from_xml_string(slider_xml(b["m"], b["k"], b["d"], b["x_rest"], 1e-4))
    data = mujoco.MjData(model)
    muscle = TendonMuscle(model, data, "muscle", "muscle", actuator.MUSCLE, fmu, backend)
    t0 = time.perf_counter()
    for _ in range(int(round(seconds / 1e-4))):
        step(model, data, [muscle])
    wall = time.perf_counter() - t0
    muscle.close()
    return wall


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from muscle_fmu.fmu.build import build
    from muscle_fmu.fmu.native import NativeModel
    from muscle_fmu.bodies import actuator
    from muscle_fmu.bodies.machines import command, flapper, walker
    fmu = build()
    for backend in ("batch", "fmu"):
        wall = statistics.median(slider_loop(backend, fmu) for _ in range(3))
        print(f"slider in MuJoCo, 1e-4 s steps, muscle through {backend:5s}: {wall * 1e6 / 1e4:6.1f} us/step, "
              f"real-time factor {1.0 / wall:5.2f}")
    nm = NativeModel(fmu)
    for name, fn in (("flapper", lambda: flapper.run({"frequency": 10.0}, duration=1.0, native=nm)),
                     ("walker", lambda: walker.run({"frequency": 6.0}, duration=1.0, native=nm))):
        wall = timed(fn, 3)
        print(f"{name} (batch), 1 s simulated with its setup: {wall:.2f} s, real-time factor {1.0 / wall:.2f}")
    ssp = fmu.parent / "actuator.ssp"
    if not ssp.is_file():
        actuator.build_actuator(fmu.parent, fmu)
    for master in (actuator.run_fmpy, actuator.run_libcosim):
        wall = timed(lambda: master(ssp, 1e-4), 3)
        print(f"actuator.ssp in {master.__name__[4:]:8s} at 1e-4 s, 0.6 s simulated: {wall:.2f} s "
              f"(real-time factor {0.6 / wall:.2f})")
    values = [float(v) for v in range(2, 22, 2)]
    t0 = time.perf_counter()
    command.sweep("walker", "frequency", values, {}, {}, 2.0, fmu, workers=args.workers, progress=False)
    print(f"walker sweep, {len(values)} frequencies x 2 s on {args.workers} workers: "
          f"{time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
