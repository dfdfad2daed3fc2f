"""What the activation's second lag (docs/model.md, section 7a) costs a run: the batch library on
a rat SSC and ISOM trial with one lag and with two (the parameters of GMe2's committed fit with the
buffer and lags of the two-lag recipe's fit on GMe2, docs/identification.md "With the second lag":
k_buf 76.0 1/s, Ca_buf 62.9 mol/L, tau_buf 0.156 s, tau_act 11.6 ms, tau_act2 12.0 ms), and fmpy's
CVode in Model Exchange over 3 s of the paper's tetanus and its rest.
Run: .venv/bin/python benchmarks/bench_second_lag.py   (MUSCLE_FMU_RAT_GM_DIR: the rat recordings)
Measured (2-core machine, alone), one lag against two: SSC 26.3 / 29.1 ms per run without the buffer,
31.0 / 32.6 ms with it; ISOM 3.9 / 5.0 and 6.6 / 6.9 ms; ME 0.84 / 0.90 s."""
import json
import os
import tempfile
import time
from pathlib import Path

import fmpy

from muscle_fmu.fit import trials as T
from muscle_fmu.fmu.build import build
from muscle_fmu.fmu.native import NativeModel
from muscle_fmu.fmu.run import simulate_fmu

ROOT = Path(__file__).resolve().parents[1]
RATS = Path(os.environ.get("MUSCLE_FMU_RAT_GM_DIR", ROOT.parent / "shared" / "data" / "rat_gm"))
COLUMNS = {"time": "Time [s]", "L": "Lmtc [m]", "stim": "STIM [ ]", "f": "fGM [N]"}
BUFFER = {"k_buf": 76.0, "Ca_buf": 62.9, "tau_buf": 0.156}
LAGS = {"one lag": {"tau_act": 0.0116}, "two lags": {"tau_act": 0.0116, "tau_act2": 0.012}}
TETANUS = {"amplitude": 6.6, "frequency": 35.0, "train_duration": 0.3, "k_l": 100.0}
REPEATS = 5


def batch(native: NativeModel, params: dict) -> None:
    for kind in ("SSC", "ISOM"):
        tr = T.load(sorted((RATS / "GMe2" / kind).glob("*.csv"))[0], COLUMNS)
        settings, steps = T.stimulation(tr, {**params, **tr.settings, "amplitude": 6.6})
        for buffer, extra in (("no buffer", {"k_buf": 0.0}), ("buffer", BUFFER)):
            for label, lags in LAGS.items():
                t0 = time.perf_counter()
                for _ in range(REPEATS):
                    native.run({**settings, **extra, **lags}, tr.time, steps, length=tr.length)
                ms = (time.perf_counter() - t0) / REPEATS * 1e3
                print(f"batch {tr.name:20s} {tr.time[-1]:5.2f} s  {buffer:9s} {label:8s}  {ms:7.1f} ms per run")


def model_exchange(fmu: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        unzipped = fmpy.extract(str(fmu), unzipdir=tmp)
        for label, lags in LAGS.items():
            t0 = time.perf_counter()
            simulate_fmu(unzipped, {**TETANUS, **lags}, 3.0, mode="ModelExchange", relative_tolerance=1e-6)
            print(f"ME (fmpy CVode, rtol 1e-6) 3 s of the tetanus and rest  {label:8s}  "
                  f"{time.perf_counter() - t0:6.2f} s")


def main():
    fmu = build()
    params = json.loads((ROOT / "docs" / "identification" / "rat_gm" / "GMe2.json").read_text())["parameters"]
    if RATS.is_dir():
        batch(NativeModel(fmu), params)
    else:
        print(f"rat recordings not found at {RATS}: the batch runs are skipped")
    model_exchange(fmu)


if __name__ == "__main__":
    main()
