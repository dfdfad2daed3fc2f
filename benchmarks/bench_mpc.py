"""MPC against the PI controller on the same targets and plants (issue 15's table): the plant
as the controllers' model, with f_max 20 % lower, and with the SR store on (k_sr 0.05 L/mol,
tau_sr 1 s) while the controllers' model has none. Both loops: the muscle FMU in fmpy
Co-Simulation, 1 ms steps, 50 Hz pulses; errors from 0.1 s after the target starts.

    .venv/bin/python benchmarks/bench_mpc.py
"""
from __future__ import annotations

from muscle_fmu import parallel
from muscle_fmu.fmu.build import build
from muscle_fmu.model.params import resolve
from muscle_fmu.plan import mpc
from muscle_fmu.control import closed_loop as loop
from muscle_fmu.control.systems import build_system

PLANTS = {"as the model": {}, "f_max -20 %": {"f_max": 0.8 * 0.704}, "store on": {"k_sr": 0.05, "tau_sr": 1.0}}
TARGETS = {"step:0.35@0.1": 0.1, "sine:0.3:0.1:1@0.1": 0.1}
STOP = 1.5


def main() -> None:
    fmu = build()
    controller, _ = build_system(fmu.parent, fmu)
    library = parallel.library_bytes(fmu)
    print("| target | plant | controller | mean abs error mN | period-mean error mN (mean / worst) | charge uC | "
          "s |\n|---|---|---|---|---|---|---|")
    for spec, start in TARGETS.items():
        for name, plant in PLANTS.items():
            pi = loop.run_plain(fmu, controller, STOP, 1e-3, plant, loop.parse_target(spec))
            tr, given, plans = mpc.run(fmu, library, spec, STOP, {}, plant)
            p = resolve(plant)
            for label, trace, pulses in (("PI", pi, mpc.pi_pulses(pi, STOP)), (f"MPC ({plans} plans)", tr, given)):
                e = mpc.errors(trace, start + 0.1)
                print(f"| {spec} | {name} | {label} | {1e3 * e['mean_abs_error_N']:.2f} | "
                      f"{1e3 * e['period_mean_error_N']:.2f} / {1e3 * e['worst_period_error_N']:.2f} | "
                      f"{1e6 * pulses.charge(p):.3f} | {trace.seconds:.1f} |", flush=True)


if __name__ == "__main__":
    main()
