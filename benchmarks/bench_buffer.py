"""What the calcium buffer (docs/model.md, section 10) costs a run: the batch library on a rat
SSC and ISOM trial with the buffer on and off (the parameters of GMe2's committed fit, with the
buffer of the one command's fit added: k_buf 56.5 1/s, Ca_buf 39.8 mol/L, tau_buf 0.248 s), and
fmpy's CVode in Model Exchange over 3 s of the paper's tetanus and its rest.
Run: .venv/bin/python benchmarks/bench_buffer.py   (MUSCLE_FMU_RAT_GM_DIR: the rat recordings)
Measured (2-core machine, a fit running beside it): SSC 31.2 against 14.2 ms per run, ISOM 6.3
against 2.5 ms, ME 0.94 against 1.01 s (before the core kept the anchor's piece: 16 s)."""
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
BUFFER = {"k_buf": 56.5, "Ca_buf": 39.8, "tau_buf": 0.248}
TETANUS = {"amplitude": 6.6, "frequency": 35.0, "train_duration": 0.3, "k_l": 100.0}
REPEATS = 5


OFF_ON = {"buffer off": {"k_buf": 0.0}, "buffer on": BUFFER}


def batch(native: NativeModel, params: dict, cases: dict = OFF_ON) -> None:
    """Each case's settings over the committed fit's, on GMe2's first SSC and ISOM trials."""
    for kind in ("SSC", "ISOM"):
        tr = T.load(sorted((RATS / "GMe2" / kind).glob("*.csv"))[0], COLUMNS)
        settings, steps = T.stimulation(tr, {**params, **tr.settings, "amplitude": 6.6})
        for label, extra in cases.items():
            t0 = time.perf_counter()
            for _ in range(REPEATS):
                native.run({**settings, **extra}, tr.time, steps, length=tr.length)
            ms = (time.perf_counter() - t0) / REPEATS * 1e3
            print(f"batch {tr.name:20s} {tr.time[-1]:5.2f} s  {label:20s}  {ms:7.1f} ms per run")


ME_OFF_ON = {"buffer off": {}, "buffer on": {"k_buf": 50.0, "Ca_buf": 2.5, "tau_buf": 0.3}}


def model_exchange(fmu: Path, cases: dict = ME_OFF_ON) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        unzipped = fmpy.extract(str(fmu), unzipdir=tmp)
        for label, extra in cases.items():
            t0 = time.perf_counter()
            simulate_fmu(unzipped, {**TETANUS, **extra}, 3.0, mode="ModelExchange", relative_tolerance=1e-6)
            print(f"ME (fmpy CVode, rtol 1e-6) 3 s of the tetanus and rest  {label:20s}  "
                  f"{time.perf_counter() - t0:6.2f} s")


def main(cases: dict = OFF_ON, me_cases: dict = ME_OFF_ON):
    fmu = build()
    params = json.loads((ROOT / "docs" / "identification" / "rat_gm" / "GMe2.json").read_text())["parameters"]
    if RATS.is_dir():
        batch(NativeModel(fmu), params, cases)
    else:
        print(f"rat recordings not found at {RATS}: the batch runs are skipped")
    model_exchange(fmu, me_cases)


if __name__ == "__main__":
    main()
