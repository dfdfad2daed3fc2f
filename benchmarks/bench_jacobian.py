"""CVode (fmpy's SUNDIALS, BDF with the dense solver) on the FMU in Model Exchange, with
CVode's difference-quotient Jacobian and with the FMU's analytic one
(fmi2GetDirectionalDerivative): steps, right-hand sides, Jacobian evaluations, the
right-hand sides the difference quotient costs, and the force difference between the two.
Run: .venv/bin/python benchmarks/bench_jacobian.py"""
import sys
import tempfile
import time
from pathlib import Path

import fmpy
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from cvode_host import simulate_me  # noqa: E402

from muscle_fmu.fmu.build import build  # noqa: E402
from muscle_fmu.model.protocols import load_all  # noqa: E402

PROTOCOLS = ("tetanus", "preload_stretched", "velocity_viscosity", "stiff_load", "fatigue_both")


def main():
    with tempfile.TemporaryDirectory() as tmp:
        unzipped = fmpy.extract(str(build()), unzipdir=tmp)
        print(f"{'protocol':20s} {'rtol':>6s} {'jacobian':>9s} {'steps':>6s} {'rhs':>6s} {'jac':>5s} "
              f"{'dq rhs':>6s} {'time s':>7s} {'max|df| N':>10s}")
        for name in PROTOCOLS:
            p = load_all()[name]
            for rtol in (1e-6, 1e-4):
                runs = {}
                for jac in (False, True):
                    t0 = time.perf_counter()
                    tr, c = simulate_me(unzipped, dict(p.settings), p.stop_time, rtol, jacobian=jac)
                    runs[jac] = (tr, c, time.perf_counter() - t0)
                df = np.abs(runs[True][0]["f"] - runs[False][0]["f"]).max()
                for jac, (tr, c, sec) in runs.items():
                    print(f"{name:20s} {rtol:6.0e} {'analytic' if jac else 'dq':>9s} {c['steps']:6d} {c['rhs']:6d} "
                          f"{c['jac']:5d} {c['lin_rhs']:6d} {sec:7.2f} {df if jac else float('nan'):10.2e}")


if __name__ == "__main__":
    main()
