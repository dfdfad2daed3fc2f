"""What a stiff calcium buffer costs a run: workloopR's twitch, tetanus and wl_01 (the records
docs/make_workloops.py fits, 10 kHz) through the batch library with the fast buffer that fit goes
to (k_buf 5.5e4 1/s, Ca_buf 1.39 mol/L, tau_buf 0.81 ms: Taylor panels of about 1.4 us), with
and without the slow buffer beside it, and fmpy's CVode in Model Exchange over the twitch.
The other parameters are the workload: the fit without the extensions, rounded to 4 digits.
Run: .venv/bin/python benchmarks/bench_stiff_buffer.py
Measured: see docs/identification.md, "Speed: a stiff buffer's panels"."""
import sys
import tempfile
import time
from pathlib import Path

import fmpy

from muscle_fmu.fit.trials import stimulation
from muscle_fmu.fmu.build import build
from muscle_fmu.fmu.native import NativeModel
from muscle_fmu.fmu.run import simulate_fmu

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))
import make_workloops  # noqa: E402  (its loader: the lever's gear ratio, the length knots)

WORKLOAD = {"t_0": 0.00321, "alpha": 5.99e-78, "a_c2": 0.007963, "f_max": 508.3, "k_s0": 554.6,
            "a_mc1": 0.0004058, "c_0": 18.56, "k_sr": 0.02225, "tau_sr": 0.04496, "f_pe": 70.17,
            "l_pe": 0.01083, **make_workloops.BASE}
STIFF = {"k_buf": 5.5e4, "Ca_buf": 1.39, "tau_buf": 0.81e-3}
CASES = {"no buffer": {}, "stiff buffer": STIFF,
         "stiff and slow buffer": {**STIFF, "k_buf2": 40.0, "Ca_buf2": 10.0, "tau_buf2": 1.0}}


def batch(native: NativeModel) -> None:
    for name in ("twitch", "tetanus", "wl_01_4pulse"):
        tr = make_workloops.load(name)
        for label, extra in CASES.items():
            settings, steps = stimulation(tr, {**WORKLOAD, **tr.settings, **extra})
            t0 = time.perf_counter()
            native.run(settings, tr.time, steps, length=tr.length)
            print(f"batch {name:14s} {tr.time[-1] - tr.time[0]:5.2f} s  {label:22s} "
                  f"{(time.perf_counter() - t0) * 1e3:9.1f} ms per run")


def model_exchange(fmu: Path) -> None:
    twitch = {"amplitude": 6.6, "train_duration": 1e-3}
    with tempfile.TemporaryDirectory() as tmp:
        unzipped = fmpy.extract(str(fmu), unzipdir=tmp)
        for label, extra in (("no buffer", {}), ("stiff buffer", STIFF)):
            t0 = time.perf_counter()
            simulate_fmu(unzipped, {**twitch, **extra}, 0.2, mode="ModelExchange", relative_tolerance=1e-6)
            print(f"ME (fmpy CVode, rtol 1e-6) 0.2 s of the twitch  {label:22s} {time.perf_counter() - t0:6.2f} s")


if __name__ == "__main__":
    fmu = build()
    batch(NativeModel(fmu))
    model_exchange(fmu)
