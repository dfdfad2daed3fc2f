"""Write tests/data/spring_golden.npz: the load-spring mode's outputs from an FMU built before
the imposed-length port (commit d64c4e0), for test_imposed.py's bit-for-bit check. Run by hand
with the old FMU's path: python tests/data/make_spring_golden.py OLD.fmu OLD_FMI3.fmu"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

CASES = [dict(), dict(k_p0=50.0, f_load=0.3), dict(k_sr=20.0, frequency=60.0),
         dict(k_fc=5.0, train_duration=1.0), dict(a_mc2=0.05, k_l=1e4)]
OUTPUTS = ["f", "x", "f_ce", "Ca"]
KINDS = {"CoSimulation": {}, "ModelExchange": {"relative_tolerance": 1e-8}}


def run(fmu: str, kind: str, case: dict) -> np.ndarray:
    import fmpy
    r = fmpy.simulate_fmu(fmu, stop_time=0.6, output_interval=2e-3, fmi_type=kind, start_values=case,
                          output=OUTPUTS, **KINDS[kind])
    return np.column_stack([r["time"]] + [r[n] for n in OUTPUTS])


def main() -> None:
    out = {}
    for version, fmu in zip(("fmi2", "fmi3"), sys.argv[1:3]):
        for kind in KINDS:
            for k, case in enumerate(CASES):
                out[f"{version}_{kind}_{k}"] = run(fmu, kind, case)
    np.savez_compressed(Path(__file__).with_name("spring_golden.npz"), **out)


if __name__ == "__main__":
    main()
