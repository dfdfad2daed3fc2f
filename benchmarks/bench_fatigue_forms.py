"""Which fatigue mechanism follows which fade (docs/identification.md, "Two fatigue
mechanisms"): the workloopR tetanus (a fading 275 Hz train) and synthetic sags made by an
independent model, the Ding 2003 force model with its force-driven fatigue of A
(dA/dt = -(A - A_rest)/tau_fat + alpha_A F; Ding, Wexler and Binder-Macleod, J.
Electromyogr. Kinesiol. 13:575, 2003), each fitted without fatigue, with the SR store,
with the force capacity and with --fatigue auto. Prints R2 per trial and the choice.

    .venv/bin/python benchmarks/bench_fatigue_forms.py [--workers 2]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_identify import DATA, WORKLOOP_COLUMNS, write_trial  # noqa: E402

from muscle_fmu.fit import ding, identify, trials  # noqa: E402
from muscle_fmu.fmu.build import build  # noqa: E402

RATE, DURATION, START = 1e3, 3.0, 0.5
DING = {"A": 40.0, "tau_1": 0.044, "tau_2": 0.124, "K_m": 0.103, "R_0": 1.143}   # A in N/s: a ~2 N tetanus
TAU_FAT = 127.0        # s, Ding et al. 2003's recovery of A


def ding_fatigued(t: np.ndarray, onsets: list[float], alpha_a: float) -> np.ndarray:
    """F of the Ding model with A falling as alpha_A F (explicit Euler on a 0.1 ms grid)."""
    grid = np.arange(t[0], t[-1] + 1e-4, 1e-4)
    cn = ding.activation(grid, onsets, DING["R_0"])
    x = cn / (DING["K_m"] + cn)
    F, A, out = 0.0, DING["A"], np.empty_like(grid)
    for k, xk in enumerate(x):
        out[k] = F
        dF = A * xk - F / (DING["tau_1"] + DING["tau_2"] * xk)
        A += 1e-4 * (-(A - DING["A"]) / TAU_FAT + alpha_a * F)
        F += 1e-4 * dF
    return np.interp(t, grid, out)


def synthetic(folder: Path, alpha_a: float, rng) -> list[Path]:
    """A twitch and a 1 s, 80 Hz tetanus of a Ding-fatigued muscle; 1 % noise of the twitch."""
    t = np.arange(int(DURATION * RATE)) / RATE
    out = []
    for name, freq, pulses in (("twitch", 1.0, 1), ("tetanus", 80.0, 80)):
        onsets = [START + k / freq for k in range(pulses)]
        f = ding_fatigued(t, onsets, alpha_a) + 0.2
        noise = 0.01 * (ding_fatigued(t, [START], alpha_a).max())
        proto = {"amplitude": 6.6, "frequency": freq, "train_start": START,
                 "train_duration": (pulses - 0.5) / freq, "k_l": 1e5}
        out.append(write_trial(folder / f"{name}_{alpha_a:g}.csv", t, {"f": f + noise * rng.standard_normal(len(t))},
                               proto))
    return out


def row(label: str, loaded, fmu, config, **kw) -> None:
    t0 = time.perf_counter()
    res = identify.identify(loaded, fmu, dataclasses.replace(config, **kw))
    choice = f"  chosen: {res.fatigue.chosen}" if res.fatigue else ""
    fat = {n: f"{res.parameters[n]:.3g}" for drain, tau in (("k_sr", "tau_sr"), ("k_fc", "tau_fc"))
           if res.parameters[drain] > 0.0 for n in (drain, tau)}
    print(f"{label:44s} R2 " + " / ".join(f"{r:.4f}" for r in res.r2)
          + f"  {time.perf_counter() - t0:5.1f} s  {fat}{choice}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    fmu = build()
    config = identify.FitConfig(progress=False, workers=args.workers, ding=False)
    rng = np.random.default_rng(3)
    with tempfile.TemporaryDirectory() as tmp:
        for alpha_a in (-2.0, -6.0):
            files = synthetic(Path(tmp), alpha_a, rng)
            loaded = [trials.load(f) for f in files]
            t = loaded[1].time
            f = loaded[1].data["f"]
            during = (t > START) & (t < START + 1.0)
            print(f"Ding 2003 with force-driven fatigue, alpha_A = {alpha_a:g} 1/s^2: the tetanus ends "
                  f"{100 * (1 - f[during][-20:].mean() / f[during].max()):.1f} % below its peak (noisy)")
            for fatigue in (None, "store", "capacity", "auto"):
                row(f"  twitch + tetanus, --fatigue {fatigue or '(none)'}", loaded, fmu, config, fatigue=fatigue,
                    baseline="rest")
    if (DATA / "tetanus.csv").exists():
        for names in (["tetanus"], ["twitch", "tetanus"]):
            loaded = [trials.load(DATA / f"{n}.csv", WORKLOOP_COLUMNS) for n in names]
            base = {"amplitude": 6.6} if names == ["tetanus"] else {}
            print(f"workloopR {' + '.join(names)}")
            for fatigue in (None, "store", "capacity", "auto"):
                row(f"  --fatigue {fatigue or '(none)'}", loaded, fmu, config, fatigue=fatigue, base=base)
    else:
        print(f"workloopR recordings not found at {DATA}")


if __name__ == "__main__":
    main()
